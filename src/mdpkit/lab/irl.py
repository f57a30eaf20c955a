"""Section 4 of the handout, "Other": inverse reinforcement learning, assignments 4.1 - 4.2."""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.figure import Figure

from mdpkit import plot, worlds
from mdpkit.irl import demo_counts, lp_irl_result, ml_irl, sample_demonstrations
from mdpkit.lab._core import Block, Context, SectionSpec, Table, Text, cell_state, fmt, labels
from mdpkit.lab.planning import TIE_TOL
from mdpkit.model import MDP
from mdpkit.planning import Solution, policy_iteration

__all__ = ["SPECS", "compare_policies", "goal_state"]

WORLDS = worlds.LAB_WORLDS
ACTIONS = worlds.ACTIONS


def goal_state(mdp: MDP) -> int:
    """The state index of the grid's goal cell ``G``."""
    return cell_state(mdp, "G")


def compare_policies(mdp: MDP, star: Solution, rec: Solution, goal: int) -> dict[str, Any]:
    """Compare the policy under a recovered reward (``rec``) with the original one (``star``).

    Per state ``match`` is ``yes`` (the original action), ``tie`` (another action optimal for
    the true reward) or ``no``. ``explained`` says whether every original action is optimal
    under the recovered reward too. At the goal, the recovered ``Q`` of each action.
    """
    S = mdp.n_states
    gap = star.V - star.Q[np.arange(S), rec.policy]
    match = np.where(rec.policy == star.policy, "yes", np.where(gap <= TIE_TOL, "tie", "no"))
    explained = rec.Q[np.arange(S), star.policy] >= rec.V - TIE_TOL
    no = [x for x in range(S) if match[x] == "no"]
    tied_at_goal = np.flatnonzero(rec.Q[goal] >= rec.V[goal] - TIE_TOL)
    return {
        "policy": rec.policy, "original_policy": star.policy, "match": match.tolist(),
        "n_yes": int(np.count_nonzero(match == "yes")),
        "n_tie": int(np.count_nonzero(match == "tie")),
        "no_states": [x + 1 for x in no], "gaps": gap,
        "no_states_off_goal": [x + 1 for x in no if x != goal],
        "original_explained": bool(explained.all()),
        "goal_state": goal + 1, "goal_action": mdp.action_labels[int(rec.policy[goal])],
        "goal_Q": rec.Q[goal], "goal_tied_actions": [mdp.action_labels[a] for a in tied_at_goal],
    }


def _figure(rows: list[tuple[str, MDP, np.ndarray]], title: str) -> Figure:
    fig = Figure(figsize=(11.2, 3.7 * len(rows)), layout="constrained")
    axes = fig.subplots(len(rows), 3, squeeze=False)
    for ax_row, (name, mdp, r) in zip(axes, rows, strict=True):
        plot.irl_comparison(mdp, r, ax=list(ax_row))
        ax_row[0].set_title(f"{name}: {ax_row[0].get_title()}", fontsize=10)
    fig.suptitle(title)
    return fig


def _goal_cells(mdp: MDP, cmp: dict[str, Any]) -> tuple[str, str, str]:
    q = ", ".join(f"{a} {fmt(v, 4)}" for a, v in zip(mdp.action_labels, cmp["goal_Q"],
                                                      strict=True))
    return cmp["goal_action"], " ".join(cmp["goal_tied_actions"]), q


def _goal_answer(det_mdp: MDP, out: dict[str, Any]) -> str:
    det = out["deterministic"]
    q = dict(zip(det_mdp.action_labels, det["goal_Q"], strict=True))
    tied = det["goal_tied_actions"]
    noisy_noop = [n for n in WORLDS if n != "deterministic" and out[n]["goal_action"] == "NoOp"]
    head = "**The goal-state question (4.1 i).** "
    if det["goal_action"] == "NoOp" and tied == ["NoOp"]:
        return head + "In every world the policy under the recovered reward takes NoOp at the goal."
    text = (f"{head}In the deterministic world the policy under the recovered reward takes "
            f"**{det['goal_action']}** at state {det['goal_state']}, not NoOp: the figure's first "
            f"row shows the dark {det['goal_action']} arrow, and the tied "
            f"{' and '.join(a for a in tied if a != det['goal_action'])} drawn light. The "
            "recovered reward depends on the state only, so Q(x, a) = r(x) + γ Σ_y P(x, a, y) V(y) "
            "depends on the action only through where it leads. At the bottom-right corner S "
            "and E bump into the walls and, like NoOp, leave the robot where it is, so "
            f"{', '.join(tied)} have the same Q ("
            + ", ".join(f"{a} {fmt(q[a], 4)}" for a in tied)
            + f", against {fmt(q['N'], 4)} for N), and the planner's tie-break takes the lowest "
            "index. Only a reward that depends on the action, such as the true "
            "r(16, NoOp) = 1, can tell them apart.")
    if noisy_noop:
        text += (" In the noisy worlds a bump into a wall can slip to a neighbour, so NoOp is "
                 "strictly better than S and E there and is recovered ("
                 + ", ".join(f"`{n}`" for n in noisy_noop) + ").")
    return text


