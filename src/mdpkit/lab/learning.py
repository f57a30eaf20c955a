"""Section 3 of the handout, "Learning": assignments 3.1 - 3.4."""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.figure import Figure

from mdpkit import plot, worlds
from mdpkit.errors import ValidationError
from mdpkit.lab._core import Block, Context, Pre, SectionSpec, Table, Text, fmt, labels
from mdpkit.lab.planning import policy_figure, uniform_policy
from mdpkit.learning import Estimate, q_learning, rtdp, td0, td_lambda
from mdpkit.learning.schedules import StepSize, rescaled_linear
from mdpkit.model import MDP
from mdpkit.planning import Solution, evaluate_policy, greedy, q_from_v
from mdpkit.planning.kernels import TIE_TOL, optimal_actions, policy_optimal
from mdpkit.plot.grid import grid_axes
from mdpkit.plot.text import policy_text

__all__ = ["SPECS", "policy_check", "schedules_table"]

WORLDS = worlds.LAB_WORLDS
#: Transitions between restarts from a uniformly random state, for every learner of the lab.
EPISODE = 10


def td_step(mdp: MDP) -> StepSize:
    """The step size of TD(0) and TD(λ) in the lab: rescaled linear, per state visit."""
    return rescaled_linear(mdp.gamma, by="state")


def q_step(mdp: MDP) -> StepSize:
    """The step size of Q-learning in the lab: rescaled linear, per state-action visit."""
    return rescaled_linear(mdp.gamma, by="pair")


def step_formula(step: StepSize) -> str:
    """``α(n)`` of a schedule written out, e.g. ``20 / (n + 19)``."""
    c, w, n0 = step.scale, step.omega, step.offset
    if w == 0:
        return f"{c:g} (constant)"
    core = f"{1 + n0:.4g} / (n + {n0:.4g})" if n0 else "1 / n"
    core = core if w == 1 else f"({core})^{w:g}"
    return core if c == 1 else f"{c:g} · {core}"


COUNTS = {
    "state": "visits to the state",
    "pair": "visits to the state-action pair",
    "global": "all samples so far",
}


def schedules_table(mdp: MDP) -> Table:
    """Every learner's step size, what its ``n`` counts, its behaviour and its restarts."""
    td, q = td_step(mdp), q_step(mdp)
    rows = (
        ("TD(0) (3.1), TD(λ) (3.3)", step_formula(td), COUNTS[td.by], "the policy evaluated"),
        ("Q-learning (3.2)", step_formula(q), COUNTS[q.by], "uniformly random actions"),
        (
            "RTDP (3.4)",
            "1 / n in eq. 11 (empirical frequencies); r by assignment",
            COUNTS["pair"],
            "uniformly random actions",
        ),
    )
    return Table(
        ("learner", "step size α(n)", "n counts", "actions"),
        rows,
        align=("l", "l", "l", "l"),
        caption=f"Every learner restarts from a uniformly random state every {EPISODE} "
        "transitions. The TD and Q-learning schedule is the rescaled linear "
        f"rule α = 1 / (1 + (1 − γ)(n − 1)) at γ = {mdp.gamma:g}.",
    )


def final_error(est: Estimate) -> float:
    """The last point of the learning curve: ``max |estimate - exact|`` after all samples."""
    err = est.history.error
    if err is None:
        raise ValidationError("the learner ran without reference=, so it has no error curve")
    return float(err[-1])


def learned(est: Estimate) -> tuple[np.ndarray, np.ndarray]:
    """``(Q, greedy policy)`` of a Q-learning or RTDP estimate."""
    if est.Q is None or est.policy is None:
        raise ValidationError(f"{est.algorithm} estimates no Q")
    return est.Q, est.policy


def curve(est: Estimate) -> dict[str, Any]:
    """The learning curve for ``results.json``: samples and max-norm error at each checkpoint."""
    return {"steps": est.history.steps, "error": est.history.error}


