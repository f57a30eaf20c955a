"""Online planning beside pomdp-py's POMCP: discounted return and simulations per second.

Run pinned to one core and read the load average it prints::

    taskset -c 0 python benchmarks/pomdp_online.py                  # fixed n_simulations
    taskset -c 0 python benchmarks/pomdp_online.py --seconds-per-step 1 --episodes 100  # long

Models: RockSample[7,8] (mdpkit's layout, which pomdp-py is given too), RockSample[11,11]
and [15,15] (generated layouts unless ``ROCK_LAYOUTS`` has them), and Tag. For each, mdpkit's
POMCP and DESPOT run on the compiled simulators; pomdp-py's POMCP runs on its own
RockSample with the same rocks, start cell, budget and ``max_depth``. Figures: mean
discounted return ± standard error, planning seconds per step, simulations per step and
simulations per second (DESPOT: trials).
"""

from __future__ import annotations

import argparse
import os
import time
from typing import Any

import numpy as np

import mdpkit
from mdpkit.online import DESPOT, POMCP, run_online
from mdpkit.worlds.rocksample import rock_layout

MODELS = {
    "rocksample-7-8": (7, 8),
    "rocksample-11-11": (11, 11),
    "rocksample-15-15": (15, 15),
    "tag": None,
}


def _model(name: str) -> Any:
    size = MODELS[name]
    if size is None:
        return mdpkit.worlds.tag(generative=True)
    return mdpkit.worlds.rocksample(*size, generative=True)


def _pomdp_py_rocksample(
    n: int,
    k: int,
    episodes: int,
    horizon: int,
    sims: int | None,
    seconds: float | None,
    max_depth: int,
    seed: int,
) -> dict[str, float]:
    """pomdp-py's POMCP on its RockSample with mdpkit's rocks and start cell."""
    import random

    import pomdp_py
    from pomdp_py.problems.rocksample import rocksample_problem as rp

    random.seed(seed)
    rocks, (sx, sy) = rock_layout(n, k, None, None, 0)
    rock_locs = {tuple(p): i for i, p in enumerate(rocks)}
    returns, per_step_sims, per_step_time = [], [], []
    for _ in range(episodes):
        types = tuple(rp.RockType.random() for _ in range(k))
        init = rp.State((sx, sy), types, False)
        belief = rp.init_particles_belief(k, 200, init)
        problem = rp.RockSampleProblem(n, k, init, rock_locs, belief)
        kw: dict[str, Any] = {"num_sims": sims} if seconds is None else {"planning_time": seconds}
        planner = pomdp_py.POMCP(
            max_depth=max_depth,
            discount_factor=0.95,
            exploration_const=20,
            rollout_policy=problem.agent.policy_model,
            num_visits_init=1,
            **kw,
        )
        total, disc = 0.0, 1.0
        for _ in range(horizon):
            action = planner.plan(problem.agent)
            per_step_sims.append(planner.last_num_sims)
            per_step_time.append(planner.last_planning_time)
            reward = problem.env.state_transition(action, execute=True)
            obs = problem.env.provide_observation(problem.agent.observation_model, action)
            problem.agent.update_history(action, obs)
            planner.update(problem.agent, action, obs)
            total += disc * reward
            disc *= 0.95
            if problem.in_exit_area(problem.env.state.position):
                break
        returns.append(total)
    r = np.array(returns)
    t = float(np.mean(per_step_time))
    return {
        "mean": float(r.mean()),
        "sem": float(r.std(ddof=1) / np.sqrt(len(r))) if len(r) > 1 else 0.0,
        "seconds_per_step": t,
        "simulations_per_step": float(np.mean(per_step_sims)),
        "simulations_per_second": float(np.mean(per_step_sims)) / t,
    }


def _row(name: str, planner: str, res: dict[str, float]) -> str:
    return (
        f"{name:<18} {planner:<14} {res['mean']:>8.2f} ± {res['sem']:<6.2f} "
        f"{res['seconds_per_step']:>9.4f} {res['simulations_per_step']:>10.0f} "
        f"{res['simulations_per_second']:>12.0f}"
    )


def main() -> None:
    """Run the comparison and print one table."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--models", nargs="+", default=["rocksample-7-8", "tag"], choices=MODELS)
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--horizon", type=int, default=90)
    ap.add_argument("--n-simulations", type=int, default=1000)
    ap.add_argument("--despot-trials", type=int, default=20)
    ap.add_argument("--seconds-per-step", type=float, default=None)
    ap.add_argument("--planners", nargs="+", default=["pomcp", "despot", "pomdp-py"])
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    print(f"uptime: {os.popen('uptime').read().strip()}")
    print(f"cores allowed: {sorted(os.sched_getaffinity(0))}")
    budget = (
        f"{args.seconds_per_step:g} s per step"
        if args.seconds_per_step is not None
        else f"{args.n_simulations} POMCP simulations / {args.despot_trials} DESPOT trials per step"
    )
    print(f"{args.episodes} episodes of at most {args.horizon} steps, {budget}")
    print(
        f"{'model':<18} {'planner':<14} {'return':>8}   {'sem':<6} {'s/step':>9} "
        f"{'sims/step':>10} {'sims/second':>12}"
    )
    for name in args.models:
        sim = _model(name)
        # warm-up: compile (or load) the kernels outside the timed runs
        run_online(sim, POMCP(n_particles=50), n_episodes=1, horizon=1, n_simulations=5, rng=0)
        run_online(
            sim,
            DESPOT(n_scenarios=20, n_particles=50),
            n_episodes=1,
            horizon=1,
            n_simulations=2,
            rng=0,
        )
        for planner in args.planners:
            if planner == "pomdp-py":
                if MODELS[name] is None:
                    continue
                n, k = MODELS[name]  # type: ignore[misc]
                res = _pomdp_py_rocksample(
                    n,
                    k,
                    args.episodes,
                    args.horizon,
                    None if args.seconds_per_step is not None else args.n_simulations,
                    args.seconds_per_step,
                    90,
                    args.seed,
                )
                print(_row(name, "pomdp-py POMCP", res), flush=True)
                continue
            plan = POMCP() if planner == "pomcp" else DESPOT()
            sims = None
            if args.seconds_per_step is None:
                sims = args.n_simulations if planner == "pomcp" else args.despot_trials
            t0 = time.perf_counter()
            ev = run_online(
                sim,
                plan,
                n_episodes=args.episodes,
                horizon=args.horizon,
                seconds_per_step=args.seconds_per_step,
                n_simulations=sims,
                rng=args.seed,
                progress_bar=False,
            )
            assert ev.seconds_per_step is not None and ev.simulations_per_step is not None
            res = {
                "mean": ev.mean,
                "sem": ev.sem,
                "seconds_per_step": ev.seconds_per_step,
                "simulations_per_step": ev.simulations_per_step,
                "simulations_per_second": ev.simulations_per_step / ev.seconds_per_step,
            }
            print(
                _row(name, f"mdpkit {planner}", res) + f"   ({time.perf_counter() - t0:.0f} s)",
                flush=True,
            )
    print(f"uptime: {os.popen('uptime').read().strip()}")


if __name__ == "__main__":
    main()
