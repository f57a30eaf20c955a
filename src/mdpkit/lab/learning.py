"""Section 3 of the handout, "Learning": assignments 3.1 - 3.4."""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.figure import Figure

from mdpkit import plot, worlds
from mdpkit.errors import ValidationError
from mdpkit.lab._core import Block, Context, Pre, SectionSpec, Table, Text, fmt, labels
from mdpkit.lab.planning import TIE_TOL, uniform_policy
from mdpkit.learning import Estimate, q_learning, rtdp, td0, td_lambda
from mdpkit.model import MDP
from mdpkit.planning import Solution, evaluate_policy, greedy, q_from_v
from mdpkit.plot.grid import grid_axes
from mdpkit.plot.text import policy_text

__all__ = ["SPECS", "policy_check"]

WORLDS = worlds.LAB_WORLDS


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
    optimal = gap <= TIE_TOL
    gap[optimal] = 0.0
    loss = float(np.max(star.V - evaluate_policy(mdp, policy)))
    loss = loss if loss > TIE_TOL else 0.0
    return {"policy": policy, "optimal_states": int(optimal.sum()),
            "suboptimal_states": np.flatnonzero(~optimal) + 1, "max_gap": float(gap.max()),
            "gap_bound": bound, "within_bound": bool(gap.max() <= bound + TIE_TOL),
            "value_loss": loss}


def suboptimal_text(checks: list[dict[str, Any]]) -> str:
    """A sentence on the learned actions that are not exactly optimal, from ``policy_check``s."""
    bad = sum(len(c["suboptimal_states"]) for c in checks)
    inside = all(c["within_bound"] for c in checks)
    loss = max(c["value_loss"] for c in checks)
    if bad == 0:
        return "Every learned greedy action is optimal."
    which = ("1 learned greedy action is not exactly optimal; it is" if bad == 1 else
             f"{bad} learned greedy actions are not exactly optimal; each of them is")
    return (f"{which} "
            + ("worse than the best action by less than the bound, i.e. by less than the "
               "estimation error can resolve: those states have nearly tied actions. "
               if inside else "not all within the bound. ")
            + f"Following the learned policies loses at most {fmt(loss, 3)} of value.")


def _curves_figure(panels: list[tuple[str, dict[str, Estimate]]]) -> Figure:
    fig = Figure(figsize=(6.2 * len(panels), 4.2), layout="constrained")
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    for ax, (title, results) in zip(axes, panels, strict=True):
        plot.learning_curve(results, ax=ax, title=title)
    return fig