def policy_check(mdp: MDP, star: Solution, policy: np.ndarray, bound: float) -> dict[str, Any]:
    """How good a learned greedy ``policy`` is, judged by the exact ``Q*``.

    ``gap[x] = V*(x) - Q*(x, policy(x))`` is 0 where the action is optimal. A greedy policy of
    an estimate within ``e`` of ``Q*`` (max norm) has every gap at most ``2 e``: ``bound``.
    ``value_loss`` is ``max_x V*(x) - V^policy(x)`` (exact evaluation).
    """
    S = mdp.n_states
    gap = star.V - star.Q[np.arange(S), policy]
    optimal = policy_optimal(star.Q, policy)
    gap[optimal] = 0.0
    loss = float(np.max(star.V - evaluate_policy(mdp, policy)))
    loss = loss if loss > TIE_TOL else 0.0
    return {
        "policy": policy,
        "optimal_states": int(optimal.sum()),
        "suboptimal_states": np.flatnonzero(~optimal) + 1,
        "max_gap": float(gap.max()),
        "gap_bound": bound,
        "within_bound": bool(gap.max() <= bound + TIE_TOL),
        "value_loss": loss,
    }


def suboptimal_text(checks: list[dict[str, Any]]) -> str:
    """A sentence on the learned actions that are not exactly optimal, from ``policy_check``s."""
    bad = sum(len(c["suboptimal_states"]) for c in checks)
    inside = all(c["within_bound"] for c in checks)
    loss = max(c["value_loss"] for c in checks)
    if bad == 0:
        return "Every learned greedy action is optimal."
    which = (
        "1 learned greedy action is not exactly optimal; it is"
        if bad == 1
        else f"{bad} learned greedy actions are not exactly optimal; each of them is"
    )
    return (
        f"{which} "
        + (
            "worse than the best action by less than the bound, i.e. by less than the "
            "estimation error can resolve: those states have nearly tied actions. "
            if inside
            else "not all within the bound. "
        )
        + f"Following the learned policies loses at most {fmt(loss, 3)} of value."
    )


def _curves_figure(panels: list[tuple[str, dict[str, Estimate]]]) -> Figure:
    fig = Figure(figsize=(6.2 * len(panels), 4.2), layout="constrained")
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    for ax, (title, results) in zip(axes, panels, strict=True):
        plot.learning_curve(results, ax=ax, title=title)
    return fig


def _check_cells(m: MDP, chk: dict[str, Any]) -> tuple[str, ...]:
    return (
        f"{chk['optimal_states']}/{m.n_states}",
        fmt(chk["max_gap"], 3),
        fmt(chk["gap_bound"], 3),
        "yes" if chk["within_bound"] else "no",
        fmt(chk["value_loss"], 3),
    )


CHECK_HEADER = ("optimal actions", "largest gap", "bound", "within", "value loss")


def build_3_1(ctx: Context) -> tuple[list[Block], dict[str, Any]]:
    n = ctx.settings.learn_steps
    out, rows = {}, []
    random_runs: dict[str, Estimate] = {}
    optimal_runs: dict[str, Estimate] = {}
    for name in WORLDS:
        m, star = ctx.world(name), ctx.optimal(name)
        unif = uniform_policy(m)
        V_unif = evaluate_policy(m, unif)
        est_r = td0(
            m,
            unif,
            n_steps=n,
            rng=ctx.rng("3.1", name, "random"),
            reference=V_unif,
            step_size=td_step(m),
            episode_length=EPISODE,
        )
        ctx.advance(1)
        est = td0(
            m,
            star.policy,
            n_steps=n,
            rng=ctx.rng("3.1", name, "optimal"),
            reference=star.V,
            step_size=td_step(m),
            episode_length=EPISODE,
        )
        ctx.advance(1)
        err_r = final_error(est_r)
        err = final_error(est)
        learned = greedy(q_from_v(m, est.V), TIE_TOL)
        chk = policy_check(m, star, learned, 2 * m.gamma * err)
        out[name] = {
            "random": {
                "V": est_r.V,
                "V_exact": V_unif,
                "final_error": err_r,
                "curve": curve(est_r),
                "seconds": est_r.seconds,
            },
            "optimal": {
                "V": est.V,
                "final_error": err,
                "curve": curve(est),
                **chk,
                "seconds": est.seconds,
            },
        }
        random_runs[name] = est_r
        optimal_runs[name] = est
        rows.append((f"`{name}`", fmt(err_r, 3), fmt(err, 3), *_check_cells(m, chk)))
    img = ctx.save(
        _curves_figure(
            [("TD(0), random policy", random_runs), ("TD(0), optimal policy", optimal_runs)]
        ),
        "fig-3-1-td0.png",
        "TD(0) learning curves",
        "TD(0): max |V − V^π| against the number of samples, for the random and the "
        "optimal policy on each world.",
    )
    det = ctx.world("deterministic")
    blocks: list[Block] = [
        Text(
            f"TD(0) (eq. 7) from {n:,} samples per run: one walker follows the policy and "
            f"restarts from a uniformly random state every {EPISODE} steps, so every state is "
            f"sampled; the step size of state x after its n-th visit is "
            f"{step_formula(td_step(det))} = 1 / (1 + (1 − γ)(n − 1)). The exact answer is "
            "the sparse linear solve of assignment 2.1. The step sizes and restarts of every "
            "learner of section 3:"
        ),
        schedules_table(det),
        img,
        Text(
            "Final errors, and the greedy policy of Q = r + γPV from the learned values of the "
            "optimal policy (assignment 3.1 h), judged by the exact Q*: how many of its actions "
            "are optimal, the largest gap V*(x) − Q*(x, π(x)), the bound 2γ·max|V − V*| that "
            "this gap cannot exceed, and the value lost by following the learned policy, "
            "max (V* − V^π)."
        ),
        Table(
            ("world", "error, random π", "error, optimal π", *CHECK_HEADER),
            tuple(rows),
            align=("l",) + ("r",) * 5 + ("l", "r"),
        ),
        Text(suboptimal_text([out[name]["optimal"] for name in WORLDS])),
    ]
    return blocks, {"n_steps": n, "worlds": out}


