"""Section 2 of the handout, "Planning": assignments 2.1 - 2.3."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from mdpkit import plot, worlds
from mdpkit.lab._core import Block, Context, Pre, SectionSpec, Table, Text, fmt, labels
from mdpkit.model import MDP
from mdpkit._result import Progress
from mdpkit.planning import (
    Solution,
    evaluate_policy,
    greedy,
    policy_iteration,
    q_from_v,
    value_iteration,
)

__all__ = ["SPECS", "optimal_in", "TIE_TOL"]

#: Two actions whose ``Q`` differ by less than this count as tied.
TIE_TOL = 1e-9
WORLDS = worlds.LAB_WORLDS


def optimal_in(Q_star: np.ndarray, policy: np.ndarray, tol: float = TIE_TOL) -> np.ndarray:
    """Per state, whether ``policy``'s action is optimal: ``Q*(x, pi(x)) >= V*(x) - tol``."""
    S = Q_star.shape[0]
    return Q_star[np.arange(S), policy] >= Q_star.max(axis=1) - tol


def timed(f: Callable[..., Any], repeats: int, *args: Any, **kwargs: Any) -> tuple[Any, float]:
    """``(result of the last call f(*args, **kwargs), median wall-clock seconds over repeats)``."""
    times, out = [], None
    for _ in range(max(1, repeats)):
        start = time.perf_counter()
        out = f(*args, **kwargs)
        times.append(time.perf_counter() - start)
    return out, float(np.median(times))


def collect(store: list[Any], field: str) -> Callable[[Progress], None]:
    """A solver callback appending a copy of ``info.<field>`` to ``store``."""
    def callback(info: Progress) -> None:
        store.append(np.array(getattr(info, field)))
    return callback


def uniform_policy(mdp: MDP) -> np.ndarray:
    """The arbitrary policy of assignment 2.1: every action with probability 1/A."""
    return np.full((mdp.n_states, mdp.n_actions), 1.0 / mdp.n_actions)


def build_2_1(ctx: Context) -> tuple[list[Block], dict[str, Any]]:
    reps = ctx.settings.timing_repeats
    fig = Figure(figsize=(14.8, 7.6), layout="constrained")
    axes = fig.subplots(2, len(WORLDS))
    rows, check_rows, out = [], [], {}
    for j, name in enumerate(WORLDS):
        m = ctx.world(name)
        star = ctx.optimal(name)
        entry: dict[str, Any] = {}
        for key, pol, title in (("random", uniform_policy(m), "random policy"),
                                ("optimal", star.policy, "optimal policy")):
            V, exact_s = timed(evaluate_policy, reps, m, pol)
            V_it, iter_s = timed(evaluate_policy, reps, m, pol, method="iterative")
            diff = float(np.max(np.abs(V - V_it)))
            Q = q_from_v(m, V)
            improved = greedy(Q, TIE_TOL)
            good = optimal_in(star.Q, improved)
            entry[key] = {"V_exact": V, "V_iterative": V_it, "max_diff": diff,
                          "greedy_policy": improved, "greedy_optimal_states": int(good.sum()),
                          "exact_seconds": exact_s, "iterative_seconds": iter_s}
            rows.append((f"`{name}`", title, fmt(V[0]), fmt(V.max()), f"{diff:.1e}",
                         f"{exact_s * 1e3:.2f}", f"{iter_s * 1e3:.2f}",
                         f"{int(good.sum())}/{m.n_states}"))
            hi = 20.0 if key == "optimal" else None
            plot.values(m, V, ax=axes[0 if key == "random" else 1, j], fmt="{:.1f}",
                        vmin=0.0 if key == "optimal" else None, vmax=hi, colorbar=False,
                        title=f"{name}: {title}")
        opt = entry["optimal"]
        Q = q_from_v(m, opt["V_exact"])
        best = Q >= Q.max(axis=1, keepdims=True) - TIE_TOL
        own = bool(np.all(best[np.arange(m.n_states), star.policy]))
        all_opt = bool(np.all((star.Q >= star.V[:, None] - TIE_TOL)[best]))
        V_greedy = evaluate_policy(m, greedy(Q, TIE_TOL))
        ties = np.flatnonzero(best.sum(axis=1) > 1)
        opt.update(own_action_greedy=own, greedy_actions_optimal=all_opt,
                   greedy_value_error=float(np.max(np.abs(V_greedy - star.V))),
                   V_star_diff=float(np.max(np.abs(opt["V_exact"] - star.V))),
                   tied_states=ties + 1)
        check_rows.append((f"`{name}`", "yes" if own else "no", "yes" if all_opt else "no",
                           f"{opt['greedy_value_error']:.1e}", labels(m, ties)))
        out[name] = entry
        ctx.advance(1)
    img = ctx.save(fig, "fig-2-1-values.png", "Values of the random and the optimal policy",
                   "Top: values of the uniformly random policy. Bottom: values of the optimal "
                   "policy (exact evaluation).")
    blocks: list[Block] = [
        Text("Policy evaluation (eq. 3) on each world, for an arbitrary policy (every action "
             "with probability 1/5) and for the optimal policy: by iteration, `V ← r_π + γ P_π V` "
             "until the error bound is below 1e-8, and exactly, by a sparse LU solve of "
             "`(I − γ P_π) v = r_π` (`mdpkit.evaluate_policy`)."),
        Table(("world", "policy", "V(1)", "max V", "max |V_iter − V_exact|", "exact ms",
               "iterative ms", "greedy in Q optimal"), tuple(rows),
              caption="The last column counts the states where the greedy action of "
                      "Q = r + γPV is optimal.",
              align=("l", "l", "r", "r", "r", "r", "r", "r")),
        img,
        Text(_evaluation_text(out)),
        Text("Assignment 2.1 (g): Q = r + γPV from the exact value of the optimal policy "
             "(eq. 4). In every state its own action attains the maximum of Q, and every "
             "action attaining the maximum is optimal:"),
        Table(("world", "π*(x) attains max Q", "all maximisers optimal",
               "max |V(greedy Q) − V*|", "states with tied optimal actions"),
              tuple(check_rows), align=("l", "l", "l", "r", "l")),
    ]
    return blocks, {"worlds": out}