def _off_goal_text(out: dict[str, Any]) -> list[str]:
    texts = []
    for name in WORLDS:
        e = out[name]
        for x in e["no_states_off_goal"]:
            orig = e["original_policy"][x - 1]
            texts.append(
                f"In `{name}`, state {x}: the original action ({ACTIONS[orig]}) is still optimal "
                f"under the recovered reward, but so is {ACTIONS[e['policy'][x - 1]]}, which the "
                "tie-break picks and which is not optimal for the true reward (orange frame). "
                + ("The recovered reward cannot be negative, so the puddle looks like any free "
                   "cell, and stepping into it ties with going around it." if name ==
                   "soft_obstacle" else ""))
    return texts


def build_4_1(ctx: Context) -> tuple[list[Block], dict[str, Any]]:
    out, rows, goal_rows, fig_rows = {}, [], [], []
    for name in WORLDS:
        m, star = ctx.world(name), ctx.optimal(name)
        res = lp_irl_result(m, star.policy)
        rec = policy_iteration(m.with_reward(res.r))
        goal = goal_state(m)
        cmp = compare_policies(m, star, rec, goal)
        nonzero = np.flatnonzero(res.r > 1e-9)
        out[name] = {"r": res.r, "objective": res.objective, "F": res.F, "l1": res.l1,
                     "status": res.status, "min_margin": float(res.margins.min()), **cmp,
                     "seconds": res.seconds}
        rows.append((f"`{name}`", ", ".join(f"r({m.state_labels[x]}) = {fmt(res.r[x], 3)}"
                                            for x in nonzero) or "0",
                     f"{cmp['n_yes']}/{m.n_states}", str(cmp["n_tie"]),
                     labels(m, np.asarray(cmp["no_states"], dtype=int) - 1),
                     "yes" if cmp["original_explained"] else "no"))
        goal_rows.append((f"`{name}`", *_goal_cells(m, cmp)))
        fig_rows.append((name, m, res.r))
        ctx.advance(1)
    img = ctx.save(_figure(fig_rows, "LP IRL (problem 13)"), "fig-4-1-lp-irl.png",
                   "True and LP-recovered rewards and the induced policies",
                   "LP IRL, one row per world: the true reward, the recovered state reward, and "
                   "the optimal policy under it (light: tied actions; orange frame: not optimal "
                   "for the true reward).")
    det = out["deterministic"]
    blocks: list[Block] = [
        Text("LP IRL (problem 13, Ng & Russell 2000): given the optimal policy π and the "
             "dynamics, find a state reward 0 ≤ r ≤ 1 under which π is optimal, maximising the "
             "sum of the margins F(r) minus λ‖r‖₁ (λ = "
             f"{fmt(det['l1'])}), solved by HiGHS. The recovered reward is then plugged back "
             "into the model and solved."),
        Table(("world", "recovered reward (non-zero)", "same action", "other optimal action",
               "not optimal for true r", "π optimal under recovered r"), tuple(rows),
              align=("l", "l", "r", "r", "l", "l")),
        img,
        Table(("world", "action at goal", "tied at goal", "recovered Q at goal (N, S, E, W, NoOp)"),
              tuple(goal_rows), align=("l", "l", "l", "l")),
        Text(_goal_answer(ctx.world("deterministic"), out)),
        *[Text(t) for t in _off_goal_text(out)],
    ]
    return blocks, {"worlds": out}