def build_3_2(ctx: Context) -> tuple[list[Block], dict[str, Any]]:
    n = ctx.settings.learn_steps
    out, rows, pair_rows = {}, [], []
    first: dict[str, Estimate] = {}
    pair: list[Estimate] = []
    for name in WORLDS:
        m, star = ctx.world(name), ctx.optimal(name)
        runs = []
        entry: dict[str, Any] = {}
        for k in (1, 2):
            est = q_learning(
                m,
                n_steps=n,
                rng=ctx.rng("3.2", name, k),
                reference=star.Q,
                step_size=q_step(m),
                episode_length=EPISODE,
            )
            ctx.advance(1)
            err = final_error(est)
            Q, pol = learned(est)
            chk = policy_check(m, star, pol, 2 * err)
            entry[f"run_{k}"] = {
                "Q": Q,
                "V": est.V,
                "final_error": err,
                "V_error": float(np.max(np.abs(est.V - star.V))),
                "curve": curve(est),
                **chk,
                "seconds": est.seconds,
            }
            runs.append(est)
        differ = np.flatnonzero(learned(runs[0])[1] != learned(runs[1])[1])
        v_diff = float(np.max(np.abs(runs[0].V - runs[1].V)))
        entry.update(policies_differ_in=differ + 1, V_max_diff=v_diff)
        out[name] = entry
        first[name] = runs[0]
        if name == "deterministic":
            pair = runs
        for k in (1, 2):
            e = entry[f"run_{k}"]
            rows.append(
                (
                    f"`{name}`",
                    str(k),
                    fmt(e["final_error"], 3),
                    fmt(e["V_error"], 3),
                    *_check_cells(m, e),
                )
            )
        tied = np.flatnonzero(optimal_actions(star.Q).sum(axis=1) > 1)
        entry["differ_only_where_tied"] = bool(np.all(np.isin(differ, tied)))
        bound = entry["run_1"]["V_error"] + entry["run_2"]["V_error"]
        pair_rows.append(
            (f"`{name}`", labels(m, differ), labels(m, tied), fmt(v_diff, 3), fmt(bound, 3))
        )
    img = ctx.save(
        _curves_figure([("Q-learning, first run", first)]),
        "fig-3-2-qlearning.png",
        "Q-learning learning curves",
        "Q-learning: max |Q − Q*| against the number of samples (first run).",
    )
    det = ctx.world("deterministic")
    fig, axes = grid_axes(2)
    for ax, est, k in zip(axes, pair, (1, 2), strict=True):
        plot.policy(det, learned(est)[1], ax=ax, title=f"deterministic, run {k}")
    img2 = ctx.save(
        fig,
        "fig-3-2-policies.png",
        "Greedy policies of two Q-learning runs",
        "Greedy policies of two Q-learning runs on the deterministic world.",
    )
    img3 = policy_figure(
        ctx,
        {name: learned(first[name])[1] for name in WORLDS},
        "fig-3-2-all-policies.png",
        "Q-learning",
        "The greedy policy of the first Q-learning run on every world (assignment 3.2 f).",
    )
    d = out["deterministic"]
    blocks: list[Block] = [
        Text(
            f"Q-learning (eq. 8) from {n:,} samples per run, with uniformly random actions "
            f"(any behaviour that tries every action will do) and restarts every {EPISODE} "
            f"steps; step size {step_formula(q_step(det))} with n the visits to the pair. Each "
            "world is learned twice, from two different seeds."
        ),
        img,
        Table(
            ("world", "run", "max |Q − Q*|", "max |V − V*|", *CHECK_HEADER),
            tuple(rows),
            caption="The bound on the gap of a greedy action is 2·max|Q − Q*|.",
            align=("l", "l", "r", "r", "r", "r", "r", "l", "r"),
        ),
        Text(suboptimal_text([out[name][f"run_{k}"] for name in WORLDS for k in (1, 2)])),
        img3,
        Text(
            "Assignment 3.2 (g), the two runs side by side: where their greedy policies "
            "differ, where Q* itself has tied optimal actions, and how far apart their values "
            "are (at most the sum of their errors):"
        ),
        Table(
            (
                "world",
                "policies differ in",
                "tied in Q*",
                "max |V₁ − V₂|",
                "max|V₁ − V*| + max|V₂ − V*|",
            ),
            tuple(pair_rows),
            align=("l", "l", "l", "r", "r"),
        ),
        img2,
        Pre(
            policy_text(det, learned(pair[0])[1]) + "\n\n" + policy_text(det, learned(pair[1])[1]),
            title="deterministic, run 1 then run 2",
        ),
        Text(_two_runs_text(det, d)),
    ]
    return blocks, {
        "n_steps": n,
        "worlds": out,
        "policy_figure": {"file": img3.file, "worlds": list(WORLDS)},
    }