def _evaluation_text(out: dict[str, Any]) -> str:
    worst = max(e[k]["max_diff"] for e in out.values() for k in ("random", "optimal"))
    good = sum(e["random"]["greedy_optimal_states"] for e in out.values())
    total = sum(len(e["random"]["V_exact"]) for e in out.values())
    return (f"Iteration and the exact solve agree to {worst:.1e} at most, within the 1e-8 "
            "tolerance. Under the random policy the robot seldom sits at the goal taking "
            "NoOp, so its values are small (negative in the puddle world); yet one greedy step "
            f"on its Q, a single policy improvement, already picks an optimal action in {good} "
            f"of the {total} states of the four worlds.")


def runs(n: int) -> str:
    """``"median of 5 runs"`` or ``"one run"``."""
    return "one run" if n == 1 else f"median of {n} runs"


def _vi_numbers(sol: Solution, seconds: float, star: Solution) -> dict[str, Any]:
    return {"iterations": sol.iterations, "residual": sol.residual, "converged": sol.converged,
            "V": sol.V, "policy": sol.policy,
            "V_error": float(np.max(np.abs(sol.V - star.V))),
            "seconds": seconds, "iteration_seconds": seconds / max(sol.iterations, 1)}


def build_2_2(ctx: Context) -> tuple[list[Block], dict[str, Any]]:
    reps = ctx.settings.timing_repeats
    fig = Figure(figsize=(6.4, 4.2), layout="constrained")
    ax = fig.add_subplot()
    rows, out, summary = [], {}, ""
    for name in WORLDS:
        m = ctx.world(name)
        star = ctx.optimal(name)
        deltas: list[float] = []
        value_iteration(m, stopping="supnorm", callback=collect(deltas, "residual"))
        sol, seconds = timed(value_iteration, reps, m, stopping="supnorm")
        ax.semilogy(np.arange(1, len(deltas) + 1), deltas, lw=1.6, label=name)
        out[name] = {**_vi_numbers(sol, seconds, star), "deltas_every_10": deltas[::10]}
        rows.append((f"`{name}`", str(sol.iterations), f"{seconds * 1e3:.2f}",
                     f"{seconds / sol.iterations * 1e6:.1f}", f"{sol.residual:.1e}",
                     f"{out[name]['V_error']:.1e}"))
        if name == "stochastic":
            summary = sol.summary()
        ctx.advance(1)
    ax.set_xlabel("sweep k")
    ax.set_ylabel("max |V(k) − V(k−1)|")
    ax.set_title("Value iteration: change per sweep", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=9)
    img = ctx.save(fig, "fig-2-2-convergence.png", "Value iteration change per sweep",
                   "The sup-norm change per sweep shrinks geometrically, at rate γ = 0.95.")
    blocks: list[Block] = [
        Text("Value iteration on Q (eq. 5): `Q(x, a) ← r(x, a) + γ Σ_y P(x, a, y) max_b Q(y, b)`, "
             "stopped when (γ / (1 − γ)) · max |V(k) − V(k−1)| < 1e-8, which bounds the error of "
             "the returned values by 1e-8."),
        Pre(summary, title="stochastic"),
        Table(("world", "iterations", "total ms", "per iteration µs", "Bellman residual",
               "max |V − V*|"), tuple(rows),
              caption=f"Times: {runs(reps)}.", align=("l",) + ("r",) * 5),
        img,
        Text(_sweeps_text(out)),
    ]
    return blocks, {"tol": 1e-8, "worlds": out}


