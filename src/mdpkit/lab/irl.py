"""Section 4 of the handout, "Other": inverse reinforcement learning, assignments 4.1 - 4.2."""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.figure import Figure

from mdpkit import plot, worlds
from mdpkit.irl import demo_counts, lp_irl_result, ml_irl, sample_demonstrations
from mdpkit.irl.demonstrations import boltzmann_policy
from mdpkit.irl.ml import ml_q
from mdpkit.lab._core import Block, Context, SectionSpec, Table, Text, cell_state, fmt, labels
from mdpkit.model import MDP
from mdpkit.planning import Solution, evaluate_policy, policy_iteration, q_from_v
from mdpkit.planning.kernels import TIE_TOL, optimal_actions, policy_optimal

__all__ = ["SPECS", "compare_policies", "goal_state"]

WORLDS = worlds.LAB_WORLDS
ACTIONS = worlds.ACTIONS
NOOP = 4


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
    good = policy_optimal(star.Q, rec.policy)
    match = np.where(rec.policy == star.policy, "yes", np.where(good, "tie", "no"))
    explained = policy_optimal(rec.Q, star.policy)
    no = [x for x in range(S) if match[x] == "no"]
    tied_at_goal = np.flatnonzero(optimal_actions(rec.Q)[goal])
    return {
        "policy": rec.policy,
        "original_policy": star.policy,
        "match": match.tolist(),
        "n_yes": int(np.count_nonzero(match == "yes")),
        "n_tie": int(np.count_nonzero(match == "tie")),
        "no_states": [x + 1 for x in no],
        "gaps": gap,
        "no_states_off_goal": [x + 1 for x in no if x != goal],
        "original_explained": bool(explained.all()),
        "goal_state": goal + 1,
        "goal_action": mdp.action_labels[int(rec.policy[goal])],
        "goal_Q": rec.Q[goal],
        "goal_tied_actions": [mdp.action_labels[a] for a in tied_at_goal],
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
    q = ", ".join(f"{a} {fmt(v, 4)}" for a, v in zip(mdp.action_labels, cmp["goal_Q"], strict=True))
    return cmp["goal_action"], " ".join(cmp["goal_tied_actions"]), q


def _goal_answer(det_mdp: MDP, out: dict[str, Any]) -> str:
    det = out["deterministic"]
    q = dict(zip(det_mdp.action_labels, det["goal_Q"], strict=True))
    tied = det["goal_tied_actions"]
    noisy_noop = [n for n in WORLDS if n != "deterministic" and out[n]["goal_action"] == "NoOp"]
    head = "**The goal-state question (4.1 i).** "
    if det["goal_action"] == "NoOp" and tied == ["NoOp"]:
        return head + "In every world the policy under the recovered reward takes NoOp at the goal."
    text = (
        f"{head}In the deterministic world the policy under the recovered reward takes "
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
        "r(16, NoOp) = 1, can tell them apart."
    )
    if noisy_noop:
        text += (
            " In the noisy worlds a bump into a wall can slip to a neighbour, so NoOp is "
            "strictly better than S and E there and is recovered ("
            + ", ".join(f"`{n}`" for n in noisy_noop)
            + ")."
        )
    return text


def zero_margins(mdp: MDP, star: Solution, margins: np.ndarray) -> list[tuple[int, int]]:
    """``(x, a)`` whose LP margin is 0 although the true reward separates ``a`` from ``pi(x)``.

    Pairs with ``P[x, a, :] = P[x, pi(x), :]`` (e.g. a wall bump beside NoOp) have a zero
    margin under every state reward and are left out; so are true ties of ``Q*``.
    """
    P = mdp.dense_P()
    best = optimal_actions(star.Q)
    out = []
    for x in range(mdp.n_states):
        pi = int(star.policy[x])
        for a in range(mdp.n_actions):
            if (
                a != pi
                and margins[x, a] <= TIE_TOL
                and not best[x, a]
                and not np.allclose(P[x, a], P[x, pi])
            ):
                out.append((x, a))
    return out


def _margin_blocks(out: dict[str, Any], ctx: Context) -> list[Block]:
    name = "soft_obstacle"
    e = out[name]
    m, star = ctx.world(name), ctx.optimal(name)
    pairs = [(x - 1, a) for x, a in e["zero_margin_pairs"]]
    if not pairs:
        return [Text(f"In `{name}` every margin the true reward makes positive stays positive.")]
    states = sorted({x for x, _ in pairs})
    margins = np.asarray(e["margins"])
    rows = tuple(
        (
            m.state_labels[x],
            ACTIONS[int(star.policy[x])],
            *(
                fmt(margins[x, a] if abs(margins[x, a]) > 1e-12 else 0.0, 3)
                for a in range(m.n_actions)
            ),
            ", ".join(
                f"{ACTIONS[a]} {fmt(star.V[x] - star.Q[x, a], 3)}" for xx, a in pairs if xx == x
            ),
        )
        for x in states
    )
    picked = [(x, int(e["policy"][x])) for x in states]
    wrong = [m.state_labels[x] for x, a in picked if a != int(star.policy[x])]
    return [
        Text(
            f"**Why `{name}` gets ties at states {labels(m, states)}.** They come from the LP, "
            "not from the bound r ≥ 0. Problem (13) only asks every margin "
            "(P_π − P_a)(I − γP_π)⁻¹r to be ≥ 0 and maximises their *sum* F(r) − λ‖r‖₁; an "
            "optimum of a linear program sits at a vertex, where some of these constraints "
            "are met with equality. So the LP may leave an individual margin at exactly 0 "
            "when raising it would lower the sum elsewhere. A zero margin is a tie of the "
            "recovered Q: both actions are optimal under the recovered reward, though the "
            "true reward separates them (last column). The margins at those states:"
        ),
        Table(
            (
                "state",
                "π*(x)",
                *(f"margin {a}" for a in ACTIONS),
                "true gap V* − Q* of the zero-margin action",
            ),
            rows,
            align=("l", "l") + ("r",) * 5 + ("l",),
            caption="LP margins (P_π − P_a)(I − γP_π)⁻¹r of the recovered reward; 0 for "
            "a = π(x) by definition.",
        ),
        Text(
            "The planner breaks each tie toward the lowest action index: "
            + "; ".join(f"at state {m.state_labels[x]} it takes {ACTIONS[a]}" for x, a in picked)
            + (
                f". At state {', '.join(wrong)} that is not the demonstrated action and "
                "not optimal for the true reward (the orange frame in the figure): it heads "
                f"into the puddle, state {e['puddle_state']}. The bound r ≥ 0 explains a "
                "different thing: the recovered "
                f"reward of the puddle is {fmt(e['r'][e['puddle_state'] - 1], 3)}, like any free "
                "cell, since a negative reward is not allowed."
                if wrong
                else "."
            )
        ),
    ]


def lp_margins(mdp: MDP, policy: np.ndarray, r: np.ndarray) -> np.ndarray:
    """The margins of problem (13) for a state reward ``r``: ``(P_π − P_a) V_r``, ``(S, A)``.

    ``V_r = (I − γ P_π)⁻¹ r`` is the value of ``policy`` under ``r``, so the margin of ``a`` at
    ``x`` is ``(Q_r(x, π(x)) − Q_r(x, a)) / γ``.
    """
    m = mdp.with_reward(r)
    Q = q_from_v(m, evaluate_policy(m, policy))
    return np.asarray((Q[np.arange(mdp.n_states), policy][:, None] - Q) / mdp.gamma)


def _likely_path(mdp: MDP, policy: np.ndarray, x: int) -> list[int]:
    """States met from ``x`` following ``policy`` and each step's most likely next state."""
    P = mdp.dense_P()
    path = [x]
    for _ in range(mdp.n_states):
        y = int(np.argmax(P[path[-1], policy[path[-1]]]))
        if y in path:
            break
        path.append(y)
    return path


def _toward(mdp: MDP, x: int, a: int, puddle: int) -> str:
    """``"state 10, the puddle"`` or ``"state 9, beside the puddle"``: where ``a`` mostly leads."""
    y = int(np.argmax(mdp.dense_P()[x, a]))
    geo = mdp.geometry
    if y == puddle:
        return f"state {y + 1}, the puddle"
    if geo is not None:
        (i, j), (k, m) = geo.cells[y], geo.cells[puddle]
        if abs(int(i) - int(k)) + abs(int(j) - int(m)) == 1:
            return f"state {y + 1}, beside the puddle"
    return f"state {y + 1}"


def _extra_reward_blocks(out: dict[str, Any], ctx: Context) -> list[Block]:
    """Why LP IRL puts reward on states other than the goal: forced by the constraints."""
    blocks: list[Block] = []
    for name in WORLDS:
        e = out[name]
        m, star = ctx.world(name), ctx.optimal(name)
        goal = e["goal_state"] - 1
        r = np.asarray(e["r"])
        extra = [int(x) for x in np.flatnonzero(r > 1e-9) if x != goal]
        if not extra:
            continue
        coef = {
            x: float(lp_margins(m, star.policy, np.eye(m.n_states)[x]).sum() - e["l1"])
            for x in extra
        }
        r0 = r.copy()
        r0[extra] = 0.0
        marg = lp_margins(m, star.policy, r0)
        broken = [(int(x), int(a)) for x, a in zip(*np.nonzero(marg < -TIE_TOL), strict=True)]
        e["extra_reward_states"] = [x + 1 for x in extra]
        e["extra_reward_objective_coefficients"] = [coef[x] for x in extra]
        e["margins_broken_without_extra"] = [[x + 1, a, float(marg[x, a])] for x, a in broken]
        states = labels(m, extra)
        text = (
            f"**Why `{name}`'s recovered reward is non-zero at states {states}.** Not for the "
            "objective: each unit of r there changes F(r) − λ‖r‖₁ by "
            + ", ".join(f"{fmt(coef[x], 3)} (state {x + 1})" for x in extra)
            + ", so the LP would rather leave them at 0. The constraints force them: with "
            f"r({'), r('.join(str(x + 1) for x in extra)}) set to 0 the margins "
            + " and ".join(
                f"of {ACTIONS[a]} at state {x + 1} ({fmt(marg[x, a], 3)})" for x, a in broken
            )
            + " turn negative, i.e. those moves would beat the policy's own."
        )
        margins = np.asarray(e["margins"])
        tight = all(abs(margins[x, a]) <= TIE_TOL for x, a in broken)
        if "puddle_state" in e:
            puddle = e["puddle_state"] - 1
            text += (
                " Those moves lead "
                + "; ".join(f"from {x + 1} to {_toward(m, x, a, puddle)}" for x, a in broken)
                + ": the true reward keeps the robot off them by the puddle's −1, which the LP "
                "cannot express since r ≥ 0."
            )
            paths = {x: _likely_path(m, star.policy, x) for x, _ in broken}
            on = {y: [x for x, path in paths.items() if y in path] for y in extra}
            if all(on.values()):
                text += " So it pays instead for cells on the policy's own way around it: " + (
                    ", ".join(
                        f"state {y + 1} lies on the policy's most likely path from state "
                        f"{' and '.join(str(x + 1) for x in xs)}"
                        for y, xs in on.items()
                    )
                    + "."
                )
        if tight:
            text += (
                " Under the recovered reward those margins are exactly 0 (the ties below): "
                "the LP raises the extra rewards just enough to keep the policy optimal."
            )
        blocks.append(Text(text))
    return blocks


def build_4_1(ctx: Context) -> tuple[list[Block], dict[str, Any]]:
    out, rows, goal_rows, fig_rows = {}, [], [], []
    for name in WORLDS:
        m, star = ctx.world(name), ctx.optimal(name)
        res = lp_irl_result(m, star.policy)
        rec = policy_iteration(m.with_reward(res.r))
        goal = goal_state(m)
        cmp = compare_policies(m, star, rec, goal)
        nonzero = np.flatnonzero(res.r > 1e-9)
        zeros = zero_margins(m, star, res.margins)
        out[name] = {
            "r": res.r,
            "objective": res.objective,
            "F": res.F,
            "l1": res.l1,
            "status": res.status,
            "min_margin": float(res.margins.min()),
            **cmp,
            "margins": res.margins,
            "zero_margin_pairs": [[x + 1, a] for x, a in zeros],
            "seconds": res.seconds,
        }
        if name == "soft_obstacle":
            out[name]["puddle_state"] = cell_state(m, "~") + 1
        rows.append(
            (
                f"`{name}`",
                ", ".join(f"r({m.state_labels[x]}) = {fmt(res.r[x], 3)}" for x in nonzero) or "0",
                f"{cmp['n_yes']}/{m.n_states}",
                str(cmp["n_tie"]),
                labels(m, np.asarray(cmp["no_states"], dtype=int) - 1),
                "yes" if cmp["original_explained"] else "no",
            )
        )
        goal_rows.append((f"`{name}`", *_goal_cells(m, cmp)))
        fig_rows.append((name, m, res.r))
        ctx.advance(1)
    img = ctx.save(
        _figure(fig_rows, "LP IRL (problem 13)"),
        "fig-4-1-lp-irl.png",
        "True and LP-recovered rewards and the induced policies",
        "LP IRL, one row per world: the true reward, the recovered state reward, and "
        "the optimal policy under it (light: tied actions; orange frame: not optimal "
        "for the true reward).",
    )
    extra = _extra_reward_blocks(out, ctx)
    det = out["deterministic"]
    blocks: list[Block] = [
        Text(
            "LP IRL (problem 13, Ng & Russell 2000): given the optimal policy π and the "
            "dynamics, find a state reward 0 ≤ r ≤ 1 under which π is optimal, maximising the "
            "sum of the margins F(r) minus λ‖r‖₁ (λ = "
            f"{fmt(det['l1'])}), solved by HiGHS. The recovered reward is then plugged back "
            "into the model and solved."
        ),
        Table(
            (
                "world",
                "recovered reward (non-zero)",
                "same action",
                "other optimal action",
                "not optimal for true r",
                "π optimal under recovered r",
            ),
            tuple(rows),
            align=("l", "l", "r", "r", "l", "l"),
        ),
        img,
        *extra,
        Table(
            ("world", "action at goal", "tied at goal", "recovered Q at goal (N, S, E, W, NoOp)"),
            tuple(goal_rows),
            align=("l", "l", "l", "l"),
        ),
        Text(_goal_answer(ctx.world("deterministic"), out)),
        *_margin_blocks(out, ctx),
    ]
    return blocks, {"worlds": out}


def demo_sweep(ctx: Context, name: str) -> np.ndarray:
    """Policy errors of ML IRL, ``(seeds, len(demo_sweep))``: non-optimal actions per run."""
    st = ctx.settings
    m, star = ctx.world(name), ctx.optimal(name)
    errors = np.zeros((st.demo_seeds, len(st.demo_sweep)))
    for j, k in enumerate(st.demo_sweep):
        for i in range(st.demo_seeds):
            demos = sample_demonstrations(
                m, k * m.n_states, st.eta, ctx.rng("4.2", "sweep", name, k, i), Q=star.Q
            )
            rec = policy_iteration(m.with_reward(ml_irl(m, demos, st.eta)))
            errors[i, j] = np.count_nonzero(~policy_optimal(star.Q, rec.policy))
    return errors


def samples_to_separate(star: Solution, eta: float, x: int) -> tuple[float, float, float]:
    """Top two demonstrator probabilities at ``x`` and the demonstrations that separate them.

    With ``p1 > p2`` the count difference after ``n`` demonstrations has mean
    ``n (p1 - p2)`` and standard deviation about ``sqrt(n (p1 + p2))``; it exceeds one
    standard deviation once ``n > (p1 + p2) / (p1 - p2)**2``.
    """
    p = np.sort(boltzmann_policy(star.Q, eta)[x])[::-1]
    p1, p2 = float(p[0]), float(p[1])
    return p1, p2, (p1 + p2) / max(p1 - p2, 1e-300) ** 2


#: Pairs demonstrated at least this often count as "well sampled" in the shaping check.
WELL_SAMPLED = 10


def shaping_fit(mdp: MDP, r_ml: np.ndarray, counts: np.ndarray) -> dict[str, Any]:
    r"""Fit the shaping term that turns the true reward into r_ML, by weighted least squares.

    Finds ``c`` minimising ``Σ N(x, a) (r_ML(x, a) − s(x, a))²`` with the shaped reward

    .. math:: s(x, a) = r^*(x, a) + c(x) - \gamma \sum_y P(x, a, y) c(y).

    With the softmax demonstrator, ``Q_ML(x, a) ≈ Q*(x, a) + c(x)`` in expectation
    (``c(x) = (log N(x) − log Σ_b exp(η Q*(x, b))) / η``), and the closed form then gives
    ``r_ML ≈ s``. The weights ``N(x, a)`` are the inverse variances of the log counts;
    unseen pairs (weight 0) keep the pseudo-count floor and are not fitted.
    """
    S, A, g = mdp.n_states, mdp.n_actions, mdp.gamma
    D = (np.eye(S)[:, None, :] - g * mdp.dense_P()).reshape(S * A, S)
    w = np.sqrt(counts.reshape(-1))
    target = (r_ml - mdp.r).reshape(-1)
    c, *_ = np.linalg.lstsq(D * w[:, None], target * w, rcond=None)
    shaped = mdp.r + (D @ c).reshape(S, A)
    res = r_ml - shaped
    well = counts >= WELL_SAMPLED
    return {
        "c": c,
        "shaped": shaped,
        "well_sampled_pairs": int(well.sum()),
        "max_residual_well_sampled": float(np.abs(res[well]).max()),
        "max_raw_difference_well_sampled": float(np.abs((r_ml - mdp.r)[well]).max()),
        "weighted_rms_residual": float(np.sqrt((counts * res**2).sum() / counts.sum())),
    }


def build_4_2(ctx: Context) -> tuple[list[Block], dict[str, Any]]:
    st = ctx.settings
    out, rows, fig_rows, goal_rows = {}, [], [], []
    for name in WORLDS:
        m, star = ctx.world(name), ctx.optimal(name)
        n = st.demos_per_state * m.n_states
        demos = sample_demonstrations(m, n, st.eta, ctx.rng("4.2", name), Q=star.Q)
        r = ml_irl(m, demos, st.eta)
        q_ml = ml_q(m, demos, st.eta)
        rec = policy_iteration(m.with_reward(r))
        goal = goal_state(m)
        cmp = compare_policies(m, star, rec, goal)
        counts = demo_counts(m, demos)
        shaping = shaping_fit(m, r, counts)
        most = bool(np.all(counts[np.arange(m.n_states), rec.policy] == counts.max(axis=1)))
        off = [x - 1 for x in cmp["no_states_off_goal"]]
        eta_gaps = [float(st.eta * cmp["gaps"][x]) for x in off]
        separate = [samples_to_separate(star, st.eta, x) for x in off]
        out[name] = {
            "r": r,
            "n_demos": n,
            "eta": st.eta,
            **cmp,
            "most_demonstrated": most,
            "eta_gaps_of_no_states": eta_gaps,
            "top_two_probabilities": [[p1, p2] for p1, p2, _ in separate],
            "demos_to_separate": [k for _, _, k in separate],
            "goal_r_ml": r[goal],
            "goal_q_ml": q_ml[goal],
            "goal_scaled_q_ml_noop": float((1 - m.gamma) * q_ml[goal, NOOP]),
            "max_abs_r_difference": float(np.max(np.abs(r - m.r))),
            "r_range": [float(r.min()), float(r.max())],
            "shaping": shaping,
            "goal_counts": counts[goal],
        }
        if name == "soft_obstacle":
            puddle = cell_state(m, "~")
            out[name].update(
                puddle_state=puddle + 1,
                puddle_r_ml=r[puddle],
                puddle_counts=counts[puddle],
                puddle_true_r=m.r[puddle],
            )
        rows.append(
            (
                f"`{name}`",
                f"{n:,}",
                f"{cmp['n_yes']}/{m.n_states}",
                str(cmp["n_tie"]),
                ", ".join(
                    f"{m.state_labels[x]} (η·gap {fmt(g, 2)})"
                    for x, g in zip(off, eta_gaps, strict=True)
                )
                or "none",
                cmp["goal_action"],
                "yes" if most else "no",
            )
        )
        goal_rows.append(
            (
                f"`{name}`",
                f"{goal + 1} (goal)",
                *(fmt(v, 3) for v in r[goal]),
                _true_reward_cell(m.r[goal]),
                fmt(out[name]["goal_scaled_q_ml_noop"], 3),
            )
        )
        if name == "soft_obstacle":
            goal_rows.append(
                (
                    f"`{name}`",
                    f"{puddle + 1} (puddle)",
                    *(fmt(v, 3) for v in r[puddle]),
                    _true_reward_cell(m.r[puddle]),
                    "n/a",
                )
            )
        fig_rows.append((name, m, r))
        ctx.advance(1)
    img = ctx.save(
        _figure(fig_rows, "ML IRL (closed form)"),
        "fig-4-2-ml-irl.png",
        "True and ML-recovered rewards and the induced policies",
        "ML IRL, one row per world: the true reward, the recovered reward (largest "
        "over actions; the per-action panels follow), and the optimal policy under "
        f"it. On the puddle (red, state {out['soft_obstacle']['puddle_state']}) the "
        f"largest r_ML is {fmt(max(out['soft_obstacle']['puddle_r_ml']), 2)} although the "
        "true reward is −1 for every action there: r_ML agrees with the true reward only "
        "up to shaping (the shaped comparison below).",
    )
    det = ctx.world("deterministic")
    img_a = ctx.save(
        plot.reward_per_action(
            det,
            out["deterministic"]["r"],
            title="r_ML(x, a) on the deterministic world, one panel per action",
        ),
        "fig-4-2-per-action.png",
        "ML IRL reward per action",
        "The ML IRL reward r_ML(x, a) of the deterministic world, one panel per "
        "action on a common colour scale: at the goal (state 16) only NoOp gets "
        "a positive reward.",
    )
    sweep = {name: demo_sweep(ctx, name) for name in WORLDS}
    ctx.advance(1)
    img_s = ctx.save(
        plot.error_bar_curves(
            st.demo_sweep,
            sweep,
            logx=True,
            xlabel="demonstrations per state",
            ylabel="actions not optimal for the true reward",
            title=f"ML IRL: policy errors, mean ± s.e. over {st.demo_seeds} seeds (η = {st.eta:g})",
        ),
        "fig-4-2-sweep.png",
        "Policy errors of ML IRL against demonstrations per state",
        f"Non-optimal actions of the policy under r_ML against the demonstrations per state, "
        f"mean over {st.demo_seeds} seeds with one standard error.",
    )
    mean = {name: sweep[name].mean(axis=0) for name in WORLDS}
    sweep_rows = tuple((f"`{name}`", *(fmt(v, 3) for v in mean[name])) for name in WORLDS)
    goals_noop = [name for name in WORLDS if out[name]["goal_action"] == "NoOp"]
    falling = {name: bool(mean[name][-1] < mean[name][0] or mean[name][0] == 0) for name in WORLDS}
    blocks: list[Block] = [
        Text(
            f"Maximum-likelihood IRL from demonstrations: {st.demos_per_state} state/action "
            f"pairs per state from the softmax demonstrator P[a | x] ∝ exp(η Q*(x, a)), "
            f"η = {st.eta:g}, then the closed form r(x, a) = Q_ML(x, a) − γ Σ_y P(x, a, y) "
            "max_b Q_ML(y, b) with Q_ML = log(N(x, a) + 1) / η (one pseudo-count, so unseen "
            "pairs stay finite)."
        ),
        Table(
            (
                "world",
                "pairs",
                "same action",
                "other optimal action",
                "not optimal (non-goal)",
                "action at goal",
                "most demonstrated",
            ),
            tuple(rows),
            caption="η·gap is η (V*(x) − Q*(x, a)) of the action taken: below about 1 the "
            "demonstrator chooses between the two almost evenly.",
            align=("l", "r", "r", "r", "l", "l", "l"),
        ),
        img,
        Text(
            f"**NoOp at the goal (4.2 i).** The reward of ML IRL depends on the action, and the "
            f"policy under it takes the most demonstrated action in each state; at the goal "
            f"that is NoOp, which the figure's third column shows as a ring on the goal cell in "
            f"{len(goals_noop)} of {len(WORLDS)} worlds "
            f"({', '.join(f'`{n}`' for n in goals_noop) or 'none'}), the deterministic world "
            "included, unlike LP IRL."
        ),
        Text(
            "**The recovered reward against the true one (4.2 g).** The maximum over actions "
            "in the figure hides what matters: r_ML depends on the action. At the goal of "
            "every world, and at the puddle:"
        ),
        Table(
            (
                "world",
                "state",
                *(f"r_ML(x, {a})" for a in ACTIONS),
                "true r(x, a)",
                "(1 − γ)·Q_ML(x, NoOp)",
            ),
            tuple(goal_rows),
            align=("l", "l") + ("r",) * 5 + ("l", "r"),
        ),
        img_a,
        Text(_reward_text(out)),
        *_shaping_blocks(out, ctx),
        Text(
            f"**More demonstrations fix the remaining errors.** The policy under r_ML is the "
            f"argmax of the demonstration counts, and the counts converge to the "
            f"demonstrator's probabilities, whose argmax is argmax Q*. A sweep over the "
            f"demonstrations per state, {st.demo_seeds} seeds each, counts the actions that "
            "are not optimal for the true reward:"
        ),
        Table(
            ("world", *(f"{k:,} per state" for k in st.demo_sweep)),
            sweep_rows,
            align=("l",) + ("r",) * len(st.demo_sweep),
            caption=f"Mean number of non-optimal actions over {st.demo_seeds} seeds.",
        ),
        img_s,
        Text(_near_tie_text(out, mean, st.demo_sweep, ctx)),
    ]
    return blocks, {
        "demos_per_state": st.demos_per_state,
        "eta": st.eta,
        "worlds": out,
        "sweep": {
            "demos_per_state": list(st.demo_sweep),
            "seeds": st.demo_seeds,
            "errors": sweep,
            "mean_errors": mean,
            "errors_fall": falling,
        },
    }


def _reward_text(out: dict[str, Any]) -> str:
    d = out["deterministic"]
    r = d["goal_r_ml"]
    moves = [float(v) for a, v in zip(ACTIONS, r, strict=True) if a != "NoOp"]
    span = (
        f"each get {fmt(moves[0], 3)}"
        if fmt(min(moves), 3) == fmt(max(moves), 3)
        else f"get {fmt(min(moves), 3)} to {fmt(max(moves), 3)}"
    )
    exact = abs(d["goal_scaled_q_ml_noop"] - float(r[NOOP])) <= 1e-12
    return (
        f"In the deterministic world r_ML(16, NoOp) = {fmt(r[NOOP], 3)} while the moves "
        f"{span}; over all pairs r_ML ranges over "
        f"[{fmt(d['r_range'][0], 3)}, {fmt(d['r_range'][1], 3)}] and differs from the "
        f"true reward by up to {fmt(d['max_abs_r_difference'], 3)}. It looks so different "
        "because it is only one of many rewards that reproduce the demonstrated policy "
        '(the handout: "this selection is not unique"): the true reward and r_ML give the '
        "same optimal actions (the table above), yet r_ML is built from log counts, "
        "Q_ML = log(N + 1) / η, and a reward is about (1 − γ) times its value: at the goal, "
        "where NoOp keeps the robot in place, r_ML(goal, NoOp) = Q_ML − γ·Q_ML"
        + (
            " exactly (the column (1 − γ)·Q_ML equals it)"
            if exact
            else " only roughly (the column (1 − γ)·Q_ML)"
        )
        + ", while each move pays γ·max Q_ML of where it leads out of its own small "
        "log count."
    )


def _or(words: Any) -> str:
    """``"N, W or NoOp"``; ``"no action"`` for none."""
    w = list(words)
    return "no action" if not w else w[0] if len(w) == 1 else ", ".join(w[:-1]) + " or " + w[-1]


def _true_reward_cell(r: np.ndarray) -> str:
    """The true reward of one state in words: one value for every action, or per action."""
    if np.all(r == r[0]):
        return f"{fmt(r[0], 3)} for every action"
    return ", ".join(f"{a} {fmt(v, 3)}" for a, v in zip(ACTIONS, r, strict=True) if v != 0) + (
        ", 0 otherwise"
    )


def _shaping_blocks(out: dict[str, Any], ctx: Context) -> list[Block]:
    e = out["soft_obstacle"]
    m = ctx.world("soft_obstacle")
    x = e["puddle_state"] - 1
    fit = e["shaping"]
    shaped = fit["shaped"][x]
    term = shaped - m.r[x]
    counts = e["puddle_counts"]
    r = e["puddle_r_ml"]
    fits = {n: out[n]["shaping"] for n in WORLDS}
    worst = max(f["max_residual_well_sampled"] for f in fits.values())
    raw = min(f["max_raw_difference_well_sampled"] for f in fits.values())
    raw_hi = max(f["max_raw_difference_well_sampled"] for f in fits.values())
    seen = [a for a in range(m.n_actions) if counts[a] > 0]
    unseen = [a for a in range(m.n_actions) if counts[a] == 0]
    best = max(seen, key=lambda a: counts[a])
    rows = tuple(
        (
            f"`{n}`",
            str(f["well_sampled_pairs"]),
            fmt(f["max_raw_difference_well_sampled"], 3),
            fmt(f["max_residual_well_sampled"], 2),
            fmt(f["weighted_rms_residual"], 2),
        )
        for n, f in fits.items()
    )
    puddle_rows = (
        ("N(10, a), demonstrations", *(f"{int(v)}" for v in counts)),
        ("r_ML(10, a)", *(fmt(v, 3) for v in r)),
        ("true r(10, a)", *(fmt(v, 3) for v in m.r[x])),
        ("shaping c(10) − γ E[c(y) | 10, a]", *(fmt(v, 3) for v in term)),
        ("shaped r*(10, a) + shaping", *(fmt(v, 3) for v in shaped)),
    )
    flip = (
        f"At the puddle the demonstrator leaves by {ACTIONS[best]} ({int(counts[best])} of "
        f"{int(counts.sum())} demonstrations) and never took "
        f"{_or(ACTIONS[a] for a in unseen)}. For {ACTIONS[best]} the "
        f"shaping term is {fmt(term[best], 3)}, which outweighs r* = {fmt(m.r[x, best], 3)} "
        f"and leaves the shaped value {fmt(shaped[best], 3)}, next to r_ML(10, "
        f"{ACTIONS[best]}) = {fmt(r[best], 3)}: that is the "
        f"{'+' if r[best] > 0 else ''}{fmt(r[best], 2)} the figure shows on the red cell. "
        "A penalty paid by every action of one state does not change which action is best "
        "there, so the demonstrations at state 10 cannot show it; r_ML is one of the many "
        "rewards with the demonstrated policy, and the policy under it avoids the puddle as "
        "the true one does (the table above)."
    )
    if unseen:
        flip += (
            f" The never-demonstrated actions ({', '.join(ACTIONS[a] for a in unseen)}) keep "
            "the pseudo-count floor log(1)/η = 0 for Q_ML, not the log of a probability, so "
            f"there r_ML ({', '.join(fmt(r[a], 3) for a in unseen)}) and the shaped value "
            f"({', '.join(fmt(shaped[a], 3) for a in unseen)}) do not agree; both are far "
            f"below r_ML(10, {ACTIONS[best]})."
        )
    return [
        Text(
            "**Why a state's sign can flip: shaping (the puddle).** At the puddle the true "
            "reward is −1 for every action, yet r_ML is positive for one of them. The ML "
            "reward matches r* only up to a per-state shaping term. The demonstrator takes a "
            "with probability ∝ exp(η Q*(x, a)), so the counts give "
            "Q_ML(x, a) = log N(x, a) / η ≈ Q*(x, a) + c(x), where "
            "c(x) = (log N(x) − log Σ_b exp(η Q*(x, b))) / η holds the log of the "
            "number of demonstrations of x (the log-count scaling) and the level of its "
            "values; the closed form then gives r_ML(x, a) ≈ r*(x, a) + c(x) − γ Σ_y P(x, a, y) "
            "c(y). At the goal, where NoOp stays, that is r* + (1 − γ) c(goal): the (1 − γ) "
            "scaling of the table above. A term of this form changes no optimal action "
            "(potential-based shaping) but can change the sign of a state's reward. The "
            "report fits c by least squares weighted by the counts N(x, a) (the inverse "
            "variance of a log count; unseen pairs have weight 0): on the pairs demonstrated "
            f"at least {WELL_SAMPLED} times the shaped true reward matches r_ML to within "
            f"{fmt(worst, 2)} in every world, where r_ML and r* themselves differ by up to "
            f"{fmt(raw, 3)} to {fmt(raw_hi, 3)}."
        ),
        Table(
            (
                "world",
                f"pairs with N ≥ {WELL_SAMPLED}",
                "max |r_ML − r*| there",
                "max |r_ML − shaped r*| there",
                "count-weighted RMS residual",
            ),
            rows,
            align=("l", "r", "r", "r", "r"),
            caption="The shaped comparison: r_ML against r*(x, a) + c(x) − γ Σ_y P(x, a, y) "
            "c(y), with c fitted by count-weighted least squares.",
        ),
        Table(
            ("soft_obstacle, state 10 (puddle)", *ACTIONS),
            puddle_rows,
            align=("l",) + ("r",) * len(ACTIONS),
        ),
        Text(flip),
    ]


def _near_tie_text(
    out: dict[str, Any], mean: dict[str, np.ndarray], ks: tuple[int, ...], ctx: Context
) -> str:
    pairs = [
        (name, x, g, k)
        for name, e in out.items()
        for x, g, k in zip(
            e["no_states_off_goal"], e["eta_gaps_of_no_states"], e["demos_to_separate"], strict=True
        )
    ]
    fall = [name for name in WORLDS if mean[name][-1] < mean[name][0]]
    trend = (
        f"The errors fall as the demonstrations grow on {', '.join(f'`{n}`' for n in fall)}"
        f" (from {', '.join(fmt(mean[n][0], 3) for n in fall)} at {ks[0]:,} per state to "
        f"{', '.join(fmt(mean[n][-1], 3) for n in fall)} at {ks[-1]:,}). "
        if fall
        else "The sweep shows no fall of the errors with these sizes. "
    )
    if not pairs:
        return trend + (
            f"With {ctx.settings.demos_per_state} per state every non-goal "
            "state already gets an optimal action."
        )
    detail = "; ".join(
        f"`{name}` state {x}: η·gap {fmt(g, 2)}, about {fmt(k, 2)} demonstrations to separate "
        "the two best actions"
        for name, x, g, k in pairs
    )
    return trend + (
        f"At {ctx.settings.demos_per_state} per state the wrong actions sit where "
        "the two best actions are nearly tied: their values differ by little, so "
        "the demonstrator's probabilities exp(η Q*) differ by a factor exp(η·gap) "
        "close to 1, and the counts need many samples to rank them (the count "
        "difference exceeds its standard deviation after about (p₁ + p₂) / "
        f"(p₁ − p₂)² demonstrations): {detail}."
    )


SPECS = (
    SectionSpec(
        "4.1",
        "Inverse reinforcement learning by linear programming",
        build_4_1,
        lambda s: len(WORLDS),
    ),
    SectionSpec(
        "4.2",
        "Maximum-likelihood inverse reinforcement learning",
        build_4_2,
        lambda s: len(WORLDS) + 1,
    ),
)