def _two_runs_text(det: MDP, d: dict[str, Any]) -> str:
    differ = np.asarray(d["policies_differ_in"], dtype=int) - 1
    if differ.size == 0:
        return (
            "On the deterministic world the two runs happen to pick the same actions; their "
            f"values agree to {fmt(d['V_max_diff'], 2)}."
        )
    why = (
        "All of them are states where several actions are optimal (S and E both lead to "
        "the goal by a shortest path): which of the tied Q-values comes out highest depends "
        "on the samples, and either choice is optimal."
        if d["differ_only_where_tied"]
        else "Some of them are not ties of Q*: there the estimate has not yet separated the "
        "actions."
    )
    return (
        f"On the deterministic world the two runs choose different actions in "
        f"{differ.size} states ({labels(det, differ)}), yet their values agree to "
        f"{fmt(d['V_max_diff'], 2)}. {why}"
    )


def _mean_se(a: np.ndarray) -> tuple[float, float]:
    """Mean and standard error of a sample (no error for one value)."""
    return float(a.mean()), float(a.std(ddof=1) / np.sqrt(a.size)) if a.size > 1 else 0.0


def return_variance(mdp: MDP, policy: np.ndarray, V: np.ndarray, steps: int) -> np.ndarray:
    r"""Variance of the ``h``-step return bootstrapped on ``V = V^π``, per state, ``h = 0..steps``.

    With :math:`G_h(x) = r(x, a) + γ G_{h-1}(y)`, :math:`G_0 = V`, every :math:`G_h(x)` has
    mean :math:`V^π(x)`, so by the law of total variance

    .. math:: \operatorname{Var} G_h = v_1 + γ^2 P_π \operatorname{Var} G_{h-1},
              \qquad v_1(x) = \mathbb E[(r + γ V(y))^2] - V(x)^2,

    exactly, from the model. ``policy`` is ``(S,)`` actions or ``(S, A)`` probabilities.
    Returns ``(steps + 1, S)``.
    """
    S, A, g = mdp.n_states, mdp.n_actions, mdp.gamma
    pi = np.eye(A)[policy] if np.ndim(policy) == 1 else np.asarray(policy, dtype=np.float64)
    P = mdp.dense_P()
    target = mdp.r[:, :, None] + g * V[None, None, :]
    v1 = np.einsum("xa,xay,xay->x", pi, P, target**2) - V**2
    P_pi = np.einsum("xa,xay->xy", pi, P)
    out = np.zeros((steps + 1, S))
    for h in range(1, steps + 1):
        out[h] = v1 + g**2 * (P_pi @ out[h - 1])
    return np.maximum(out, 0.0)