def _sweeps_text(out: dict[str, Any]) -> str:
    its = sorted({e["iterations"] for e in out.values()})
    n = f"{its[0]} sweeps on every world" if len(its) == 1 else (
        f"between {its[0]} and {its[-1]} sweeps")
    return ("Each sweep multiplies the error by at most γ = 0.95, and the first change is the "
            "goal's reward, 1; so the stopping rule (γ / (1 − γ)) · γᵏ < 1e-8 is met after "
            f"about log(1e-8 · (1 − γ) / γ) / log γ ≈ 417 sweeps: {n}.")


def build_2_3(ctx: Context) -> tuple[list[Block], dict[str, Any]]:
    reps = ctx.settings.timing_repeats
    rows, out = [], {}
    fig = Figure(figsize=(6.4, 4.0), layout="constrained")
    ax = fig.add_subplot()
    vi_ms, pi_ms = [], []
    for name in WORLDS:
        m = ctx.world(name)
        steps: list[np.ndarray] = []
        policy_iteration(m, callback=collect(steps, "policy"))
        changes = [int(np.count_nonzero(a != b)) for a, b in zip(steps, steps[1:], strict=False)]
        pi, pi_s = timed(policy_iteration, reps, m)
        vi, vi_s = timed(value_iteration, reps, m, stopping="supnorm")
        same = bool(np.array_equal(vi.policy, pi.policy))
        diff = float(np.max(np.abs(vi.V - pi.V)))
        out[name] = {
            "iterations": pi.iterations, "V": pi.V, "policy": pi.policy,
            "residual": pi.residual, "converged": pi.converged, "actions_changed": changes,
            "vi_iterations": vi.iterations, "vi_V_max_diff": diff, "same_policy_as_vi": same,
            "seconds": pi_s, "iteration_seconds": pi_s / max(pi.iterations, 1),
            "vi_seconds": vi_s,
        }
        rows.append((f"`{name}`", str(vi.iterations), f"{vi_s * 1e3:.2f}",
                     f"{vi_s / vi.iterations * 1e3:.4f}", str(pi.iterations),
                     f"{pi_s * 1e3:.2f}", f"{pi_s / pi.iterations * 1e3:.3f}",
                     ", ".join(map(str, changes)) or "none", f"{diff:.1e}",
                     "yes" if same else "no"))
        vi_ms.append(vi_s * 1e3)
        pi_ms.append(pi_s * 1e3)
        ctx.advance(1)
    x = np.arange(len(WORLDS))
    ax.bar(x - 0.2, vi_ms, 0.4, label="value iteration", color="#1f3b73")
    ax.bar(x + 0.2, pi_ms, 0.4, label="policy iteration", color="#c0602a")
    ax.set_xticks(x, list(WORLDS), fontsize=9)
    ax.set_ylabel("total solve time (ms)")
    ax.set_title("Value iteration against policy iteration", fontsize=10)
    ax.legend(fontsize=9)
    ax.grid(True, axis="y", alpha=0.3)
    img = ctx.save(fig, "fig-2-3-times.png", "Solve times of value and policy iteration",
                   f"Total solve time per world ({runs(reps)}).")
    blocks: list[Block] = [
        Text("Policy iteration: evaluate the current policy exactly, `v = (I − γ P_π)⁻¹ r_π` "
             "(a sparse LU solve), then act greedily in its Q; stop when no action improves by "
             "more than 1e-8. It starts from the policy greedy in the immediate reward."),
        Table(("world", "VI iterations", "VI ms", "VI ms / it", "PI iterations", "PI ms",
               "PI ms / it", "actions changed per PI step", "max |V_VI − V_PI|",
               "same policy"), tuple(rows),
              caption=f"Times: {runs(reps)}.",
              align=("l", "r", "r", "r", "r", "r", "r", "l", "r", "l")),
        img,
        Text(_pi_text(out)),
    ]
    return blocks, {"worlds": out}


def _pi_text(out: dict[str, Any]) -> str:
    its = [e["iterations"] for e in out.values()]
    same = [name for name, e in out.items() if e["same_policy_as_vi"]]
    diff = max(e["vi_V_max_diff"] for e in out.values())
    agree = ("the same policy on every world" if len(same) == len(out) else
             f"the same policy on {', '.join(same) or 'no world'}")
    return (f"Policy iteration needs {min(its)} to {max(its)} improvement steps where value "
            "iteration needs hundreds of sweeps; each step costs a sparse linear solve instead "
            f"of a mat-vec. Both return the same values (largest difference {diff:.1e}) and "
            f"{agree}.")


SPECS = (
    SectionSpec("2.1", "Evaluating a policy", build_2_1, lambda s: len(WORLDS)),
    SectionSpec("2.2", "Value iteration", build_2_2, lambda s: len(WORLDS)),
    SectionSpec("2.3", "Policy iteration", build_2_3, lambda s: len(WORLDS)),
)
