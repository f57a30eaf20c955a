"""``mdpkit pomdp [lab | WORLD | tag | rocksample-N-K | FILE.POMDP] [--rule ...] ...``.

With ``--rule pbvi`` the solver's budgets are ``--max-seconds S``, ``--gap G`` (relative
target gap at the start belief) and ``--max-backups N`` (deterministic: same result on
every run for a given ``--seed``).
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path
from typing import Any

from mdpkit.cli import COMMANDS
from mdpkit.commands._common import check_plot_path, count, emit_json, number
from mdpkit.errors import ValidationError
from mdpkit.pomdp import (
    BeliefRule,
    evaluate_pomdp_policy,
    mls_policy,
    qmdp_policy,
    simulate_episode,
)
from mdpkit.worlds import LAB_WORLDS
from mdpkit.worlds.lab_pomdp import lab_pomdp
from mdpkit.worlds.rocksample import rocksample
from mdpkit.worlds.tag import tag

RULES = ("mls", "qmdp", "pbvi", "pomcp", "despot")
ONLINE = ("pomcp", "despot")
TITLES = {"mls": "MLS", "qmdp": "QMDP", "pbvi": "PBVI", "pomcp": "POMCP", "despot": "DESPOT"}
DEFAULT_EPISODES = 1000
DEFAULT_HORIZON = 50
DEFAULT_MAX_SECONDS = 60.0
DEFAULT_GAP = 1e-3
_ROCKSAMPLE = re.compile(r"rocksample-(\d{1,3})-(\d{1,3})\Z")
_MODELS = (
    f"lab (default), a lab world ({', '.join(LAB_WORLDS)}), tag, rocksample-N-K "
    "(e.g. rocksample-7-8) or a .POMDP file"
)


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``pomdp`` subcommand to the CLI."""
    p = sub.add_parser(
        "pomdp",
        help=COMMANDS["pomdp"],
        description="Simulate a belief rule on the hidden state and compare it with the fully "
        "observed optimal MDP policy (assignment 1.4). 'lab' is the goal-sensor "
        "POMDP on the stochastic world; a lab world name puts the goal sensor on "
        "that world; tag and rocksample-N-K are the benchmark worlds of Pineau et al. "
        "(2003) and Smith & Simmons (2004); a .POMDP file is read in Cassandra's format.",
    )
    p.add_argument(
        "model",
        metavar="MODEL",
        nargs="?",
        default="lab",
        help=_MODELS,
    )
    p.add_argument(
        "--rule",
        choices=RULES,
        default="mls",
        help="mls: most likely state; qmdp; pbvi: the point-based solver's alpha "
        "vectors (prints its bounds at the start belief); pomcp, despot: online planning "
        "(tag and rocksample-N-K run their compiled simulators). Default mls",
    )
    p.add_argument(
        "--seconds-per-step",
        type=float,
        default=None,
        metavar="S",
        help="pomcp/despot: planning time per step (default: --simulations)",
    )
    p.add_argument(
        "--simulations",
        type=count(),
        default=None,
        metavar="N",
        help="pomcp/despot: simulations (DESPOT: trials) per step (default 1000; "
        "deterministic for a given --seed)",
    )
    p.add_argument(
        "--episodes",
        type=count(),
        default=DEFAULT_EPISODES,
        metavar="N",
        help=f"episodes simulated (default {DEFAULT_EPISODES})",
    )
    p.add_argument(
        "--horizon",
        type=count(),
        default=DEFAULT_HORIZON,
        metavar="H",
        help=f"steps per episode (default {DEFAULT_HORIZON})",
    )
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument(
        "--max-seconds",
        type=number(low=0, low_open=True),
        default=DEFAULT_MAX_SECONDS,
        metavar="S",
        help=f"pbvi: wall-clock budget of the solver (default {DEFAULT_MAX_SECONDS:g})",
    )
    p.add_argument(
        "--gap",
        type=number(low=0),
        default=DEFAULT_GAP,
        metavar="G",
        help=f"pbvi: stop at this relative gap at the start belief (default {DEFAULT_GAP:g})",
    )
    p.add_argument(
        "--max-backups",
        type=count(),
        default=None,
        metavar="N",
        help="pbvi: stop after N belief backups (deterministic budget)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    p.add_argument(
        "--plot",
        metavar="FILE.png",
        help="grid models only: belief heat maps along one episode of the rule",
    )
    p.set_defaults(run=_run)


def _load(name: str, generative: bool = False) -> tuple[Any, str]:
    if name == "lab":
        return lab_pomdp(), "goal-sensor POMDP on the stochastic world"
    if name in LAB_WORLDS:
        return lab_pomdp(name), f"goal-sensor POMDP on the {name} world"
    if name == "tag":
        return tag(generative=generative), "Tag (Pineau, Gordon & Thrun 2003)"
    sizes = _ROCKSAMPLE.match(name)
    if sizes:
        n, k = int(sizes[1]), int(sizes[2])
        model = rocksample(n, k, generative=generative)
        return model, f"RockSample[{n},{k}] (Smith & Simmons 2004)"
    path = Path(name)
    if path.suffix.lower() == ".pomdp":
        if not path.is_file():
            raise ValidationError(f"model file {name!r} does not exist")
        from mdpkit import io

        return io.read_pomdp(path), "POMDP file (Cassandra format)"
    raise ValidationError(f"unknown POMDP {name!r}; give {_MODELS}")


def _stats(s: Any) -> dict[str, Any]:
    return {"mean": s.mean, "std": s.std, "success_rate": s.success_rate}


def _row(name: str, s: Any, width: int) -> str:
    ok = "n/a" if s.success_rate is None else f"{100 * s.success_rate:.1f} %"
    return f"{name:<{width}}  {s.mean:>10.3f} ± {s.std:<8.3f}  {ok:>8}"