def build_3_3(ctx: Context) -> tuple[list[Block], dict[str, Any]]:
    n = ctx.settings.lambda_steps
    lambdas = ctx.settings.lambdas
    seeds = ctx.settings.lambda_seeds
    out: dict[str, Any] = {}
    errs: dict[str, dict[str, np.ndarray]] = {"random": {}, "optimal": {}}
    good: dict[str, np.ndarray] = {}
    misses: dict[str, dict[int, int]] = {}
    rows_opt, rows_rand = [], []
    for name in WORLDS:
        m, star = ctx.world(name), ctx.optimal(name)
        unif = uniform_policy(m)
        V_unif = evaluate_policy(m, unif)
        e_r = np.zeros((seeds, len(lambdas)))
        e_o = np.zeros((seeds, len(lambdas)))
        g_o = np.zeros((seeds, len(lambdas)))
        entry: dict[str, Any] = {}
        missed: dict[int, int] = {}
        for j, lam in enumerate(lambdas):
            runs = []
            for i in range(seeds):
                est_r = td_lambda(
                    m,
                    unif,
                    lam=lam,
                    n_steps=n,
                    step_size=td_step(m),
                    episode_length=EPISODE,
                    reference=V_unif,
                    rng=ctx.rng("3.3", name, "random", i),
                )
                est = td_lambda(
                    m,
                    star.policy,
                    lam=lam,
                    n_steps=n,
                    step_size=td_step(m),
                    episode_length=EPISODE,
                    reference=star.V,
                    rng=ctx.rng("3.3", name, "optimal", i),
                )
                ctx.advance(1)
                err = final_error(est)
                chk = policy_check(m, star, greedy(q_from_v(m, est.V), TIE_TOL), 2 * m.gamma * err)
                e_r[i, j], e_o[i, j], g_o[i, j] = final_error(est_r), err, chk["optimal_states"]
                for x in chk["suboptimal_states"]:
                    missed[int(x)] = missed.get(int(x), 0) + 1
                runs.append({"final_error": err, "random_final_error": final_error(est_r), **chk})
            entry[f"{lam:g}"] = {"lambda": lam, "runs": runs}
        errs["random"][name], errs["optimal"][name], good[name] = e_r, e_o, g_o
        misses[name] = missed
        out[name] = {
            "lambdas": entry,
            "optimal_errors": e_o,
            "random_errors": e_r,
            "greedy_optimal_states": g_o,
            "missed_states": missed,
            "smallest_gap": _smallest_gap(star),
        }
        rows_rand.append((f"`{name}`", *(_cell(e_r[:, j]) for j in range(len(lambdas)))))
        rows_opt.append(
            (
                f"`{name}`",
                *(
                    f"{_cell(e_o[:, j])} ({fmt(g_o[:, j].mean(), 3)}/{m.n_states})"
                    for j in range(len(lambdas))
                ),
            )
        )
    fig = Figure(figsize=(12.4, 4.2), layout="constrained")
    axes = fig.subplots(1, 2)
    for ax, key, title in (
        (axes[0], "random", "random policy: max |V − V^π|"),
        (axes[1], "optimal", "optimal policy: max |V − V*|"),
    ):
        plot.error_bar_curves(
            lambdas,
            errs[key],
            ax=ax,
            xlabel="λ",
            logy=True,
            ylabel="final max-norm error",
            title=f"TD(λ), {title}, mean ± s.e. over {seeds} seeds",
        )
    img = ctx.save(
        fig,
        "fig-3-3-td-lambda.png",
        "TD(lambda) final errors against lambda",
        f"Final error of TD(λ) after {n:,} samples against λ, one curve per world: "
        f"mean over {seeds} seeds with one standard error (within a seed every λ "
        "sees the same samples).",
    )
    head = ("world", *(f"λ = {lam:g}" for lam in lambdas))
    verdict = {name: _lambda_verdict(errs["optimal"][name], lambdas) for name in WORLDS}
    verdict_r = {name: _lambda_verdict(errs["random"][name], lambdas) for name in WORLDS}
    variance: dict[str, dict[str, list[float]]] = {}
    for name in WORLDS:
        m, star = ctx.world(name), ctx.optimal(name)
        unif = uniform_policy(m)
        variance[name] = {
            key: [
                float(v.mean())
                for v in return_variance(m, pol, evaluate_policy(m, pol), EPISODE)[[1, EPISODE]]
            ]
            for key, pol in (("random", unif), ("optimal", star.policy))
        }
    blocks: list[Block] = [
        Text(
            f"TD(λ) with accumulating eligibility traces (eq. 10), {n:,} samples per run, "
            f"step size {step_formula(td_step(ctx.world('deterministic')))} per state visit "
            f"(the schedule of 3.1), {seeds} seeds per λ. Within a seed all λ see the same "
            "samples, and λ = 0 reproduces TD(0) exactly."
        ),
        Text(
            f"**The traces are cut.** The walker restarts from a random state every {EPISODE} "
            "transitions and the traces are cleared there, so a reward is carried back at "
            f"most {EPISODE} steps and the last update before the cut bootstraps on V: "
            f"λ = 1 here is TD(1) on {EPISODE}-step pieces, not a Monte-Carlo return of the "
            "whole discounted sum."
        ),
        img,
        Table(
            head,
            tuple(rows_rand),
            caption=f"Final max |V − V^π| for the random policy, mean ± s.e. over {seeds} seeds.",
            align=("l",) + ("r",) * len(lambdas),
        ),
        Table(
            head,
            tuple(rows_opt),
            caption=f"Final max |V − V*| for the optimal policy, mean ± s.e. over {seeds} "
            "seeds; in brackets, the mean number of states where the greedy action "
            "of Q = r + γPV is optimal.",
            align=("l",) + ("r",) * len(lambdas),
        ),
        Text(_which_lambda_text(verdict, verdict_r)),
        Table(
            ("world", "policy", "Var of r + γV(y)", f"Var of the {EPISODE}-step return", "ratio"),
            tuple(
                (
                    f"`{name}`",
                    key,
                    fmt(v[0], 3),
                    fmt(v[1], 3),
                    fmt(v[1] / v[0], 3) if v[0] > 1e-12 else "n/a",
                )
                for name in WORLDS
                for key, v in variance[name].items()
            ),
            align=("l", "l", "r", "r", "r"),
            caption="Variance of the one-step TD target and of the return over a whole "
            f"{EPISODE}-step piece (bootstrapped on V^π at the cut), exactly from the model, "
            "averaged over the states.",
        ),
        Text(_variance_text(variance, verdict, verdict_r)),
        Text(_greedy_text(out, ctx)),
    ]
    return blocks, {
        "n_steps": n,
        "lambdas": list(lambdas),
        "seeds": seeds,
        "best_lambda": {n_: v["best"] for n_, v in verdict.items()},
        "verdict": {n_: {k: v for k, v in d.items() if k != "text"} for n_, d in verdict.items()},
        "best_lambda_random": {n_: v["best"] for n_, v in verdict_r.items()},
        "verdict_random": {
            n_: {k: v for k, v in d.items() if k != "text"} for n_, d in verdict_r.items()
        },
        "return_variance": variance,
        "worlds": out,
    }