def build_4_2(ctx: Context) -> tuple[list[Block], dict[str, Any]]:
    st = ctx.settings
    out, rows, fig_rows = {}, [], []
    for name in WORLDS:
        m, star = ctx.world(name), ctx.optimal(name)
        n = st.demos_per_state * m.n_states
        demos = sample_demonstrations(m, n, st.eta, ctx.rng("4.2", name), Q=star.Q)
        r = ml_irl(m, demos, st.eta)
        rec = policy_iteration(m.with_reward(r))
        goal = goal_state(m)
        cmp = compare_policies(m, star, rec, goal)
        counts = demo_counts(m, demos)
        most = bool(np.all(counts[np.arange(m.n_states), rec.policy] == counts.max(axis=1)))
        off = [x - 1 for x in cmp["no_states_off_goal"]]
        eta_gaps = [float(st.eta * cmp["gaps"][x]) for x in off]
        out[name] = {"r": r, "n_demos": n, "eta": st.eta, **cmp,
                     "most_demonstrated": most, "eta_gaps_of_no_states": eta_gaps}
        rows.append((f"`{name}`", f"{n:,}", f"{cmp['n_yes']}/{m.n_states}", str(cmp["n_tie"]),
                     ", ".join(f"{m.state_labels[x]} (η·gap {fmt(g, 2)})"
                               for x, g in zip(off, eta_gaps, strict=True)) or "none",
                     cmp["goal_action"], "yes" if most else "no"))
        fig_rows.append((name, m, r))
        ctx.advance(1)
    img = ctx.save(_figure(fig_rows, "ML IRL (closed form)"), "fig-4-2-ml-irl.png",
                   "True and ML-recovered rewards and the induced policies",
                   "ML IRL, one row per world: the true reward, the recovered reward (largest "
                   "over actions), and the optimal policy under it.")
    goals_noop = [name for name in WORLDS if out[name]["goal_action"] == "NoOp"]
    blocks: list[Block] = [
        Text(f"Maximum-likelihood IRL from demonstrations: {st.demos_per_state} state/action "
             f"pairs per state from the softmax demonstrator P[a | x] ∝ exp(η Q*(x, a)), "
             f"η = {st.eta:g}, then the closed form r(x, a) = Q_ML(x, a) − γ Σ_y P(x, a, y) "
             "max_b Q_ML(y, b) with Q_ML = log(N(x, a) + 1) / η (one pseudo-count, so unseen "
             "pairs stay finite)."),
        Table(("world", "pairs", "same action", "other optimal action",
               "not optimal (non-goal)", "action at goal", "most demonstrated"), tuple(rows),
              caption="η·gap is η (V*(x) − Q*(x, a)) of the action taken: below about 1 the "
                      "demonstrator chooses between the two almost evenly.",
              align=("l", "r", "r", "r", "l", "l", "l")),
        img,
        Text(f"**NoOp at the goal (4.2 i).** The reward of ML IRL depends on the action, and the "
             f"policy under it takes the most demonstrated action in each state; at the goal "
             f"that is NoOp, which the figure's third column shows as a ring on the goal cell in "
             f"{len(goals_noop)} of {len(WORLDS)} worlds "
             f"({', '.join(f'`{n}`' for n in goals_noop) or 'none'}), the deterministic world "
             "included, unlike LP IRL. " + _near_tie_text(out, st.eta)),
    ]
    return blocks, {"demos_per_state": st.demos_per_state, "eta": st.eta, "worlds": out}


def _near_tie_text(out: dict[str, Any], eta: float) -> str:
    gaps = [g for e in out.values() for g in e["eta_gaps_of_no_states"]]
    if not gaps:
        return "Every non-goal state gets an action that is optimal for the true reward."
    if max(gaps) < 1:
        return (f"The {len(gaps)} non-goal actions that are not optimal sit in states whose best "
                f"actions are nearly tied (η·gap at most {fmt(max(gaps), 2)}): the demonstrator "
                "picks between them almost at random, so no number of demonstrations reveals "
                f"which is better at η = {eta:g}.")
    return (f"{len(gaps)} non-goal actions are not optimal, some with η·gap up to "
            f"{fmt(max(gaps), 2)}: more demonstrations would help there.")


SPECS = (
    SectionSpec("4.1", "Inverse reinforcement learning by linear programming", build_4_1,
                lambda s: len(WORLDS)),
    SectionSpec("4.2", "Maximum-likelihood inverse reinforcement learning", build_4_2,
                lambda s: len(WORLDS)),
)
