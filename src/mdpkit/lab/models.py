"""Section 1 of the handout, "Models": assignments 1.1 - 1.4."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from mdpkit import plot, worlds
from mdpkit.lab._core import (
    Block,
    Context,
    Pre,
    SectionSpec,
    Table,
    Text,
    cell_state,
    fmt,
    labels,
    load_text,
    machine_load,
)
from mdpkit.model import MDP, POMDP
from mdpkit.planning import Solution, policy_iteration, value_iteration
from mdpkit.planning._backend import COMPILE_MIN_STATES, backend_name
from mdpkit.planning.kernels import optimal_actions
from mdpkit.plot.grid import grid_axes
from mdpkit.plot.text import policy_text
from mdpkit.pomdp.evaluate import evaluate_pomdp_policy, simulate_episode
from mdpkit.pomdp.pointbased import solve_pomdp
from mdpkit.pomdp.rules import mls_policy, qmdp_policy
from mdpkit.scaling import scaling_study
from mdpkit.worlds.lab_pomdp import lab_pomdp

__all__ = ["SPECS"]

ARROWS = "(↑ N  ↓ S  → E  ← W  ○ NoOp)"
NOISE_DEFAULT = (0.65, 0.15, 0.20)
#: The other noise settings of assignment 1.2 (f): (success, fail, slip).
NOISE_OTHERS = ((0.9, 0.05, 0.05), (0.4, 0.3, 0.3))
NOOP = 4


def row_sum_error(mdp: MDP) -> float:
    """``max |sum_y P[x, a, y] - 1|`` over every state-action pair."""
    sums = np.asarray(mdp.P.sum(axis=1)).reshape(-1)
    return float(np.max(np.abs(sums - 1.0)))


def model_row(name: str, mdp: MDP) -> tuple[str, ...]:
    S, A = mdp.n_states, mdp.n_actions
    return (
        f"`{name}`",
        str(S),
        str(A),
        f"({S}, {A}, {S})",
        str(mdp.nnz),
        f"{mdp.gamma:g}",
        f"{row_sum_error(mdp):.1e}",
    )


MODEL_HEADER = ("model", "states", "actions", "P shape", "nnz(P)", "γ", "max |row sum − 1|")

#: Grid cells (row, column) whose rows of P are shown: a corner, an edge and an interior cell.
SAMPLE_CELLS = (("corner", (0, 0)), ("edge", (1, 0)), ("interior", (1, 1)))


def p_row(mdp: MDP, x: int, a: int) -> str:
    """``P[x, a, :]`` as ``"label: p"`` pairs of the next states with nonzero probability."""
    row = mdp.P[[x * mdp.n_actions + a]]
    ys, ps = row.indices, row.data
    order = np.argsort(ys)
    return ", ".join(f"{mdp.state_labels[int(ys[k])]}: {ps[k]:.4g}" for k in order if ps[k] > 0)


def p_rows_table(names: tuple[str, ...], models: dict[str, MDP]) -> tuple[Table, dict[str, Any]]:
    """The rows ``P[x, a, :]`` of a corner, an edge and an interior cell, one column per world."""
    first = models[names[0]]
    assert first.geometry is not None
    rows: list[tuple[str, ...]] = []
    numbers: dict[str, dict[str, dict[str, Any]]] = {}
    for kind, (i, j) in SAMPLE_CELLS:
        for a, act in enumerate(first.action_labels):
            cells = []
            for name in names:
                m = models[name]
                geo = m.geometry
                x = geo.state_at(i, j) if geo is not None else None
                if x is None:
                    raise ValueError(f"cell {(i, j)} is not a state of {name}")
                cells.append(p_row(m, x, a))
                numbers.setdefault(name, {}).setdefault(kind, {"state": x + 1})[act] = cells[-1]
            x0 = first.geometry.state_at(i, j)
            rows.append((f"{kind}, state {first.state_labels[int(x0 or 0)]}", act, *cells))
    table = Table(
        ("cell", "action", *(f"`{n}`: next state: probability" for n in names)),
        tuple(rows),
        align=("l", "l") + ("l",) * len(names),
        caption="Rows P[x, a, :] (lab labels of the next states); a move into the "
        "border or the obstacle leaves the robot in place.",
    )
    return table, numbers


def size_numbers(mdp: MDP) -> dict[str, Any]:
    return {
        "n_states": mdp.n_states,
        "n_actions": mdp.n_actions,
        "nnz": mdp.nnz,
        "gamma": mdp.gamma,
        "max_row_sum_error": row_sum_error(mdp),
    }


def solution_numbers(sol: Solution) -> dict[str, Any]:
    return {
        "policy": sol.policy,
        "V": sol.V,
        "iterations": sol.iterations,
        "solve_seconds": sol.seconds,
    }


def build_1_1(ctx: Context) -> tuple[list[Block], dict[str, Any]]:
    m = ctx.world("deterministic")
    sol = ctx.optimal("deterministic")
    rows_table, p_rows = p_rows_table(("deterministic",), {"deterministic": m})
    ctx.advance(1)
    S, A = m.n_states, m.n_actions
    step_cost = np.full((S, A), -0.1)
    step_cost[S - 1, NOOP] = 1.0
    choices = {
        "goal_at_4": (
            "goal at state 4: r[4, NoOp] = 1",
            worlds.grid(("....", "....", "....", "G..."), 1.0, 0.0, 0.0),
        ),
        "step_cost": ("step cost: r = −0.1 everywhere, r[16, NoOp] = 1", m.with_reward(step_cost)),
    }
    alt: dict[str, Any] = {}
    fig, axes = grid_axes(2)
    rows = []
    for ax, (key, (title, mdp)) in zip(axes, choices.items(), strict=True):
        s = policy_iteration(mdp)
        plot.policy(mdp, s.policy, ax=ax, title=title, Q=s.Q)
        changed = np.flatnonzero(s.policy != sol.policy)
        alt[key] = {**solution_numbers(s), "changed_states": changed + 1}
        rows.append((title, labels(m, changed), fmt(s.V[0])))
        ctx.advance(1)
    img_alt = ctx.save(
        fig,
        "fig-1-1-rewards.png",
        "Optimal policies for two other rewards",
        "Two other reward functions and their optimal policies (assignment 1.1 f); "
        "dashed frames and light arrows mark tied best actions, as in the figure above.",
    )
    img = ctx.save(
        plot.policy(m, sol.policy, title="deterministic: optimal policy", Q=sol.Q),
        "fig-1-1-policy.png",
        "Optimal policy of the deterministic grid world",
        "The optimal policy of the deterministic world: NoOp (ring) at the goal, "
        "moves S and E everywhere else. Dashed frame: a state where more than one action "
        "is optimal (the tie rule `optimal_actions`); the policy's action (lowest index) is "
        "drawn dark, the other tied actions light.",
    )
    ctx.advance(1)
    goal_noop = bool(sol.policy[S - 1] == NOOP)
    moves_elsewhere = bool(np.all(sol.policy[: S - 1] != NOOP))
    blocks: list[Block] = [
        Text(
            'The deterministic 4 × 4 grid world of Fig. 1 (`mdpkit.worlds.lab("deterministic")`'
            "): every move succeeds, a move into the border leaves the robot in place, and the "
            'reward `r[16, NoOp] = 1` encodes "go to state 16 and stop".'
        ),
        Table(
            MODEL_HEADER,
            (model_row("deterministic", m),),
            caption="Model size and the stochastic-matrix check of assignment 1.1 (d).",
            align=("l", "r", "r", "r", "r", "r", "r"),
        ),
        Text(
            f"Every one of the {S * A} rows `P[x, a, :]` sums to 1 (largest deviation "
            f"{row_sum_error(m):.1e}). Three of them per action, for a corner, an edge and an "
            "interior cell (assignment 1.1 b): every move goes where it points, or stays in "
            "place at the border."
        ),
        rows_table,
        img,
        Pre(policy_text(m, sol.policy), title=f"Optimal policy {ARROWS}"),
        Text(_ties_text(m, sol)),
        Text(
            (
                "As expected, the robot heads for state 16 by a shortest path, takes NoOp there "
                "and never stops anywhere else. "
                if goal_noop and moves_elsewhere
                else "Unexpectedly, the policy does not stop at the goal alone. "
            )
            + f"V*(1) = {fmt(sol.V[0])} = 0.95⁶ / (1 − 0.95) = {fmt(0.95**6 / 0.05)}: six "
            "moves, then a reward of 1 at every step."
        ),
        Text("Other reward functions (assignment 1.1 f):"),
        Table(
            ("reward", "states whose action changes", "V*(1)"), tuple(rows), align=("l", "l", "r")
        ),
        img_alt,
        Text(_alternatives_text(m, alt)),
    ]
    numbers = {
        **size_numbers(m),
        **solution_numbers(sol),
        "goal_noop": goal_noop,
        "tied_states": tied_states(sol) + 1,
        "other_rewards": alt,
        "p_rows": p_rows,
    }
    return blocks, numbers


def _ties_text(m: MDP, sol: Solution) -> str:
    """Which states of 1.1 have tied best actions, which actions tie, and what the figure shows."""
    tied = tied_states(sol)
    if tied.size == 0:
        return "No state has tied best actions."
    best = optimal_actions(sol.Q)
    sets = sorted(
        {" and ".join(m.action_labels[int(a)] for a in np.flatnonzero(best[x])) for x in tied}
    )
    which = f"{sets[0]} are tied" if len(sets) == 1 else "more than one action is optimal"
    return (
        f"In {tied.size} states ({labels(m, tied)}) {which}: their Q* values are equal, "
        f"{fmt(sol.Q[tied[0], best[tied[0]]][0], 6)} at state {tied[0] + 1}, since either "
        "move starts a shortest path to the goal. The policy takes the lowest action index "
        "there; the figure frames those states (dashed) and draws the other tied action light."
    )


def _alternatives_text(m: MDP, alt: dict[str, Any]) -> str:
    moved = alt["goal_at_4"]["changed_states"]
    cost = alt["step_cost"]["changed_states"]
    first = (
        f"Moving the goal to state 4 changes the action in {len(moved)} states "
        f"({labels(m, np.asarray(moved) - 1)}): the bottom row now leads W, and the robot "
        "stops at state 4; elsewhere S was already a shortest move toward either goal."
    )
    if len(cost) == 0:
        second = (
            "The step cost of −0.1 changes no action: with discounting the shortest path "
            "was already the best, and the cost lowers every value without changing the "
            "order of the actions."
        )
    else:
        second = (
            f"The step cost of −0.1 changes the action in {len(cost)} states "
            f"({labels(m, np.asarray(cost) - 1)})."
        )
    return f"{first} {second}"


def tied_states(sol: Solution) -> np.ndarray:
    """States (0-based) where more than one action is optimal (the tie rule)."""
    return np.flatnonzero(optimal_actions(sol.Q).sum(axis=1) > 1)


def smallest_gap(sol: Solution) -> float:
    """Least gap between the best and the second-best action over states without a tie."""
    top2 = np.sort(sol.Q, axis=1)[:, -2:]
    gap = (top2[:, 1] - top2[:, 0])[optimal_actions(sol.Q).sum(axis=1) == 1]
    return float(gap.min()) if gap.size else 0.0


def _on_diagonal(mdp: MDP, states: np.ndarray) -> bool:
    """Whether every one of ``states`` is a grid cell ``(i, i)``."""
    geo = mdp.geometry
    return geo is not None and all(int(geo.cells[x][0]) == int(geo.cells[x][1]) for x in states)


def _noise_text(noise_out: dict[str, Any]) -> str:
    entries = sorted(noise_out.values(), key=lambda e: -e["success"])
    v1 = [e["V"][0] for e in entries]
    changed = [k for k, e in noise_out.items() if len(e["changed_states"])]
    steps = ", ".join(f"{fmt(e['V'][0])} at success {e['success']:g}" for e in entries)
    falling = all(a > b for a, b in zip(v1, v1[1:], strict=False))
    lead = (
        (
            f"More noise lowers the values: V*(1) = {steps}; the less likely a move "
            "succeeds, the later the goal is reached on average. "
        )
        if falling
        else f"V*(1) over these settings, from the least noisy: {steps}; it does not fall "
        "steadily with the noise. "
    )
    if changed:
        return lead + (
            f"The action changes in some states for {', '.join(changed)}; there the "
            "noise changes which move is best."
        )
    text = lead + "The arrows do not change in any state. "
    tied = {tuple(e["tied_states"]) for e in entries}
    if len(tied) == 1:
        states = ", ".join(str(x) for x in next(iter(tied)))
        acts = {" and ".join(a) for e in entries for a in e["tied_actions"].values()}
        text += (
            f"Neither do the tied states: {states or 'none'} in every setting"
            + (f", each with {acts.pop()} tied" if len(acts) == 1 else "")
            + (
                ". They are the cells on the diagonal from state 1 to the goal, and "
                "reflecting the open grid across that diagonal swaps S with E and keeps the "
                "goal in place, whatever the noise. "
                if all(e["tied_on_diagonal"] for e in entries) and states
                else ". "
            )
        )
    else:
        text += "The tied states differ between the settings (the table). "
    gaps = ", ".join(f"{fmt(e['smallest_gap'], 3)} at success {e['success']:g}" for e in entries)
    return text + (
        "What the noise does change is the values and the margins between the actions: "
        f"the smallest gap between the best and the second-best action is {gaps}."
    )


def _intended_into(mdp: MDP, policy: np.ndarray, cell: int, success: float) -> list[int]:
    """States whose chosen action moves into ``cell`` with at least ``success`` probability."""
    P = mdp.dense_P()
    S = mdp.n_states
    return [x for x in range(S) if x != cell and P[x, policy[x], cell] >= success - 1e-12]


def build_1_2(ctx: Context) -> tuple[list[Block], dict[str, Any]]:
    names = ("stochastic", "hard_obstacle", "soft_obstacle")
    fig, axes = grid_axes(3)
    rows, out = [], {}
    texts = []
    for ax, name in zip(axes, names, strict=True):
        m = ctx.world(name)
        sol = ctx.optimal(name)
        plot.policy(m, sol.policy, ax=ax, title=name, Q=sol.Q)
        rows.append(model_row(name, m))
        out[name] = {**size_numbers(m), **solution_numbers(sol)}
        texts.append(Pre(policy_text(m, sol.policy), title=f"{name} {ARROWS}"))
        ctx.advance(1)
    img = ctx.save(
        fig,
        "fig-1-2-worlds.png",
        "Optimal policies of the three noisy worlds",
        "Optimal policies of the noisy worlds: no obstacle, a solid obstacle (black) "
        "and a puddle (red). Dashed frame: tied best actions, the other tied ones drawn "
        "light (the tie rule `optimal_actions`).",
    )
    soft = ctx.world("soft_obstacle")
    puddle = cell_state(soft, "~")
    into = _intended_into(soft, ctx.optimal("soft_obstacle").policy, puddle, NOISE_DEFAULT[0])
    out["soft_obstacle"]["states_heading_into_puddle"] = [x + 1 for x in into]

    layout = worlds.LAYOUTS["stochastic"]
    base = ctx.optimal("stochastic")
    fig2, axes2 = grid_axes(1 + len(NOISE_OTHERS))
    noise_rows, noise_out = [], {}
    for ax, noise in zip(axes2, (NOISE_DEFAULT, *NOISE_OTHERS), strict=True):
        m = worlds.grid(layout, *noise)
        sol = base if noise == NOISE_DEFAULT else policy_iteration(m)
        key = "/".join(f"{v:g}" for v in noise)
        plot.policy(
            m,
            sol.policy,
            ax=ax,
            title=f"success {noise[0]:g}, fail {noise[1]:g}, slip {noise[2]:g}",
            Q=sol.Q,
        )
        changed = np.flatnonzero(sol.policy != base.policy)
        tied = tied_states(sol)
        noise_out[key] = {
            "success": noise[0],
            "fail": noise[1],
            "slip": noise[2],
            **solution_numbers(sol),
            "changed_states": changed + 1,
            "tied_states": tied + 1,
            "tied_actions": {
                m.state_labels[int(x)]: [
                    m.action_labels[int(a)] for a in np.flatnonzero(optimal_actions(sol.Q)[x])
                ]
                for x in tied
            },
            "tied_on_diagonal": bool(
                m.geometry is not None
                and all(i == j for i, j in (m.geometry.cells[x] for x in tied))
            ),
            "smallest_gap": smallest_gap(sol),
            "max_row_sum_error": row_sum_error(m),
        }
        noise_rows.append(
            (
                f"{noise[0]:g} / {noise[1]:g} / {noise[2]:g}",
                fmt(sol.V[0]),
                fmt(sol.V[m.n_states - 1]),
                labels(m, tied),
                fmt(smallest_gap(sol), 3),
                labels(m, changed),
            )
        )
        ctx.advance(1)
    img2 = ctx.save(
        fig2,
        "fig-1-2-noise.png",
        "Optimal policies for three noise settings",
        "The stochastic world under three noise settings (assignment 1.2 f); dashed "
        "frames mark the tied states of the table.",
    )
    hard = ctx.world("hard_obstacle")
    labels_ = _obstacle_labels(ctx.world("stochastic"), hard)
    rows_table, p_rows = p_rows_table(names, {n: ctx.world(n) for n in names})
    blocks: list[Block] = [
        Text(
            "Each move succeeds with probability 0.65, fails (the robot stays) with 0.15, and "
            "with 0.20 puts the robot in a uniformly chosen free neighbouring cell. The "
            f"obstacle sits in the cell that is state {labels_['solid_cell_16']} of the "
            "16-cell worlds. It is not a state, so the obstacle world numbers its "
            f"{hard.n_states} free cells column by column and skips it: in that world (and in "
            f"the figure below) state {labels_['below_obstacle']} is the free cell below the "
            f"black one and the goal is state {labels_['goal']}. The puddle world penalises "
            f"every action in state {labels_['puddle']} (the red cell) by −1."
        ),
        Text(
            f'The handout\'s 1.2 (g) asks for the reward "go to state 16 and stop" in the '
            f"obstacle world too, but that world has no state 16: its goal, the bottom-right "
            f"cell, is state {labels_['goal']}, and the report uses r[{labels_['goal']}, NoOp] "
            f"= {fmt(labels_['goal_reward'])}."
        ),
        Table(
            MODEL_HEADER,
            tuple(rows),
            caption="The noisy worlds and their row-sum checks (assignment 1.2 d, h, k).",
            align=("l", "r", "r", "r", "r", "r", "r"),
        ),
        Text(
            "The rows of P for a corner, an edge and an interior cell of each world (1.2 b, "
            "g, j). The robot's own cell gets the 0.15 of failing; the intended cell gets "
            "0.65 plus its share of the slip; a move into the border or the obstacle keeps "
            "the robot in place with 0.65 + 0.15 = 0.80. The 0.20 slip is split evenly over "
            "the free neighbours, the intended one included: 0.1 each for the 2 of a corner, "
            "0.0667 for the 3 on an edge or beside the obstacle (state 6 of the obstacle "
            "world), 0.05 for the 4 of an interior cell."
        ),
        rows_table,
        img,
        *texts,
        Text(
            "The policies go to the goal and stop there. With the obstacle, the robot goes "
            "around the black cell. In the puddle world no chosen move heads into the puddle "
            f"(states whose intended move enters state 10: {labels(soft, into)}); the paths "
            "go around it."
        ),
        Text("Other transition probabilities (assignment 1.2 f), as success / fail / slip:"),
        Table(
            (
                "success / fail / slip",
                "V*(1)",
                "V*(16)",
                "states with tied best actions",
                "smallest gap",
                "states whose action changes",
            ),
            tuple(noise_rows),
            align=("l", "r", "r", "l", "r", "l"),
            caption="Smallest gap: the least difference, over the states without a tie, "
            "between the best and the second-best action value.",
        ),
        img2,
        Text(_noise_text(noise_out)),
    ]
    return blocks, {"worlds": out, "noise": noise_out, "labels": labels_, "p_rows": p_rows}


def _obstacle_labels(open_world: MDP, hard: MDP) -> dict[str, Any]:
    """Lab labels around the obstacle, read from the grids the figures are drawn from."""
    geo16, geo15 = open_world.geometry, hard.geometry
    assert geo16 is not None and geo15 is not None
    ((i, j),) = geo15.cells_of("#")
    solid = geo16.state_at(i, j)
    below = geo15.state_at(i + 1, j)
    goal = cell_state(hard, "G")
    puddle = cell_state(worlds.lab("soft_obstacle"), "~")
    return {
        "solid_cell_16": int(solid or 0) + 1,
        "below_obstacle": int(below or 0) + 1,
        "obstacle_row_col": [i, j],
        "goal": goal + 1,
        "goal_reward": float(hard.r[goal, NOOP]),
        "puddle": puddle + 1,
    }


#: Timed solves behind the 1.3 printout (after one untimed warm-up solve).
PRINTOUT_SOLVES = 101


def printout_solution(task: MDP) -> tuple[Solution, list[float]]:
    """The handout's printout of value iteration on ``task``, timed after compilation.

    One untimed solve pays any one-time cost (compiling the numba kernels, for models of
    :data:`~mdpkit.planning._backend.COMPILE_MIN_STATES` states or more); then
    :data:`PRINTOUT_SOLVES` solves are timed (:attr:`Solution.seconds`, as the scaling study
    records them). The returned solution carries the median of those times, so that its
    ``summary()`` shows it.
    """
    value_iteration(task)
    runs = [value_iteration(task) for _ in range(PRINTOUT_SOLVES)]
    times = [float(s.seconds) for s in runs]
    return replace(runs[-1], seconds=float(np.median(times))), times


def moves_to_finish(V: np.ndarray, gamma: float) -> int:
    """Most moves any state needs to finish a deterministic task: ``max_x n(x)``.

    On a task whose only reward is 1 per step at the last goal, ``V*(x) = γⁿ⁽ˣ⁾ / (1 − γ)``,
    so ``n(x) = log((1 − γ) V*(x)) / log γ``.
    """
    n = np.log((1.0 - gamma) * np.asarray(V, dtype=np.float64)) / np.log(gamma)
    return int(np.round(n.max()))


def build_1_3(ctx: Context) -> tuple[list[Block], dict[str, Any]]:
    base = ctx.world("deterministic")
    task = worlds.sequential(base, [9, 15])
    sol, times = printout_solution(task)
    sup = value_iteration(task, stopping="supnorm")
    ctx.advance(1)
    img = ctx.save(
        plot.policy(task, sol.policy, Q=sol.Q),
        "fig-1-3-task.png",
        "Policy of the task visit 10 then 16, two stages side by side",
        "Task [10, 16]: left, the stage before state 10 is visited; right, after. Dashed "
        "frame: tied best actions, the other tied ones drawn light.",
    )
    st = ctx.settings
    far: list[int] = []
    load = machine_load()

    def on_solve(info: Any) -> None:
        far.append(moves_to_finish(info.value, base.gamma))
        ctx.advance(1)

    result = scaling_study(
        base,
        max_goals=st.scaling_goals,
        repeats=st.scaling_repeats,
        rng=ctx.rng("1.3", "scaling"),
        callback=on_solve,
    )
    longest = worlds.sequential(base, result.rows[-1].goals[0])
    sup_longest = value_iteration(longest, stopping="supnorm").iterations
    fig = plot.scaling_curve(result)
    fig.axes[0].xaxis.set_major_locator(MaxNLocator(integer=True))
    img2 = ctx.save(
        fig,
        "fig-1-3-scaling.png",
        "Solve time and number of states against task length",
        "Assignment 1.3 (f): value-iteration time (left axis) and states (right "
        "axis) against the number of goals.",
    )
    shown = sorted({1, 2, 3, st.scaling_goals // 2, st.scaling_goals} - {0})
    per_sweep = [sweep_seconds(row) for row in result.rows]
    table_rows = tuple(
        (
            str(row.length),
            str(row.n_states),
            str(row.nnz),
            f"{row.median_iterations:g}",
            f"{row.median_seconds * 1e3:.2f}",
            f"{per * 1e6:.1f}",
        )
        for row, per in zip(result.rows, per_sweep, strict=True)
        if row.length in shown
    )
    iterations = [k for row in result.rows for k in row.iterations]
    scaling = {
        "method": result.method,
        "stopping": "span",
        "repeats": result.repeats,
        "base_states": base.n_states,
        "lengths": result.lengths,
        "n_states": result.n_states,
        "nnz": [row.nnz for row in result.rows],
        "median_iterations": result.median_iterations,
        "goals": [[[g + 1 for g in seq] for seq in row.goals] for row in result.rows],
        "median_seconds": result.median_seconds,
        "median_sweep_seconds": per_sweep,
        "moves_to_finish": far,
        "sweeps_are_moves_plus_one": int(
            sum(k == n + 1 for k, n in zip(iterations, far, strict=True))
        ),
        "tasks": len(iterations),
        "supnorm_iterations_longest": sup_longest,
    }
    scaling["factors"] = scaling_factors(scaling)
    blocks: list[Block] = [
        Text(
            '"Visit state 10, then go to 16 and stop" cannot be written as a reward on the '
            "16 cells: the reward of state 16 would have to depend on the past. Augmenting "
            "the state with the number of goals reached so far makes it Markov again: state "
            "`i * 16 + x` is cell x in stage i (`mdpkit.worlds.sequential(world, [9, 15])`, "
            "0-based goals)."
        ),
        Table(MODEL_HEADER, (model_row("[10, 16]", task),), align=("l",) + ("r",) * 6),
        Pre(
            sol.summary(),
            title="value iteration, span stopping rule (the default of `mdpkit.value_iteration`)",
        ),
        Text(_printout_text(sol, sup, len(times))),
        img,
        Pre(policy_text(task, sol.policy), title=f"Both stages {ARROWS}"),
        Text(_task_text(sol.V[0], ctx.optimal("deterministic").V[0])),
        Text(
            f"Scaling (assignment 1.3 f): tasks of 1 to {st.scaling_goals} random goals, "
            f"{st.scaling_repeats} goal sequences per length, solved by value iteration with "
            "the span rule of the printout, timed as there (after the kernels are compiled). "
            "A task of L goals has 16·L states and 16·L·5 state-action pairs, so a sweep "
            f"does O(L) arithmetic. {_scaling_text(scaling)}"
        ),
        Table(
            (
                "goals",
                "states",
                "nnz(P)",
                "iterations (median)",
                "solve ms (median)",
                "µs per sweep (median)",
            ),
            table_rows,
            align=("r",) * 6,
            caption=f"Medians over the {st.scaling_repeats} goal sequences of each length; "
            "each task is solved once, so a pause of the machine shows in its row."
            + load_text(load, "tasks"),
        ),
        img2,
    ]
    numbers = {
        "task": {
            "goals": [10, 16],
            **size_numbers(task),
            **solution_numbers(sol),
            "V_start": float(sol.V[0]),
            "stopping": "span",
            "supnorm_iterations": sup.iterations,
            "printout_solves": len(times),
            "printout_sweep_seconds": sol.seconds_per_iteration,
        },
        "scaling": scaling,
        "load": load,
    }
    return blocks, numbers


def sweep_seconds(row: Any) -> float:
    """Median over the repeats of one task length of the solve time per sweep."""
    return float(np.median(np.asarray(row.seconds) / np.maximum(row.iterations, 1)))


def _printout_text(sol: Solution, sup: Solution, solves: int) -> str:
    return (
        f"The printout is `Solution.summary()`; its time is the median of {solves} solves run "
        "after one untimed warm-up solve, so it leaves out any one-time cost (the "
        f"{sol.V.shape[0]}-state task runs the {backend_name(sol.V.shape[0])} kernels; "
        f"from {COMPILE_MIN_STATES:,} states on the numba kernels are compiled on first "
        "use), and it is measured like the scaling table below. Its stopping rule is "
        "the span rule, the default of `mdpkit.value_iteration`: stop when the "
        "MacQueen–Porteus bounds on V* − V are narrower than 2·1e-8, which takes "
        f"{sol.iterations} sweeps here. The sup-norm rule of 2.2 (stop when "
        "(γ / (1 − γ)) · max |V(k) − V(k−1)| < 1e-8) takes "
        f"{sup.iterations} sweeps on the same task. The handout's printout shows 325 "
        f"iterations from its own loop, whose rule it does not give; γ³²⁵ = "
        f"{0.95**325:.1e}, so its loop stopped once the change per sweep was about that "
        "small."
    )


def scaling_factors(s: dict[str, Any]) -> dict[str, float]:
    """Growth from the shortest to the longest task: nnz, sweeps, time per sweep, total."""
    return {
        "length": float(s["lengths"][-1] / s["lengths"][0]),
        "nnz": float(s["nnz"][-1] / s["nnz"][0]),
        "sweeps": float(s["median_iterations"][-1] / s["median_iterations"][0]),
        "sweep_seconds": float(s["median_sweep_seconds"][-1] / s["median_sweep_seconds"][0]),
        "total_seconds": float(s["median_seconds"][-1] / s["median_seconds"][0]),
    }


def _scaling_text(s: dict[str, Any]) -> str:
    f = s["factors"]
    its, t, per = s["median_iterations"], s["median_seconds"], s["median_sweep_seconds"]
    K = int(s["lengths"][-1])
    text = (
        f"From 1 to {K} goals the states and nnz(P) grow ×{f['nnz']:.3g} ({s['nnz'][0]} → "
        f"{s['nnz'][-1]} stored transitions); the median number of sweeps grows "
        f"×{f['sweeps']:.3g} ({its[0]:g} → {its[-1]:g}), the time per sweep "
        f"×{f['sweep_seconds']:.3g} ({per[0] * 1e6:.1f} → {per[-1] * 1e6:.1f} µs) and the "
        f"total solve time ×{f['total_seconds']:.3g} ({t[0] * 1e3:.2f} → {t[-1] * 1e3:.2f} ms). "
    )
    if f["sweeps"] >= f["sweep_seconds"]:
        text += "Most of the growth comes from the number of sweeps. "
    else:
        text += "Most of the growth comes from the time per sweep. "
    if f["sweep_seconds"] < 0.5 * f["nnz"]:
        text += (
            "The time per sweep grows far less than nnz(P): at these sizes most of a "
            "sweep's time does not scale with the number of transitions. "
        )
    matched, tasks = s["sweeps_are_moves_plus_one"], s["tasks"]
    text += (
        "Why the sweeps grow: on these deterministic tasks V*(x) = γⁿ⁽ˣ⁾ / (1 − γ), where "
        "n(x) is the number of moves state x needs to finish the task. The change "
        "V(k) − V(k−1) is γᵏ⁻¹ in every state already within k − 1 moves of the end, so the "
        "span rule stops once the reward has reached the farthest state: "
        f"the sweeps equal max n(x) + 1 in {matched} of the {tasks} tasks solved. "
        "A longer goal sequence makes the farthest state's path longer. "
        f"The sup-norm rule does not see this: it takes {s['supnorm_iterations_longest']} "
        f"sweeps on the first task of {K} goals too, a count set by γ and the tolerance."
    )
    return text


def _task_text(v_task: float, v_direct: float) -> str:
    text = (
        "Before state 10 is visited (left) every arrow leads to 10, and at 10 itself the "
        "robot stays (staying there counts as the visit); afterwards (right) every arrow "
        f"leads to 16, where the robot stops. V*(1, stage 0) = {fmt(v_task)}"
    )
    if abs(v_task - v_direct) <= 1e-6:
        return text + (
            ", the same as for going straight to 16: state 10 lies on a shortest "
            "path from state 1, so the detour costs nothing from there."
        )
    return text + f", against {fmt(v_direct)} for going straight to 16: the detour costs."


def _stats_numbers(stats: Any) -> dict[str, Any]:
    return {"mean": stats.mean, "std": stats.std, "success_rate": stats.success_rate}


#: The map of the MLS failure variant: the goal above a puddle at the east end.
COLUMN_LAYOUT = ("....G", "....~")


def column_sensor_pomdp() -> POMDP:
    """A two-row corridor whose sensor reports the column only: the rows look the same.

    The goal ends the top row and a puddle (reward −1 per step) the bottom row; moves are
    deterministic; the robot starts anywhere else with a uniform belief. The observation
    ``O[y, a, z] = 1`` for ``z`` the column of ``y``, so the sensor cannot tell the top row
    from the bottom one, nor the goal from the puddle.
    """
    mdp = worlds.grid(COLUMN_LAYOUT, 1.0, 0.0, 0.0)
    geo = mdp.geometry
    assert geo is not None
    S, A = mdp.n_states, mdp.n_actions
    cols = np.array([int(j) for _, j in geo.cells])
    obs = np.zeros((S, A, geo.n_cols))
    obs[np.arange(S), :, cols] = 1.0
    start = np.ones(S)
    start[[cell_state(mdp, "G"), cell_state(mdp, "~")]] = 0.0
    return POMDP(
        mdp,
        obs,
        start=start / start.sum(),
        observation_labels=tuple(f"column {j + 1}" for j in range(geo.n_cols)),
    )


def _row(name: str, stats: Any) -> tuple[str, ...]:
    rate = "n/a" if stats.success_rate is None else f"{100 * stats.success_rate:.1f} %"
    return (name, f"{stats.mean:.3f} ± {stats.std:.3f}", rate)


def _qmdp_check(
    pomdp: POMDP, rules: dict[str, Any], ctx: Context, n: int, horizon: int
) -> dict[str, Any]:
    """On the beliefs of ``n`` MLS episodes: where QMDP strictly prefers another action."""
    mls, qmdp = rules["mls"], rules["qmdp"]
    gen = ctx.rng("1.4", "belief-check")
    B = np.concatenate(
        [simulate_episode(pomdp, mls, horizon=horizon, rng=gen).beliefs for _ in range(n)]
    )
    a_mls = np.asarray(mls(B))
    best = optimal_actions(B @ qmdp.alphas.T)
    strict = ~best[np.arange(B.shape[0]), a_mls]
    return {
        "episodes": n,
        "beliefs": int(B.shape[0]),
        "qmdp_strictly_prefers_other": int(strict.sum()),
        "qmdp_tied_beliefs": int(np.count_nonzero(best.sum(axis=1) > 1)),
        "actions_differ": int(np.count_nonzero(np.asarray(qmdp(B)) != a_mls)),
    }


def _variant(ctx: Context) -> tuple[list[Block], dict[str, Any]]:
    """The MLS failure: a sensor that cannot tell the two rows apart."""
    st = ctx.settings
    pomdp = column_sensor_pomdp()
    mdp = pomdp.mdp
    rules = {"mls": ("MLS", mls_policy(pomdp)), "qmdp": ("QMDP", qmdp_policy(pomdp))}
    evals = {
        k: evaluate_pomdp_policy(
            pomdp,
            r,
            n_episodes=st.pomdp_episodes,
            horizon=st.pomdp_horizon,
            rng=ctx.rng("1.4", "variant"),
        )
        for k, (_, r) in rules.items()
    }
    rows = [_row("MDP optimal policy, full observation", evals["mls"].mdp)]
    rows += [_row(name, evals[k].rule) for k, (name, _) in rules.items()]
    start = 1  # the bottom-left cell
    traces = {
        k: simulate_episode(pomdp, r, horizon=10, rng=ctx.rng("1.4", "trace"), start_state=start)
        for k, (_, r) in rules.items()
    }
    trace = traces["mls"]

    def steps(tr: Any) -> str:
        return "\n".join(
            f"t = {t:2d}: robot at {mdp.state_labels[int(tr.states[t])]:>2}, most likely "
            f"state {mdp.state_labels[int(np.argmax(tr.beliefs[t]))]:>2}, action "
            f"{mdp.action_labels[int(tr.actions[t])]}"
            for t in range(len(tr.actions))
        )

    puddle, goal = cell_state(mdp, "~"), cell_state(mdp, "G")
    divergence, div_numbers = _divergence(mdp, rules, traces, goal, puddle)
    stuck = bool(trace.states[-1] == puddle and trace.actions[-1] == NOOP)
    mls_rate = evals["mls"].rule.success_rate or 0.0
    qmdp_rate = evals["qmdp"].rule.success_rate or 0.0
    text = (
        f"MLS reaches the goal in {100 * mls_rate:.1f} % of the episodes, QMDP in "
        f"{100 * qmdp_rate:.1f} % and the fully observed policy in "
        f"{100 * (evals['mls'].mdp.success_rate or 0):.1f} %. "
    )
    if stuck:
        text += (
            f"The first episode above starts in the bottom row (state {start + 1}). The two rows "
            "are equally likely, and MLS breaks the tie toward the lower index, the top "
            "row, so it drives east as if it were there, straight into the puddle "
            f"(state {puddle + 1}); the sensor then reports the goal's column, MLS takes "
            f"itself to be at the goal (state {goal + 1}) and takes NoOp in the puddle "
            "for ever. QMDP weighs both rows instead. " + divergence + " From "
            "the same start QMDP reaches the goal (the second trace, which ends in state "
            f"{mdp.state_labels[int(traces['qmdp'].states[-1])]}). MLS works on the "
            "lab's POMDP only because there every likely state wants about the same "
            "action."
        )
    else:
        text += "In the episode above MLS does not end stuck in the puddle."
    blocks: list[Block] = [
        Text(
            "**Where MLS fails.** The handout warns that MLS does well here only because the "
            "problem is simple. A variant shows it: a two-row corridor "
            f"(`{' / '.join(COLUMN_LAYOUT)}`, moves that always succeed) whose sensor reports the "
            "column and nothing else, so it cannot tell the top row from the bottom row, nor "
            "the goal (top right) from the puddle below it (−1 per step). Start belief: "
            "uniform over the 8 other cells."
        ),
        Table(
            ("controller", "discounted return (mean ± std)", "success"),
            tuple(rows),
            align=("l", "r", "r"),
            caption=f"{st.pomdp_episodes} episodes of {st.pomdp_horizon} steps each.",
        ),
        Pre(steps(trace), title=f"One MLS episode from state {start + 1} (bottom left)"),
        Pre(steps(traces["qmdp"]), title=f"One QMDP episode from state {start + 1}"),
        Text(text),
    ]
    numbers = {
        "layout": list(COLUMN_LAYOUT),
        "rules": {k: _stats_numbers(evals[k].rule) for k in rules},
        "mdp": _stats_numbers(evals["mls"].mdp),
        "trace_states": trace.states + 1,
        "trace_actions": trace.actions,
        "qmdp_trace_states": traces["qmdp"].states + 1,
        "qmdp_trace_actions": traces["qmdp"].actions,
        "qmdp_against_mls": div_numbers,
        "mls_stuck_in_puddle": stuck,
    }
    return blocks, numbers


def _qmdp_steps(trace: Any, rules: dict[str, Any]) -> list[dict[str, Any]]:
    """Per step of ``trace``: QMDP's ``Q(b, a) = b · Q*(·, a)``, its tied best set, both actions.

    The tie set is the shared tie rule (:func:`optimal_actions`); MLS's action is taken at
    the same belief.
    """
    mls, qmdp = rules["mls"][1], rules["qmdp"][1]
    out = []
    for t in range(len(trace.actions)):
        b = trace.beliefs[t]
        q = b @ qmdp.alphas.T
        out.append(
            {
                "t": t,
                "belief": b,
                "q": q,
                "best": optimal_actions(q[None, :])[0],
                "qmdp": int(qmdp(b)),
                "mls": int(mls(b)),
                "state": int(trace.states[t]),
            }
        )
    return out


def _divergence(
    mdp: MDP, rules: dict[str, Any], traces: dict[str, Any], goal: int, puddle: int
) -> tuple[str, dict[str, Any]]:
    """Where QMDP and MLS part, in words: ties named as ties, preferences only where strict.

    The first step of the QMDP trace whose action differs from MLS's at the same belief is
    quoted as a tie when MLS's action is among QMDP's tied best; the illustrating
    preference is the first step of the MLS trace where it is not.
    """
    names, P = mdp.action_labels, mdp.dense_P()
    label = mdp.state_labels
    numbers: dict[str, Any] = {"tie_step": None, "strict_step": None}
    parts = []
    differ = [s for s in _qmdp_steps(traces["qmdp"], rules) if s["qmdp"] != s["mls"]]
    if differ and differ[0]["best"][differ[0]["mls"]]:
        d = differ[0]
        tied = [names[a] for a in np.flatnonzero(d["best"])]
        numbers["tie_step"] = {k: d[k] for k in ("t", "belief", "q", "qmdp", "mls")}
        parts.append(
            f"At t = {d['t']} of its episode, in state {label[d['state']]}, QMDP takes "
            f"{names[d['qmdp']]} where MLS takes {names[d['mls']]}, but that is a tie, not a "
            f"preference: {' = '.join(f'Q({a})' for a in tied)} = {fmt(d['q'][d['qmdp']], 6)} "
            f"under the shared tie rule, and the lowest action index picks {names[d['qmdp']]}."
        )
    strict = [s for s in _qmdp_steps(traces["mls"], rules) if not s["best"][s["mls"]]]
    if not strict:
        parts.append("Along the MLS episode QMDP never strictly prefers another action.")
        return " ".join(parts), numbers
    d = strict[0]
    a, m = d["qmdp"], d["mls"]
    support = np.flatnonzero(d["belief"] > 0)
    reaches = bool(np.all(P[support, a, goal] == 1.0))
    numbers["strict_step"] = {
        **{k: d[k] for k in ("t", "belief", "q", "qmdp", "mls")},
        "belief_support": support + 1,
        "reaches_goal_from_every_possible_cell": reaches,
    }
    where = " and ".join(f"{label[x]} ({fmt(d['belief'][x], 3)})" for x in support)
    parts.append(
        "The first step where QMDP strictly prefers another action than MLS is "
        f"t = {d['t']} of the MLS episode: the belief is on states {where}, MLS takes "
        f"{names[m]} and QMDP would take {names[a]}, with "
        f"Q({names[a]}) = {fmt(d['q'][a], 6)} against Q({names[m]}) = {fmt(d['q'][m], 6)}"
        + (f": {names[a]} reaches the goal from every cell the belief allows." if reaches else ".")
    )
    return " ".join(parts), numbers


def build_1_4(ctx: Context) -> tuple[list[Block], dict[str, Any]]:
    st = ctx.settings
    pomdp = lab_pomdp()
    mdp = pomdp.mdp
    sol = solve_pomdp(pomdp, rtol=st.pomdp_rtol, rng=ctx.rng("1.4", "solver"))
    ctx.advance(1)
    rules = {
        "mls": ("MLS (most likely state)", mls_policy(pomdp)),
        "qmdp": ("QMDP", qmdp_policy(pomdp)),
        "pbvi": ("point-based solution (bound-guided search)", sol.rule),
    }
    horizons = tuple(sorted({*st.pomdp_horizons, st.pomdp_horizon}))
    runs: dict[str, dict[int, Any]] = {}
    for key, (_, rule) in rules.items():
        runs[key] = {
            h: evaluate_pomdp_policy(
                pomdp, rule, n_episodes=st.pomdp_episodes, horizon=h, rng=ctx.rng("1.4", "runs")
            )
            for h in horizons
        }
        ctx.advance(1)
    evals = {key: runs[key][st.pomdp_horizon] for key in rules}
    full = evals["mls"].mdp

    rows = [_row("MDP optimal policy, full observation", full)]
    numbers: dict[str, Any] = {
        "episodes": st.pomdp_episodes,
        "horizon": st.pomdp_horizon,
        "rules": {"mdp": _stats_numbers(full)},
    }
    diffs = []
    for key, (name, _) in rules.items():
        stats = evals[key].rule
        rows.append(_row(name, stats))
        d = full.returns - stats.returns
        se = float(d.std(ddof=1) / np.sqrt(d.size))
        numbers["rules"][key] = {
            **_stats_numbers(stats),
            "gap_to_mdp": float(d.mean()),
            "gap_standard_error": se,
        }
        diffs.append((name, float(d.mean()), se))
    success = {
        h: {
            "mdp": runs["mls"][h].mdp.success_rate,
            **{k: runs[k][h].rule.success_rate for k in rules},
        }
        for h in horizons
    }
    numbers["success_by_horizon"] = {str(h): v for h, v in success.items()}
    differ = [h for h in horizons if len({round(v or 0.0, 12) for v in success[h].values()}) > 1]
    numbers["horizons_where_success_differs"] = differ
    names = {
        "mdp": "MDP optimal policy, full observation",
        **{k: name for k, (name, _) in rules.items()},
    }
    success_rows = tuple(
        (names[k], *(f"{100 * (success[h][k] or 0.0):.1f} %" for h in horizons))
        for k in ("mdp", *rules)
    )
    V_full = float(pomdp.start @ value_iteration(mdp).V)
    numbers["bounds"] = {
        "pbvi_lower": sol.value,
        "pbvi_upper": sol.upper,
        "qmdp": sol.qmdp,
        "fib": sol.fib,
        "full_observation": V_full,
        "converged": sol.converged,
        "vectors": int(sol.alphas.shape[0]),
        "beliefs": int(sol.beliefs.shape[0]),
        "solve_seconds": sol.seconds,
    }
    check = _qmdp_check(pomdp, {k: r for k, (_, r) in rules.items()}, ctx, 100, st.pomdp_horizon)
    numbers["qmdp_check"] = check

    fig = Figure(figsize=(6.4, 4.0), layout="constrained")
    ax = fig.add_subplot()
    bins = np.linspace(
        min(full.returns.min(), *(e.rule.returns.min() for e in evals.values())),
        max(full.returns.max(), *(e.rule.returns.max() for e in evals.values())),
        31,
    ).tolist()
    ax.hist(
        full.returns, bins=bins, alpha=0.55, label="MDP policy, full observation", color="#1f3b73"
    )
    ax.hist(evals["mls"].rule.returns, bins=bins, alpha=0.55, label="MLS", color="#c0602a")
    ax.set_xlabel(f"discounted return over {st.pomdp_horizon} steps")
    ax.set_ylabel("episodes")
    ax.set_title(f"Goal-sensor POMDP: {st.pomdp_episodes} episodes each", fontsize=10)
    ax.legend(fontsize=9)
    img = ctx.save(
        fig,
        "fig-1-4-returns.png",
        "Histogram of discounted returns, MLS and MDP",
        "Discounted returns of the MLS rule and of the fully observed optimal policy "
        "on the same start states and transition noise.",
    )
    trace = simulate_episode(
        pomdp,
        rules["mls"][1],
        horizon=st.pomdp_horizon,
        rng=ctx.rng("1.4", "episode"),
        start_state=0,
    )
    certain = np.flatnonzero(trace.beliefs.max(axis=1) >= 1.0 - 1e-9)
    last = int(certain[0]) if certain.size else len(trace.beliefs) - 1
    stays = bool(certain.size and np.all(trace.beliefs[last:].max(axis=1) >= 1.0 - 1e-9))
    numbers["belief_figure"] = {"steps_shown": last + 1, "certain_from": last, "stays": stays}
    img2 = ctx.save(
        plot.belief_episode(pomdp, trace, steps=list(range(last + 1)), columns=4),
        "fig-1-4-belief.png",
        "Belief over one MLS episode from state 1",
        "Belief tracking (eq. 1) in one MLS episode started in state 1: the belief "
        "b(x) printed in each cell, the orange ring on the robot's true (hidden) "
        "cell, and in each title the action taken and the observation seen. Every step "
        f"is shown, from t = 0 to t = {last}"
        + (
            f", when the sensor reports the goal and the belief becomes certain; it stays "
            f"certain for the remaining {len(trace.beliefs) - 1 - last} steps of the episode."
            if stays
            else "."
        ),
    )
    ctx.advance(1)
    mls = numbers["rules"]["mls"]
    below = mls["mean"] < full.mean
    same = bool(np.array_equal(evals["qmdp"].rule.returns, evals["mls"].rule.returns))
    numbers["qmdp_same_returns_as_mls"] = same
    variant_blocks, numbers["variant"] = _variant(ctx)
    blocks: list[Block] = [
        Text(
            "The stochastic world seen through a goal sensor (`mdpkit.worlds.lab_pomdp()`): "
            "the observation is `Goal` exactly when the robot is in state 16 and `None` "
            "everywhere else, so the robot must infer its position from its own actions and "
            "the dynamics. The belief is updated by eq. (1) after each action and observation. "
            "MLS acts as the optimal MDP policy would in the most probable state; QMDP picks "
            "the action maximising the expected Q* under the belief; the point-based solver "
            "plans on beliefs directly."
        ),
        Text(
            f"Each controller runs {st.pomdp_episodes} episodes from a start state drawn "
            "uniformly among the 15 non-goal states, with the start belief uniform over them; "
            "every controller sees the same start states and transition noise. Success: the "
            "robot is in state 16 at some step."
        ),
        Table(
            (
                "controller",
                f"discounted return over {st.pomdp_horizon} steps (mean ± std)",
                f"success within {st.pomdp_horizon} steps",
            ),
            tuple(rows),
            align=("l", "r", "r"),
        ),
        Text(
            f"Within {st.pomdp_horizon} steps every controller gets there "
            + (
                "in every episode, so that column says nothing; "
                if all((v or 0) >= 1 for v in success[st.pomdp_horizon].values())
                else "almost always; "
            )
            + "the success within fewer steps (the same episodes, cut short) tells them "
            "apart:"
        ),
        Table(
            ("controller", *(f"within {h} steps" for h in horizons)),
            success_rows,
            align=("l",) + ("r",) * len(horizons),
            caption="The fraction of episodes that reach state 16 within H steps, i.e. the "
            "distribution of the time to the goal. The controllers differ at H = "
            + (", ".join(map(str, differ)) or "no horizon")
            + ".",
        ),
        Table(
            ("controller", "return below the MDP policy", "standard error"),
            tuple((name, f"{d:.3f}", f"{se:.3f}") for name, d, se in diffs),
            caption="Paired differences over the same episodes.",
        ),
        img,
        Text(_pomdp_text(below, mls)),
        Text(_qmdp_text(check, same)),
        img2,
        Text(
            f"Values at the start belief (infinite horizon): the point-based solver brackets "
            f"the optimal POMDP value in [{fmt(sol.value, 5)}, {fmt(sol.upper, 5)}]; the QMDP "
            f"bound is {fmt(sol.qmdp, 5)} and the fully observed MDP gets {fmt(V_full, 5)}. "
            "The simulated returns are lower because they stop after "
            f"{st.pomdp_horizon} steps."
        ),
        *variant_blocks,
    ]
    return blocks, numbers


def _pomdp_text(below: bool, mls: dict[str, Any]) -> str:
    return (
        f"MLS comes out {'below' if below else 'not below'} the fully observed policy, "
        "as in the handout (there 5.075 ± 1.514 against 5.793 ± 1.170, with episode "
        f"settings it does not give): it loses {fmt(mls['gap_to_mdp'], 3)} ± "
        f"{fmt(mls['gap_standard_error'], 2)} per episode, the price of not knowing where "
        "the robot is. The sensor says nothing until the goal is reached, so the belief "
        "only drifts toward the bottom-right corner as the robot moves without seeing the "
        "goal (the belief panels below)."
    )


def _qmdp_text(check: dict[str, Any], same: bool) -> str:
    head = (
        "QMDP and MLS give identical returns, episode by episode. "
        if same
        else "QMDP and MLS do not give identical returns. "
    )
    return head + (
        f"On the {check['beliefs']:,} beliefs of {check['episodes']} simulated MLS episodes, "
        "QMDP strictly prefers an action other than MLS's at "
        f"{check['qmdp_strictly_prefers_other']} of them, its best actions are tied at "
        f"{check['qmdp_tied_beliefs']}, and the two rules choose different actions "
        f"at {check['actions_differ']}. "
        + (
            "So along these trajectories the expected Q* under the belief is always largest "
            "(at most tied) for the action of the most likely cell: QMDP never wants "
            "anything else, and the two rules act alike."
            if check["actions_differ"] == 0
            else "So the two rules do part at some beliefs."
        )
    )


SPECS = (
    SectionSpec("1.1", "Markov decision problems", build_1_1, lambda s: 4),
    SectionSpec("1.2", "Other grid worlds", build_1_2, lambda s: 6),
    SectionSpec(
        "1.3",
        "Tasks requiring a sequence of steps",
        build_1_3,
        lambda s: 1 + s.scaling_goals * s.scaling_repeats,
    ),
    SectionSpec(
        "1.4", "Robots with sensor noise: the goal-sensor POMDP", build_1_4, lambda s: 5
    ),  # solver, three rules, figures
)