def _which_lambda_text(verdict: dict[str, Any], verdict_r: dict[str, Any]) -> str:
    zero = {
        key: [n for n in WORLDS if v[n]["best"] == 0.0]
        for key, v in (("random", verdict_r), ("optimal", verdict))
    }
    head = (
        "**Which λ, per policy.** The answer depends on the policy evaluated: λ = 0 has the "
        f"smallest mean error on {len(zero['random'])} of the {len(WORLDS)} worlds for the "
        f"random policy and on {len(zero['optimal'])} for the optimal policy."
    )
    opt = " ".join(verdict[n]["text"].format(world=f"`{n}`") for n in WORLDS)
    rand = " ".join(verdict_r[n]["text"].format(world=f"`{n}`") for n in WORLDS)
    return f"{head} For the optimal policy: {opt} For the random policy: {rand}"


def _variance_text(
    variance: dict[str, Any], verdict: dict[str, Any], verdict_r: dict[str, Any]
) -> str:
    noisy = [(n, k, v[1] / v[0]) for n in WORLDS for k, v in variance[n].items() if v[0] > 1e-12]
    quiet = [(n, k) for n in WORLDS for k, v in variance[n].items() if v[1] <= 1e-12]
    lo, hi = min(r for *_, r in noisy), max(r for *_, r in noisy)
    text = (
        "Why larger λ tends to cost more where the returns are noisy: TD(λ) moves V toward "
        "a mix of "
        "n-step returns with weights ∝ λⁿ⁻¹, and a longer return adds up more random "
        "transitions (and, under the random policy, random actions), so it has more "
        f"variance. Wherever the returns vary, the {EPISODE}-step return's variance is "
        f"{fmt(lo, 3)} to {fmt(hi, 3)} times that of the one-step target (the table)."
    )
    if quiet:
        names = ", ".join(f"`{n}` under the {k} policy" for n, k in quiet)
        wins = [f"λ = {(verdict if k == 'optimal' else verdict_r)[n]['best']:g}" for n, k in quiet]
        text += (
            f" On {names} every return is certain (variance 0): there is no noise to "
            "average, a longer return only removes the bias of bootstrapping on a V that is "
            f"still wrong, and the best mean error is at {', '.join(wins)}."
        )
    return text