def _run(args: argparse.Namespace) -> int:
    plot_path = check_plot_path(args.plot)
    for flag, n in (("--episodes", args.episodes), ("--horizon", args.horizon)):
        if n < 1:
            raise ValidationError(f"{flag} is {n}, expected at least 1")
    if args.seed < 0:
        raise ValidationError(f"--seed is {args.seed}, expected >= 0")
    if args.rule in ONLINE:
        return _run_online(args)
    pomdp, description = _load(args.model)
    if plot_path is not None and pomdp.mdp.geometry is None:
        raise ValidationError(
            f"--plot needs a grid model (lab or a lab world); {args.model!r} has no grid to draw on"
        )
    solution = None
    rule: BeliefRule
    if args.rule == "mls":
        rule = mls_policy(pomdp)
    elif args.rule == "qmdp":
        rule = qmdp_policy(pomdp)
    else:
        from mdpkit.pomdp import solve_pomdp  # with numba: only the point-based rule needs it

        solution = solve_pomdp(
            pomdp,
            rtol=args.gap,
            max_seconds=args.max_seconds,
            max_backups=args.max_backups,
            rng=args.seed,
        )
        rule = solution.policy
    ev = evaluate_pomdp_policy(
        pomdp, rule, n_episodes=args.episodes, horizon=args.horizon, rng=args.seed
    )
    if plot_path is not None:
        from mdpkit.plot import save
        from mdpkit.plot.belief import belief_episode

        trace = simulate_episode(pomdp, rule, horizon=min(args.horizon, 30), rng=args.seed)
        save(
            belief_episode(
                pomdp,
                trace,
                title=f"{TITLES[args.rule]} on {args.model}: "
                f"beliefs along one episode (ring: true state)",
            ),
            plot_path,
        )

    if args.json:
        out: dict[str, Any] = {
            "model": args.model,
            "rule": args.rule,
            "episodes": ev.n_episodes,
            "horizon": ev.horizon,
            "seed": args.seed,
            "gamma": pomdp.gamma,
            "n_states": pomdp.n_states,
            "n_actions": pomdp.n_actions,
            "n_observations": pomdp.n_observations,
            **_stats(ev),
            "mdp": _stats(ev.full_observation),
            "goal_states": list(ev.goal_states),
            "seconds": ev.seconds,
        }
        if solution is not None:
            out["solver"] = {
                "method": solution.method,
                "value": solution.value,
                "upper": solution.upper,
                "gap": solution.gap,
                "fib": solution.fib,
                "qmdp": solution.qmdp,
                "n_vectors": int(solution.alphas.shape[0]),
                "n_beliefs": int(solution.beliefs.shape[0]),
                "iterations": solution.iterations,
                "backups": solution.backups,
                "converged": solution.converged,
                "message": solution.message,
                "seconds": solution.seconds,
            }
        if plot_path is not None:
            out["plot"] = str(plot_path)
        emit_json(out)
        return 0

    print(
        f"{args.model}: {description}; {pomdp.n_states} states, {pomdp.n_actions} actions, "
        f"{pomdp.n_observations} observations, gamma {pomdp.gamma:g}"
    )
    if solution is not None:
        print(solution.summary())
    print(
        f"Evaluation: {ev.n_episodes} episodes of {ev.horizon} steps, seed {args.seed}; "
        "start state drawn from the start belief"
    )
    names = (f"POMDP {TITLES[args.rule]}", "MDP optimal (full observation)")
    width = max(len(n) for n in names)
    print(f"{'':<{width}}  {'discounted return':>21}  {'success':>8}")
    print(_row(names[0], ev, width))
    print(_row(names[1], ev.full_observation, width))
    if not ev.goal_states:
        print("success: n/a (the model has no goal states)")
    if plot_path is not None:
        print(f"wrote {plot_path}")
    return 0


def _run_online(args: argparse.Namespace) -> int:
    from mdpkit.online import run_online

    if args.plot is not None:
        raise ValidationError(f"--plot is not available with --rule {args.rule}")
    seconds = args.seconds_per_step
    if seconds is not None and not seconds > 0:
        raise ValidationError(f"--seconds-per-step is {seconds}, expected > 0")
    sims = args.simulations if args.simulations is not None or seconds is not None else 1000
    model, description = _load(args.model, generative=True)
    ev = run_online(
        model,
        args.rule,
        n_episodes=args.episodes,
        horizon=args.horizon,
        seconds_per_step=seconds,
        n_simulations=sims,
        rng=args.seed,
    )
    if args.json:
        emit_json(
            {
                "model": args.model,
                "rule": args.rule,
                "episodes": ev.n_episodes,
                "horizon": ev.horizon,
                "seed": args.seed,
                **_stats(ev),
                "sem": ev.sem,
                "seconds_per_step": ev.seconds_per_step,
                "simulations_per_step": ev.simulations_per_step,
                "seconds": ev.seconds,
            }
        )
        return 0
    print(f"{args.model}: {description}; online planning with {TITLES[args.rule]}")
    budget = f"{seconds:g} s" if seconds is not None else f"{sims} simulations"
    print(
        f"Evaluation: {ev.n_episodes} episodes of at most {ev.horizon} steps, seed "
        f"{args.seed}, {budget} per step"
    )
    width = len(f"POMDP {TITLES[args.rule]}")
    print(f"{'':<{width}}  {'discounted return':>21}  {'success':>8}")
    print(_row(f"POMDP {TITLES[args.rule]}", ev, width))
    print(
        f"standard error {ev.sem:.3f}; {ev.seconds_per_step:.4f} s and "
        f"{ev.simulations_per_step:.0f} simulations per step"
    )
    return 0