def _check_cells(m: MDP, chk: dict[str, Any]) -> tuple[str, ...]:
    return (f"{chk['optimal_states']}/{m.n_states}", fmt(chk["max_gap"], 3),
            fmt(chk["gap_bound"], 3), "yes" if chk["within_bound"] else "no",
            fmt(chk["value_loss"], 3))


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
        est_r = td0(m, unif, n_steps=n, rng=ctx.rng("3.1", name, "random"), reference=V_unif)
        ctx.advance(1)
        est = td0(m, star.policy, n_steps=n, rng=ctx.rng("3.1", name, "optimal"),
                  reference=star.V)
        ctx.advance(1)
        err_r = final_error(est_r)
        err = final_error(est)
        learned = greedy(q_from_v(m, est.V), TIE_TOL)
        chk = policy_check(m, star, learned, 2 * m.gamma * err)
        out[name] = {
            "random": {"V": est_r.V, "V_exact": V_unif, "final_error": err_r,
                       "curve": curve(est_r), "seconds": est_r.seconds},
            "optimal": {"V": est.V, "final_error": err, "curve": curve(est), **chk,
                        "seconds": est.seconds},
        }
        random_runs[name] = est_r
        optimal_runs[name] = est
        rows.append((f"`{name}`", fmt(err_r, 3), fmt(err, 3), *_check_cells(m, chk)))
    img = ctx.save(_curves_figure([("TD(0), random policy", random_runs),
                                   ("TD(0), optimal policy", optimal_runs)]),
                   "fig-3-1-td0.png", "TD(0) learning curves",
                   "TD(0): max |V − V^π| against the number of samples, for the random and the "
                   "optimal policy on each world.")
    blocks: list[Block] = [
        Text(f"TD(0) (eq. 7) from {n:,} samples per run: one walker follows the policy and "
             "restarts from a uniformly random state every 10 steps, so every state is sampled; "
             "the step size of state x after its n-th visit is 1 / (1 + (1 − γ)(n − 1)). The "
             "exact answer is the sparse linear solve of assignment 2.1."),
        img,
        Text("Final errors, and the greedy policy of Q = r + γPV from the learned values of the "
             "optimal policy (assignment 3.1 h), judged by the exact Q*: how many of its actions "
             "are optimal, the largest gap V*(x) − Q*(x, π(x)), the bound 2γ·max|V − V*| that "
             "this gap cannot exceed, and the value lost by following the learned policy, "
             "max (V* − V^π)."),
        Table(("world", "error, random π", "error, optimal π", *CHECK_HEADER), tuple(rows),
              align=("l",) + ("r",) * 5 + ("l", "r")),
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
            est = q_learning(m, n_steps=n, rng=ctx.rng("3.2", name, k), reference=star.Q)
            ctx.advance(1)
            err = final_error(est)
            Q, pol = learned(est)
            chk = policy_check(m, star, pol, 2 * err)
            entry[f"run_{k}"] = {"Q": Q, "V": est.V, "final_error": err,
                                 "V_error": float(np.max(np.abs(est.V - star.V))),
                                 "curve": curve(est), **chk, "seconds": est.seconds}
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
            rows.append((f"`{name}`", str(k), fmt(e["final_error"], 3), fmt(e["V_error"], 3),
                         *_check_cells(m, e)))
        tied = tied_optimal(star)
        entry["differ_only_where_tied"] = bool(np.all(np.isin(differ, tied)))
        bound = entry["run_1"]["V_error"] + entry["run_2"]["V_error"]
        pair_rows.append((f"`{name}`", labels(m, differ), labels(m, tied), fmt(v_diff, 3),
                          fmt(bound, 3)))
    img = ctx.save(_curves_figure([("Q-learning, first run", first)]), "fig-3-2-qlearning.png",
                   "Q-learning learning curves",
                   "Q-learning: max |Q − Q*| against the number of samples (first run).")
    det = ctx.world("deterministic")
    fig, axes = grid_axes(2)
    for ax, est, k in zip(axes, pair, (1, 2), strict=True):
        plot.policy(det, learned(est)[1], ax=ax, title=f"deterministic, run {k}")
    img2 = ctx.save(fig, "fig-3-2-policies.png", "Greedy policies of two Q-learning runs",
                    "Greedy policies of two Q-learning runs on the deterministic world.")
    d = out["deterministic"]
    blocks: list[Block] = [
        Text(f"Q-learning (eq. 8) from {n:,} samples per run, with uniformly random actions "
             "(any behaviour that tries every action will do) and restarts every 10 steps; each "
             "world is learned twice, from two different seeds."),
        img,
        Table(("world", "run", "max |Q − Q*|", "max |V − V*|", *CHECK_HEADER), tuple(rows),
              caption="The bound on the gap of a greedy action is 2·max|Q − Q*|.",
              align=("l", "l", "r", "r", "r", "r", "r", "l", "r")),
        Text(suboptimal_text([out[name][f"run_{k}"] for name in WORLDS for k in (1, 2)])),
        Text("Assignment 3.2 (g), the two runs side by side: where their greedy policies "
             "differ, where Q* itself has tied optimal actions, and how far apart their values "
             "are (at most the sum of their errors):"),
        Table(("world", "policies differ in", "tied in Q*", "max |V₁ − V₂|",
               "max|V₁ − V*| + max|V₂ − V*|"), tuple(pair_rows),
              align=("l", "l", "l", "r", "r")),
        img2,
        Pre(policy_text(det, learned(pair[0])[1]) + "\n\n"
            + policy_text(det, learned(pair[1])[1]),
            title="deterministic, run 1 then run 2"),
        Text(_two_runs_text(det, d)),
    ]
    return blocks, {"n_steps": n, "worlds": out}


def tied_optimal(star: Solution) -> np.ndarray:
    """States (0-based) where ``Q*`` has more than one optimal action."""
    best = star.Q >= star.V[:, None] - TIE_TOL
    return np.flatnonzero(best.sum(axis=1) > 1)


def _two_runs_text(det: MDP, d: dict[str, Any]) -> str:
    differ = np.asarray(d["policies_differ_in"], dtype=int) - 1
    if differ.size == 0:
        return ("On the deterministic world the two runs happen to pick the same actions; their "
                f"values agree to {fmt(d['V_max_diff'], 2)}.")
    why = ("All of them are states where several actions are optimal (S and E both lead to "
           "the goal by a shortest path): which of the tied Q-values comes out highest depends "
           "on the samples, and either choice is optimal." if d["differ_only_where_tied"] else
           "Some of them are not ties of Q*: there the estimate has not yet separated the "
           "actions.")
    return (f"On the deterministic world the two runs choose different actions in "
            f"{differ.size} states ({labels(det, differ)}), yet their values agree to "
            f"{fmt(d['V_max_diff'], 2)}. {why}")


def build_3_3(ctx: Context) -> tuple[list[Block], dict[str, Any]]:
    n = ctx.settings.lambda_steps
    lambdas = ctx.settings.lambdas
    out: dict[str, Any] = {}
    rows_opt, rows_rand = [], []
    panels: dict[str, dict[str, Estimate]] = {"random": {}, "optimal": {}}
    for name in WORLDS:
        m, star = ctx.world(name), ctx.optimal(name)
        unif = uniform_policy(m)
        V_unif = evaluate_policy(m, unif)
        entry: dict[str, Any] = {}
        cells_opt, cells_rand = [], []
        for lam in lambdas:
            key = f"{lam:g}"
            est_r = td_lambda(m, unif, lam=lam, n_steps=n, rng=ctx.rng("3.3", name, "random"),
                              reference=V_unif)
            ctx.advance(1)
            est = td_lambda(m, star.policy, lam=lam, n_steps=n,
                            rng=ctx.rng("3.3", name, "optimal"), reference=star.V)
            ctx.advance(1)
            err = final_error(est)
            chk = policy_check(m, star, greedy(q_from_v(m, est.V), TIE_TOL),
                               2 * m.gamma * err)
            entry[key] = {
                "lambda": lam,
                "random": {"final_error": final_error(est_r), "curve": curve(est_r),
                           "seconds": est_r.seconds},
                "optimal": {"final_error": err, "V": est.V, "curve": curve(est), **chk,
                            "seconds": est.seconds},
            }
            cells_opt.append(f"{fmt(err, 3)} ({chk['optimal_states']}/{m.n_states})")
            cells_rand.append(fmt(final_error(est_r), 3))
            if name == "stochastic":
                panels["random"][f"λ = {lam:g}"] = est_r
                panels["optimal"][f"λ = {lam:g}"] = est
        out[name] = entry
        rows_opt.append((f"`{name}`", *cells_opt))
        rows_rand.append((f"`{name}`", *cells_rand))
    img = ctx.save(_curves_figure([("TD(λ), stochastic world, random policy", panels["random"]),
                                   ("TD(λ), stochastic world, optimal policy",
                                    panels["optimal"])]),
                   "fig-3-3-td-lambda.png", "TD(lambda) learning curves for several lambda",
                   "TD(λ) on the stochastic world, one curve per λ (same samples for every λ).")
    head = ("world", *(f"λ = {lam:g}" for lam in lambdas))
    best = {name: min(lambdas, key=lambda lam: out[name][f"{lam:g}"]["optimal"]["final_error"])
            for name in WORLDS}
    blocks: list[Block] = [
        Text(f"TD(λ) with accumulating eligibility traces (eq. 10), {n:,} samples per run; the "
             "traces are cleared at every restart (every 10 steps). For each world all λ see "
             "the same samples, and λ = 0 reproduces TD(0) exactly."),
        img,
        Table(head, tuple(rows_rand), caption="Final max |V − V^π| for the random policy.",
              align=("l",) + ("r",) * len(lambdas)),
        Table(head, tuple(rows_opt),
              caption="Final max |V − V*| for the optimal policy; in brackets, the states where "
                      "the greedy action of Q = r + γPV is optimal.",
              align=("l",) + ("r",) * len(lambdas)),
        Text("Smallest final error for the optimal policy: " + "; ".join(
            f"`{name}` at λ = {best[name]:g}" for name in WORLDS) + ". A larger λ carries each "
             "reward further back along the trajectory at once; on the deterministic world, "
             "whose returns under a deterministic policy carry no noise, that is pure gain. On "
             "the noisy worlds a larger λ also adds the variance of longer sampled returns, "
             "which shows in the final errors."),
    ]
    return blocks, {"n_steps": n, "lambdas": list(lambdas), "best_lambda": best, "worlds": out}


def build_3_4(ctx: Context) -> tuple[list[Block], dict[str, Any]]:
    n = ctx.settings.learn_steps
    out, rows = {}, []
    runs: dict[str, Estimate] = {}
    for name in WORLDS:
        m, star = ctx.world(name), ctx.optimal(name)
        est = rtdp(m, n_steps=n, rng=ctx.rng("3.4", name), reference=star.Q)
        ctx.advance(1)
        err = final_error(est)
        Q, pol = learned(est)
        chk = policy_check(m, star, pol, 2 * err)
        if est.P is None or est.r is None or est.history.p_row_error is None:
            raise ValidationError("rtdp returned no estimated model")
        p_err = float(abs(est.P - m.P).max())
        r_err = float(np.max(np.abs(est.r - m.r)))
        row_err = float(np.max(est.history.p_row_error))
        out[name] = {"Q": Q, "final_error": err,
                     "V_error": float(np.max(np.abs(est.V - star.V))), "P_error": p_err,
                     "r_error": r_err, "max_row_sum_error": row_err,
                     "unvisited_pairs": int(np.count_nonzero(est.visits == 0)),
                     "curve": curve(est), **chk, "seconds": est.seconds}
        runs[f"RTDP, {name}"] = est
        rows.append((f"`{name}`", fmt(err, 3), fmt(p_err, 3), fmt(r_err, 3), f"{row_err:.1e}",
                     *_check_cells(m, chk)))
    img = ctx.save(_curves_figure([("RTDP", runs)]), "fig-3-4-rtdp.png",
                   "RTDP learning curves",
                   "RTDP: max |Q − Q*| against the number of samples, one curve per world.")
    blocks: list[Block] = [
        Text(f"RTDP (eqs. 11 - 12) from {n:,} uniformly random samples: the model is estimated "
             "by visit counts (P starts as a self-loop, a stochastic matrix, and stays one) and "
             "the reward by assignment; after each sample the visited Q(x, a) is backed up "
             "through the estimated model."),
        img,
        Table(("world", "max |Q − Q*|", "max |P̂ − P|", "max |r̂ − r|", "max |row sum − 1|",
               *CHECK_HEADER), tuple(rows),
              caption="The row-sum column is the largest deviation over all checkpoints.",
              align=("l",) + ("r",) * 7 + ("l", "r")),
        Text(_rtdp_text(out)),
        Text(suboptimal_text([out[name] for name in WORLDS])),
    ]
    return blocks, {"n_steps": n, "worlds": out}


def _rtdp_text(out: dict[str, Any]) -> str:
    det = out["deterministic"]
    exact = det["P_error"] == 0 and det["final_error"] < 1e-9
    first = ("On the deterministic world one visit per pair reveals the model exactly, so "
             f"RTDP ends at Q* itself (error {det['final_error']:.1e}). " if exact else "")
    noisy = [out[n]["P_error"] for n in WORLDS if n != "deterministic"]
    return (first + f"On the noisy worlds the estimated model is off by at most "
            f"{fmt(max(noisy), 3)} per entry, an error that shrinks like one over the square "
            "root of the visits, and the error of Q follows it. The estimated rows stay "
            "stochastic throughout (the row-sum column).")


SPECS = (
    SectionSpec("3.1", "TD(0)", build_3_1, lambda s: 2 * len(WORLDS)),
    SectionSpec("3.2", "Q-learning", build_3_2, lambda s: 2 * len(WORLDS)),
    SectionSpec("3.3", "TD(λ)", build_3_3, lambda s: 2 * len(WORLDS) * len(s.lambdas)),
    SectionSpec("3.4", "Model-based learning: RTDP", build_3_4, lambda s: len(WORLDS)),
)