def _cell(a: np.ndarray) -> str:
    mean, se = _mean_se(a)
    return f"{fmt(mean, 3)} ± {fmt(se, 2)}"


def _smallest_gap(star: Solution) -> dict[str, Any]:
    """Per state the gap between the best and the second-best action of ``Q*`` (ties: 0)."""
    top2 = np.sort(star.Q, axis=1)[:, -2:]
    gap = top2[:, 1] - top2[:, 0]
    gap[optimal_actions(star.Q).sum(axis=1) > 1] = 0.0
    return {"gaps": gap, "smallest_untied": float(gap[gap > 0].min()) if np.any(gap > 0) else 0.0}


def _lambda_verdict(err: np.ndarray, lambdas: tuple[float, ...]) -> dict[str, Any]:
    """Best λ by mean error, and whether it beats λ = 0 by more than two paired s.e."""
    mean = err.mean(axis=0)
    best = int(np.argmin(mean))
    d = err[:, best] - err[:, 0]
    dm, dse = _mean_se(d)
    sig = best != 0 and dm < -2 * dse
    worst = int(np.argmax(mean))
    dw = err[:, worst] - err[:, 0]
    wm, wse = _mean_se(dw)
    worse = worst != 0 and wm > 2 * wse
    lam_b, lam_w = lambdas[best], lambdas[worst]
    if best == 0:
        head = "On {world} λ = 0 has the smallest mean error"
    elif sig:
        head = (
            f"On {{world}} λ = {lam_b:g} beats λ = 0 (error {fmt(mean[best], 3)} against "
            f"{fmt(mean[0], 3)}, a paired difference of {fmt(-dm, 3)} ± {fmt(dse, 2)})"
        )
    else:
        head = (
            f"On {{world}} the best mean, at λ = {lam_b:g}, is within two standard errors "
            f"of λ = 0 ({fmt(mean[best], 3)} against {fmt(mean[0], 3)})"
        )
    tail = f"; λ = {lam_w:g} is worse than λ = 0 by {fmt(wm, 3)} ± {fmt(wse, 2)}." if worse else "."
    return {
        "best": lam_b,
        "best_beats_lambda0": bool(sig),
        "worst": lam_w,
        "worst_loses_to_lambda0": bool(worse),
        "text": head + tail,
    }


def _greedy_text(out: dict[str, Any], ctx: Context) -> str:
    parts = []
    for name in WORLDS:
        missed = out[name]["missed_states"]
        if not missed:
            continue
        gaps = out[name]["smallest_gap"]["gaps"]
        errs = out[name]["optimal_errors"]
        runs = errs.size
        states = sorted(missed)
        parts.append(
            f"`{name}`: state(s) "
            + ", ".join(
                f"{x} (gap {fmt(gaps[x - 1], 2)}, missed in {missed[x]} of {runs} runs)"
                for x in states
            )
            + f", against errors of {fmt(errs.min(), 2)} to {fmt(errs.max(), 2)}"
        )
    if not parts:
        return (
            "**Greedy policies.** The greedy policy of every learned V is optimal in every "
            "state, for every λ and seed."
        )
    inside = all(
        r["within_bound"]
        for name in WORLDS
        for e in out[name]["lambdas"].values()
        for r in e["runs"]
    )
    return (
        "**Greedy policies.** The greedy policy of Q = r + γPV from a learned V misses "
        "some optimal actions. A greedy action's gap V*(x) − Q*(x, π(x)) is at most "
        "2γ·max|V − V*|, and "
        + (
            "in every run every miss is within that bound: "
            if inside
            else "not every miss is within that bound: "
        )
        + "the states missed are those whose best two actions are closer (gap below) "
        "than the error can resolve — "
        + "; ".join(parts)
        + ". They are near-ties that the estimation error hides; a smaller error (more "
        "samples) is needed to resolve them."
    )


