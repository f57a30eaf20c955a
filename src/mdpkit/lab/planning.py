"""Section 2 of the handout, "Planning": assignments 2.1 - 2.3."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from mdpkit import plot, worlds
from mdpkit._result import Progress
from mdpkit.lab._core import (
    TIMING_METHOD,
    Block,
    Context,
    Image,
    Pre,
    SectionSpec,
    Table,
    Text,
    fmt,
    labels,
    load_text,
    machine_load,
    time_calls,
)
from mdpkit.model import MDP
from mdpkit.planning import (
    Solution,
    evaluate_policy,
    greedy,
    policy_iteration,
    q_from_v,
    value_iteration,
)
from mdpkit.planning._backend import COMPILE_MIN_STATES, backend_name
from mdpkit.planning.kernels import TIE_TOL, optimal_actions, policy_optimal

__all__ = ["SPECS", "planner_timings", "policy_figure"]

WORLDS = worlds.LAB_WORLDS


def collect(store: list[Any], field: str) -> Callable[[Progress], None]:
    """A solver callback appending a copy of ``info.<field>`` to ``store``."""

    def callback(info: Progress) -> None:
        store.append(np.array(getattr(info, field)))

    return callback


def uniform_policy(mdp: MDP) -> np.ndarray:
    """The arbitrary policy of assignment 2.1: every action with probability 1/A."""
    return np.full((mdp.n_states, mdp.n_actions), 1.0 / mdp.n_actions)


def policy_figure(
    ctx: Context, policies: dict[str, np.ndarray], file: str, what: str, caption: str
) -> Image:
    """One panel per world: ``policies[world]`` with its differences from the optimum marked."""
    fig = Figure(figsize=(3.4 * len(policies) + 0.4, 4.1), layout="constrained")
    axes = fig.subplots(1, len(policies), squeeze=False)[0]
    for ax, (name, pol) in zip(axes, policies.items(), strict=True):
        star = ctx.optimal(name)
        plot.policy_differences(
            ctx.world(name), pol, star.policy, star.Q, ax=ax, title=f"{what}: {name}"
        )
    return ctx.save(
        fig,
        file,
        f"{what} policies of every world",
        caption + " Solid orange frame: the action is not optimal; dashed blue "
        "frame: it differs from the optimal policy of 2.3 but is tied optimal "
        "(the tie rule `optimal_actions`, tolerance 1e-9).",
    )


def _vi(m: MDP) -> Callable[[], Solution]:
    return lambda: value_iteration(m, stopping="supnorm")


def _pi(m: MDP) -> Callable[[], Solution]:
    return lambda: policy_iteration(m)


def _evaluation(m: MDP, pol: np.ndarray, method: str) -> Callable[[], np.ndarray]:
    return lambda: evaluate_policy(m, pol, method)


def planner_timings(
    ctx: Context,
) -> tuple[dict[tuple[str, str], Solution], dict[tuple[str, str], float]]:
    """VI and PI on every world, timed together once per run (shared by 2.2 and 2.3)."""
    if "planners" not in ctx.cache:
        ctx.cache["planner_load"] = machine_load()
        calls: dict[Any, Callable[[], Any]] = {}
        for name in WORLDS:
            m = ctx.world(name)
            calls[(name, "vi")] = _vi(m)
            calls[(name, "pi")] = _pi(m)
        ctx.cache["planners"] = time_calls(
            calls, ctx.settings.timing_repeats, ctx.rng("timing", "planners")
        )
    sols, secs = ctx.cache["planners"]
    return sols, secs


def build_2_1(ctx: Context) -> tuple[list[Block], dict[str, Any]]:
    reps = ctx.settings.timing_repeats
    fig = Figure(figsize=(14.8, 7.6), layout="constrained")
    axes = fig.subplots(2, len(WORLDS))
    rows, check_rows, out = [], [], {}
    calls: dict[Any, Callable[[], Any]] = {}
    for name in WORLDS:
        m = ctx.world(name)
        for key, pol in (("random", uniform_policy(m)), ("optimal", ctx.optimal(name).policy)):
            calls[(name, key, "exact")] = _evaluation(m, pol, "exact")
            calls[(name, key, "iterative")] = _evaluation(m, pol, "iterative")
    values, secs = time_calls(calls, reps, ctx.rng("timing", "2.1"))
    for j, name in enumerate(WORLDS):
        m = ctx.world(name)
        star = ctx.optimal(name)
        entry: dict[str, Any] = {}
        for key, title in (("random", "random policy"), ("optimal", "optimal policy")):
            V, exact_s = values[(name, key, "exact")], secs[(name, key, "exact")]
            V_it, iter_s = values[(name, key, "iterative")], secs[(name, key, "iterative")]
            diff = float(np.max(np.abs(V - V_it)))
            Q = q_from_v(m, V)
            improved = greedy(Q, TIE_TOL)
            good = policy_optimal(star.Q, improved)
            entry[key] = {
                "V_exact": V,
                "V_iterative": V_it,
                "max_diff": diff,
                "greedy_policy": improved,
                "greedy_optimal_states": int(good.sum()),
                "exact_seconds": exact_s,
                "iterative_seconds": iter_s,
            }
            rows.append(
                (
                    f"`{name}`",
                    title,
                    fmt(V[0]),
                    fmt(V.max()),
                    f"{diff:.1e}",
                    f"{exact_s * 1e3:.2f}",
                    f"{iter_s * 1e3:.2f}",
                    f"{int(good.sum())}/{m.n_states}",
                )
            )
            hi = 20.0 if key == "optimal" else None
            plot.values(
                m,
                V,
                ax=axes[0 if key == "random" else 1, j],
                fmt="{:.1f}",
                vmin=0.0 if key == "optimal" else None,
                vmax=hi,
                colorbar=False,
                title=f"{name}: {title}",
            )
        opt = entry["optimal"]
        Q = q_from_v(m, opt["V_exact"])
        best = optimal_actions(Q)
        own = bool(np.all(policy_optimal(Q, star.policy)))
        all_opt = bool(np.all(optimal_actions(star.Q)[best]))
        V_greedy = evaluate_policy(m, greedy(Q, TIE_TOL))
        ties = np.flatnonzero(best.sum(axis=1) > 1)
        opt.update(
            own_action_greedy=own,
            greedy_actions_optimal=all_opt,
            greedy_value_error=float(np.max(np.abs(V_greedy - star.V))),
            V_star_diff=float(np.max(np.abs(opt["V_exact"] - star.V))),
            tied_states=ties + 1,
        )
        check_rows.append(
            (
                f"`{name}`",
                "yes" if own else "no",
                "yes" if all_opt else "no",
                f"{opt['greedy_value_error']:.1e}",
                labels(m, ties),
            )
        )
        out[name] = entry
        ctx.advance(1)
    img = ctx.save(
        fig,
        "fig-2-1-values.png",
        "Values of the random and the optimal policy",
        "Top: values of the uniformly random policy. Bottom: values of the optimal "
        "policy (exact evaluation).",
    )
    blocks: list[Block] = [
        Text(
            "Policy evaluation (eq. 3) on each world, for an arbitrary policy (every action "
            "with probability 1/5) and for the optimal policy: by iteration, `V ← r_π + γ P_π V` "
            "until the error bound is below 1e-8, and exactly, by a sparse LU solve of "
            "`(I − γ P_π) v = r_π` (`mdpkit.evaluate_policy`)."
        ),
        Table(
            (
                "world",
                "policy",
                "V(1)",
                "max V",
                "max |V_iter − V_exact|",
                "exact ms",
                "iterative ms",
                "greedy in Q optimal",
            ),
            tuple(rows),
            caption="The last column counts the states where the greedy action of "
            "Q = r + γPV is optimal. " + TIMING_METHOD.format(repeats=reps, n=len(calls)),
            align=("l", "l", "r", "r", "r", "r", "r", "r"),
        ),
        img,
        Text(_evaluation_text(out)),
        Text(
            "Assignment 2.1 (g): Q = r + γPV from the exact value of the optimal policy "
            "(eq. 4). In every state its own action attains the maximum of Q, and every "
            "action attaining the maximum is optimal:"
        ),
        Table(
            (
                "world",
                "π*(x) attains max Q",
                "all maximisers optimal",
                "max |V(greedy Q) − V*|",
                "states with tied optimal actions",
            ),
            tuple(check_rows),
            align=("l", "l", "l", "r", "l"),
        ),
    ]
    return blocks, {"worlds": out}


def _evaluation_text(out: dict[str, Any]) -> str:
    worst = max(e[k]["max_diff"] for e in out.values() for k in ("random", "optimal"))
    good = sum(e["random"]["greedy_optimal_states"] for e in out.values())
    total = sum(len(e["random"]["V_exact"]) for e in out.values())
    return (
        f"Iteration and the exact solve agree to {worst:.1e} at most, within the 1e-8 "
        "tolerance. Under the random policy the robot seldom sits at the goal taking "
        "NoOp, so its values are small (negative in the puddle world); yet one greedy step "
        f"on its Q, a single policy improvement, already picks an optimal action in {good} "
        f"of the {total} states of the four worlds."
    )


def _vi_numbers(sol: Solution, seconds: float, star: Solution) -> dict[str, Any]:
    return {
        "iterations": sol.iterations,
        "residual": sol.residual,
        "converged": sol.converged,
        "V": sol.V,
        "policy": sol.policy,
        "V_error": float(np.max(np.abs(sol.V - star.V))),
        "optimal_states": int(policy_optimal(star.Q, sol.policy).sum()),
        "seconds": seconds,
        "iteration_seconds": seconds / max(sol.iterations, 1),
    }


def curve_spread(curves: list[list[float]]) -> float:
    """Largest ratio, over the sweeps all curves share, between the highest and lowest curve."""
    n = min(len(c) for c in curves)
    arr = np.array([c[:n] for c in curves])
    arr = arr[:, np.all(arr > 0, axis=0)]
    return float(np.max(arr.max(axis=0) / arr.min(axis=0))) if arr.size else 1.0


STYLES = (("-", "o"), ("--", "s"), (":", "^"), ("-.", "x"))


def build_2_2(ctx: Context) -> tuple[list[Block], dict[str, Any]]:
    reps = ctx.settings.timing_repeats
    fig = Figure(figsize=(6.4, 4.2), layout="constrained")
    ax = fig.add_subplot()
    sols, secs = planner_timings(ctx)
    rows, out, summary, curves = [], {}, "", []
    for (ls, marker), name in zip(STYLES, WORLDS, strict=True):
        m = ctx.world(name)
        star = ctx.optimal(name)
        deltas: list[float] = []
        value_iteration(m, stopping="supnorm", callback=collect(deltas, "residual"))
        curves.append(deltas)
        sol, seconds = sols[(name, "vi")], secs[(name, "vi")]
        ax.semilogy(
            np.arange(1, len(deltas) + 1),
            deltas,
            lw=1.6,
            ls=ls,
            marker=marker,
            markevery=(10 * len(curves), 60),
            label=name,
        )
        out[name] = {**_vi_numbers(sol, seconds, star), "deltas_every_10": deltas[::10]}
        rows.append(
            (
                f"`{name}`",
                str(m.nnz),
                str(sol.iterations),
                f"{seconds * 1e3:.2f}",
                f"{seconds / sol.iterations * 1e6:.1f}",
                f"{sol.residual:.1e}",
                f"{out[name]['V_error']:.1e}",
            )
        )
        if name == "stochastic":
            summary = replace(sol, seconds=seconds).summary()
        ctx.advance(1)
    spread = curve_spread(curves)
    gamma = ctx.world("deterministic").gamma
    geometric = max(
        float(np.max(np.abs(np.asarray(c) / gamma ** np.arange(len(c)) - 1))) for c in curves
    )
    ax.set_xlabel("sweep k")
    ax.set_ylabel("max |V(k) − V(k−1)|")
    ax.set_title("Value iteration: change per sweep (the four curves coincide)", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=9)
    img = ctx.save(
        fig,
        "fig-2-2-convergence.png",
        "Value iteration change per sweep",
        "The sup-norm change per sweep, one line style per world: the four curves "
        f"lie on top of each other (they differ by a factor of at most {spread:.6g} "
        "at any sweep), so they draw one line; the staggered markers show that all four "
        "are there.",
    )
    img2 = policy_figure(
        ctx,
        {n: sols[(n, "vi")].policy for n in WORLDS},
        "fig-2-2-policies.png",
        "VI",
        "The policy value iteration returns on each world (assignment 2.2 e).",
    )
    n_opt = [out[n]["optimal_states"] for n in WORLDS]
    blocks: list[Block] = [
        Text(
            "Value iteration on Q (eq. 5): `Q(x, a) ← r(x, a) + γ Σ_y P(x, a, y) max_b Q(y, b)`, "
            "stopped when (γ / (1 − γ)) · max |V(k) − V(k−1)| < 1e-8, which bounds the error of "
            "the returned values by 1e-8."
        ),
        Pre(
            summary,
            title="stochastic, sup-norm stopping rule (time: the median of the table below)",
        ),
        Table(
            (
                "world",
                "nnz(P)",
                "iterations",
                "total ms",
                "per sweep µs",
                "Bellman residual",
                "max |V − V*|",
            ),
            tuple(rows),
            caption=TIMING_METHOD.format(repeats=reps, n=2 * len(WORLDS))
            + " The same measurement is shown in 2.3."
            + load_text(ctx.cache["planner_load"]),
            align=("l",) + ("r",) * 6,
        ),
        Text(
            _cost_text(
                out,
                "per sweep",
                {n: ctx.world(n).nnz for n in WORLDS},
                max(ctx.world(n).n_states for n in WORLDS),
            )
        ),
        img,
        Text(
            _sweeps_text(out) + f" The four curves of the figure coincide: at every sweep the "
            f"largest change of one world is at most {spread:.6g} times that of another, and "
            f"each change is γᵏ⁻¹ to within a relative {geometric:.1e}: the growth of the "
            "goal's value 1 + γ + … + γᵏ⁻¹ under NoOp, the same in every world. So the curves "
            "draw a single line (told apart only by their markers)."
        ),
        img2,
        Text(
            "The policy of value iteration is optimal in "
            + ", ".join(f"{k}/{ctx.world(n).n_states}" for k, n in zip(n_opt, WORLDS, strict=True))
            + " states of the four worlds (judged by the exact Q* of 2.3, with the tie rule); "
            "where it differs from the policy of 2.3 the two actions are tied."
        ),
    ]
    return blocks, {
        "tol": 1e-8,
        "curve_spread": spread,
        "geometric_deviation": geometric,
        "load": ctx.cache["planner_load"],
        "timing_repeats": reps,
        "policy_figure": {"file": img2.file, "worlds": list(WORLDS)},
        "worlds": out,
    }


def _step_call(unit: str, n_states: int) -> str:
    """What one step of each planner is, for the cost sentences of 2.2 and 2.3."""
    if unit == "per PI step":
        return "a PI step is a scipy sparse LU solve and the numpy calls around it"
    kind = backend_name(n_states)
    why = (
        f"models below {COMPILE_MIN_STATES:,} states run the numpy kernels, no compiler"
        if kind == "numpy"
        else "compiled"
    )
    return (
        f"a sweep is one call into the {kind} sweep kernel ({why}) and the stopping test around it"
    )


def _cost_text(out: dict[str, Any], unit: str, nnz: dict[str, int], n_states: int) -> str:
    per = {n: out[n]["iteration_seconds"] for n in WORLDS}
    lo, hi = min(per.values()), max(per.values())
    work = max(nnz.values()) / min(nnz.values())
    head = (
        f"Cost {unit}: between {lo * 1e6:.1f} and {hi * 1e6:.1f} µs over the four worlds "
        f"(ratio {hi / lo:.2f}). The worlds have 15 or 16 states and {min(nnz.values())} to "
        f"{max(nnz.values())} stored transitions (ratio {work:.2f}); "
        f"{_step_call(unit, n_states)}"
    )
    if hi < 2 * lo:
        return head + (
            ", and the times differ far less than nnz(P) does: at this size the fixed cost "
            "of that call, not the O(nnz(P)) arithmetic, sets the time."
            if hi / lo < work / 2
            else "."
        )
    return head + (
        ". The four figures differ by more than 2× here (see the load average in the "
        "caption; rerun on a quiet machine)."
    )


def _sweeps_text(out: dict[str, Any]) -> str:
    its = sorted({e["iterations"] for e in out.values()})
    n = (
        f"{its[0]} sweeps on every world"
        if len(its) == 1
        else (f"between {its[0]} and {its[-1]} sweeps")
    )
    return (
        "Each sweep multiplies the error by at most γ = 0.95, and the first change is the "
        "goal's reward, 1; so the stopping rule (γ / (1 − γ)) · γᵏ < 1e-8 is met after "
        f"about log(1e-8 · (1 − γ) / γ) / log γ ≈ 417 sweeps: {n}."
    )


def build_2_3(ctx: Context) -> tuple[list[Block], dict[str, Any]]:
    reps = ctx.settings.timing_repeats
    sols, secs = planner_timings(ctx)
    rows: list[tuple[str, ...]] = []
    out: dict[str, dict[str, Any]] = {}
    fig = Figure(figsize=(10.4, 4.0), layout="constrained")
    ax_total, ax_iter = fig.subplots(1, 2)
    for name in WORLDS:
        m = ctx.world(name)
        steps: list[np.ndarray] = []
        policy_iteration(m, callback=collect(steps, "policy"))
        changes = [int(np.count_nonzero(a != b)) for a, b in zip(steps, steps[1:], strict=False)]
        pi, pi_s = sols[(name, "pi")], secs[(name, "pi")]
        vi, vi_s = sols[(name, "vi")], secs[(name, "vi")]
        same = bool(np.array_equal(vi.policy, pi.policy))
        diff = float(np.max(np.abs(vi.V - pi.V)))
        out[name] = {
            "iterations": pi.iterations,
            "V": pi.V,
            "policy": pi.policy,
            "residual": pi.residual,
            "converged": pi.converged,
            "actions_changed": changes,
            "vi_iterations": vi.iterations,
            "vi_V_max_diff": diff,
            "same_policy_as_vi": same,
            "seconds": pi_s,
            "iteration_seconds": pi_s / max(pi.iterations, 1),
            "vi_seconds": vi_s,
            "vi_iteration_seconds": vi_s / max(vi.iterations, 1),
        }
        rows.append(
            (
                f"`{name}`",
                str(vi.iterations),
                f"{vi_s * 1e3:.2f}",
                f"{vi_s / vi.iterations * 1e6:.1f}",
                str(pi.iterations),
                f"{pi_s * 1e3:.2f}",
                f"{pi_s / pi.iterations * 1e3:.3f}",
                ", ".join(map(str, changes)) or "none",
                f"{diff:.1e}",
                "yes" if same else "no",
            )
        )
        ctx.advance(1)
    x = np.arange(len(WORLDS))
    for ax, key_vi, key_pi, label in (
        (ax_total, "vi_seconds", "seconds", "total solve time (ms)"),
        (
            ax_iter,
            "vi_iteration_seconds",
            "iteration_seconds",
            "time per sweep / per improvement step (ms)",
        ),
    ):
        ax.bar(
            x - 0.2,
            [out[n][key_vi] * 1e3 for n in WORLDS],
            0.4,
            label="value iteration",
            color="#1f3b73",
        )
        ax.bar(
            x + 0.2,
            [out[n][key_pi] * 1e3 for n in WORLDS],
            0.4,
            label="policy iteration",
            color="#c0602a",
        )
        ax.set_xticks(x, list(WORLDS), fontsize=8)
        ax.set_ylabel(label)
        ax.grid(True, axis="y", alpha=0.3)
        ax.legend(fontsize=8)
    ax_iter.set_yscale("log")
    fig.suptitle(
        "Value iteration against policy iteration (median of interleaved runs)", fontsize=10
    )
    img = ctx.save(
        fig,
        "fig-2-3-times.png",
        "Solve times of value and policy iteration",
        "Left: total solve time per world; right: time per VI sweep and per PI "
        "step (log scale). Same measurement as the 2.2 table.",
    )
    img2 = policy_figure(
        ctx,
        {n: sols[(n, "pi")].policy for n in WORLDS},
        "fig-2-3-policies.png",
        "PI",
        "The policy of policy iteration on each world (assignment 2.3 e); "
        "it is the reference the other policy figures are compared with.",
    )
    pi_out = {n: {"iteration_seconds": out[n]["iteration_seconds"]} for n in WORLDS}
    blocks: list[Block] = [
        Text(
            "Policy iteration: evaluate the current policy exactly, `v = (I − γ P_π)⁻¹ r_π` "
            "(a sparse LU solve), then act greedily in its Q; stop when no action improves by "
            "more than 1e-8. It starts from the policy greedy in the immediate reward."
        ),
        Table(
            (
                "world",
                "VI iterations",
                "VI ms",
                "VI µs / sweep",
                "PI iterations",
                "PI ms",
                "PI ms / step",
                "actions changed per PI step",
                "max |V_VI − V_PI|",
                "same policy",
            ),
            tuple(rows),
            caption=TIMING_METHOD.format(repeats=reps, n=2 * len(WORLDS))
            + " The VI columns are the measurement of 2.2."
            + load_text(ctx.cache["planner_load"]),
            align=("l", "r", "r", "r", "r", "r", "r", "l", "r", "l"),
        ),
        Text(
            _cost_text(
                pi_out,
                "per PI step",
                {n: ctx.world(n).nnz for n in WORLDS},
                max(ctx.world(n).n_states for n in WORLDS),
            )
        ),
        img,
        Text(_pi_text(out)),
        img2,
    ]
    return blocks, {
        "timing_repeats": reps,
        "load": ctx.cache["planner_load"],
        "policy_figure": {"file": img2.file, "worlds": list(WORLDS)},
        "worlds": out,
    }


def _pi_text(out: dict[str, Any]) -> str:
    its = [e["iterations"] for e in out.values()]
    same = [name for name, e in out.items() if e["same_policy_as_vi"]]
    diff = max(e["vi_V_max_diff"] for e in out.values())
    agree = (
        "the same policy on every world"
        if len(same) == len(out)
        else f"the same policy on {', '.join(same) or 'no world'}"
    )
    ratio = [e["iteration_seconds"] / e["vi_iteration_seconds"] for e in out.values()]
    total = [e["vi_seconds"] / e["seconds"] for e in out.values()]
    return (
        f"Policy iteration needs {min(its)} to {max(its)} improvement steps where value "
        "iteration needs hundreds of sweeps; each step costs a sparse linear solve, "
        f"{min(ratio):.0f} to {max(ratio):.0f} times a sweep here, so PI is "
        f"{min(total):.1f} to {max(total):.1f} times faster in total. Both return the same "
        f"values (largest difference {diff:.1e}) and {agree}."
    )


SPECS = (
    SectionSpec("2.1", "Evaluating a policy", build_2_1, lambda s: len(WORLDS)),
    SectionSpec("2.2", "Value iteration", build_2_2, lambda s: len(WORLDS)),
    SectionSpec("2.3", "Policy iteration", build_2_3, lambda s: len(WORLDS)),
)