def build_3_4(ctx: Context) -> tuple[list[Block], dict[str, Any]]:
    n = ctx.settings.learn_steps
    out, rows = {}, []
    runs: dict[str, Estimate] = {}
    for name in WORLDS:
        m, star = ctx.world(name), ctx.optimal(name)
        est = rtdp(m, n_steps=n, rng=ctx.rng("3.4", name), reference=star.Q, episode_length=EPISODE)
        ctx.advance(1)
        err = final_error(est)
        Q, pol = learned(est)
        chk = policy_check(m, star, pol, 2 * err)
        if est.P is None or est.r is None or est.history.p_row_error is None:
            raise ValidationError("rtdp returned no estimated model")
        p_err = float(abs(est.P - m.P).max())
        r_err = float(np.max(np.abs(est.r - m.r)))
        row_err = float(np.max(est.history.p_row_error))
        out[name] = {
            "Q": Q,
            "final_error": err,
            "V_error": float(np.max(np.abs(est.V - star.V))),
            "P_error": p_err,
            "r_error": r_err,
            "max_row_sum_error": row_err,
            "unvisited_pairs": int(np.count_nonzero(est.visits == 0)),
            "least_visits": int(est.visits.min()),
            "n_entries": int(m.nnz),
            "curve": curve(est),
            **chk,
            "seconds": est.seconds,
        }
        runs[f"RTDP, {name}"] = est
        rows.append(
            (
                f"`{name}`",
                fmt(err, 3),
                fmt(p_err, 3),
                fmt(r_err, 3),
                f"{row_err:.1e}",
                *_check_cells(m, chk),
            )
        )
    img = ctx.save(
        _curves_figure([("RTDP", runs)]),
        "fig-3-4-rtdp.png",
        "RTDP learning curves",
        "RTDP: max |Q − Q*| against the number of samples, one curve per world.",
    )
    img2 = policy_figure(
        ctx,
        {name: out[name]["policy"] for name in WORLDS},
        "fig-3-4-policies.png",
        "RTDP",
        "The greedy policy of RTDP's Q on every world (assignment 3.4 f).",
    )
    blocks: list[Block] = [
        Text(
            f"RTDP (eqs. 11 - 12) from {n:,} uniformly random samples, restarting every "
            f"{EPISODE} steps: the model is estimated by visit counts (P starts as a self-loop, "
            "a stochastic matrix, and stays one; the step of eq. 11 is 1/N(x, a), so the "
            "estimate is the empirical frequency) and the reward by assignment; after each "
            "sample the visited Q(x, a) is backed up through the estimated model."
        ),
        img,
        Table(
            (
                "world",
                "max |Q − Q*|",
                "max |P̂ − P|",
                "max |r̂ − r|",
                "max |row sum − 1|",
                *CHECK_HEADER,
            ),
            tuple(rows),
            caption="The row-sum column is the largest deviation over all checkpoints.",
            align=("l",) + ("r",) * 7 + ("l", "r"),
        ),
        Text(_rtdp_text(out)),
        img2,
        Text(suboptimal_text([out[name] for name in WORLDS])),
    ]
    return blocks, {
        "n_steps": n,
        "worlds": out,
        "policy_figure": {"file": img2.file, "worlds": list(WORLDS)},
    }


def _rtdp_text(out: dict[str, Any]) -> str:
    det = out["deterministic"]
    exact = det["P_error"] == 0 and det["final_error"] < 1e-9
    first = (
        "On the deterministic world one visit per pair reveals the model exactly, so "
        f"RTDP ends at Q* itself (error {det['final_error']:.1e}). "
        if exact
        else ""
    )
    noisy = [n for n in WORLDS if n != "deterministic"]
    least = min(out[n]["least_visits"] for n in noisy)
    worst = max(out[n]["P_error"] for n in noisy)
    sd = 0.5 / np.sqrt(least)
    return (
        first + f"On the noisy worlds the estimated model is off by at most {fmt(worst, 3)} "
        f"per entry. Each row is a frequency estimate; the least visited pair was tried "
        f"{least:,} times, and a frequency from N samples has a standard deviation of at most "
        f"0.5 / √N = {fmt(sd, 3)} there. The largest error over the "
        f"{sum(out[n]['n_entries'] for n in noisy):,} stored entries is {fmt(worst / sd, 2)} "
        "such standard deviations: sampling noise, and the error of Q follows it. The "
        "estimated rows stay stochastic throughout (the row-sum column)."
    )


SPECS = (
    SectionSpec("3.1", "TD(0)", build_3_1, lambda s: 2 * len(WORLDS)),
    SectionSpec("3.2", "Q-learning", build_3_2, lambda s: 2 * len(WORLDS)),
    SectionSpec("3.3", "TD(λ)", build_3_3, lambda s: len(WORLDS) * len(s.lambdas) * s.lambda_seeds),
    SectionSpec("3.4", "Model-based learning: RTDP", build_3_4, lambda s: len(WORLDS)),
)
