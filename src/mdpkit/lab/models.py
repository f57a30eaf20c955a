"""Section 1 of the handout, "Models": assignments 1.1 - 1.4."""

from __future__ import annotations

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
)
from mdpkit.model import MDP, POMDP
from mdpkit.planning import Solution, policy_iteration, value_iteration
from mdpkit.plot.grid import grid_axes
from mdpkit.plot.text import policy_text
from mdpkit.pomdp.belief import belief_update
from mdpkit.pomdp.evaluate import evaluate_pomdp_policy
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
    return (f"`{name}`", str(S), str(A), f"({S}, {A}, {S})", str(mdp.nnz), f"{mdp.gamma:g}",
            f"{row_sum_error(mdp):.1e}")


MODEL_HEADER = ("model", "states", "actions", "P shape", "nnz(P)", "γ", "max |row sum − 1|")


def size_numbers(mdp: MDP) -> dict[str, Any]:
    return {"n_states": mdp.n_states, "n_actions": mdp.n_actions, "nnz": mdp.nnz,
            "gamma": mdp.gamma, "max_row_sum_error": row_sum_error(mdp)}


def solution_numbers(sol: Solution) -> dict[str, Any]:
    return {"policy": sol.policy, "V": sol.V, "iterations": sol.iterations,
            "solve_seconds": sol.seconds}


def build_1_1(ctx: Context) -> tuple[list[Block], dict[str, Any]]:
    m = ctx.world("deterministic")
    sol = ctx.optimal("deterministic")
    ctx.advance(1)
    S, A = m.n_states, m.n_actions
    step_cost = np.full((S, A), -0.1)
    step_cost[S - 1, NOOP] = 1.0
    choices = {
        "goal_at_4": ("goal at state 4: r[4, NoOp] = 1",
                      worlds.grid(("....", "....", "....", "G..."), 1.0, 0.0, 0.0)),
        "step_cost": ("step cost: r = −0.1 everywhere, r[16, NoOp] = 1",
                      m.with_reward(step_cost)),
    }
    alt: dict[str, Any] = {}
    fig, axes = grid_axes(2)
    rows = []
    for ax, (key, (title, mdp)) in zip(axes, choices.items(), strict=True):
        s = policy_iteration(mdp)
        plot.policy(mdp, s.policy, ax=ax, title=title)
        changed = np.flatnonzero(s.policy != sol.policy)
        alt[key] = {**solution_numbers(s), "changed_states": changed + 1}
        rows.append((title, labels(m, changed), fmt(s.V[0])))
        ctx.advance(1)
    img_alt = ctx.save(fig, "fig-1-1-rewards.png", "Optimal policies for two other rewards",
                       "Two other reward functions and their optimal policies (assignment 1.1 f).")
    img = ctx.save(plot.policy(m, sol.policy, title="deterministic: optimal policy"),
                   "fig-1-1-policy.png", "Optimal policy of the deterministic grid world",
                   "The optimal policy of the deterministic world: NoOp (ring) at the goal, "
                   "moves S and E everywhere else.")
    ctx.advance(1)
    goal_noop = bool(sol.policy[S - 1] == NOOP)
    moves_elsewhere = bool(np.all(sol.policy[: S - 1] != NOOP))
    blocks: list[Block] = [
        Text("The deterministic 4 × 4 grid world of Fig. 1 (`mdpkit.worlds.lab(\"deterministic\")`"
             "): every move succeeds, a move into the border leaves the robot in place, and the "
             "reward `r[16, NoOp] = 1` encodes \"go to state 16 and stop\"."),
        Table(MODEL_HEADER, (model_row("deterministic", m),),
              caption="Model size and the stochastic-matrix check of assignment 1.1 (d).",
              align=("l", "r", "r", "r", "r", "r", "r")),
        Text(f"Every one of the {S * A} rows `P[x, a, :]` sums to 1 (largest deviation "
             f"{row_sum_error(m):.1e})."),
        img,
        Pre(policy_text(m, sol.policy), title=f"Optimal policy {ARROWS}"),
        Text(("As expected, the robot heads for state 16 by a shortest path, takes NoOp there "
              "and never stops anywhere else. " if goal_noop and moves_elsewhere else
              "Unexpectedly, the policy does not stop at the goal alone. ")
             + f"V*(1) = {fmt(sol.V[0])} = 0.95⁶ / (1 − 0.95) = {fmt(0.95 ** 6 / 0.05)}: six "
             "moves, then a reward of 1 at every step."),
        Text("Other reward functions (assignment 1.1 f):"),
        Table(("reward", "states whose action changes", "V*(1)"), tuple(rows),
              align=("l", "l", "r")),
        img_alt,
        Text(_alternatives_text(m, alt)),
    ]
    numbers = {**size_numbers(m), **solution_numbers(sol), "goal_noop": goal_noop,
               "other_rewards": alt}
    return blocks, numbers


def _alternatives_text(m: MDP, alt: dict[str, Any]) -> str:
    moved = alt["goal_at_4"]["changed_states"]
    cost = alt["step_cost"]["changed_states"]
    first = (f"Moving the goal to state 4 changes the action in {len(moved)} states "
             f"({labels(m, np.asarray(moved) - 1)}): the bottom row now leads W, and the robot "
             "stops at state 4; elsewhere S was already a shortest move toward either goal.")
    if len(cost) == 0:
        second = ("The step cost of −0.1 changes no action: with discounting the shortest path "
                  "was already the best, and the cost lowers every value without changing the "
                  "order of the actions.")
    else:
        second = (f"The step cost of −0.1 changes the action in {len(cost)} states "
                  f"({labels(m, np.asarray(cost) - 1)}).")
    return f"{first} {second}"


def tied_states(sol: Solution, tol: float = 1e-9) -> np.ndarray:
    """States (0-based) where more than one action attains ``max_a Q*(x, a)``."""
    best = sol.Q >= sol.Q.max(axis=1, keepdims=True) - tol
    return np.flatnonzero(best.sum(axis=1) > 1)


def smallest_gap(sol: Solution, tol: float = 1e-9) -> float:
    """Least gap between the best and the second-best action over states without a tie."""
    top2 = np.sort(sol.Q, axis=1)[:, -2:]
    gap = top2[:, 1] - top2[:, 0]
    gap = gap[gap > tol]
    return float(gap.min()) if gap.size else 0.0


def _noise_text(noise_out: dict[str, Any]) -> str:
    entries = list(noise_out.values())
    v1 = [e["V"][0] for e in entries]
    changed = [k for k, e in noise_out.items() if len(e["changed_states"])]
    lead = (f"Noise lowers the values (V*(1) from {fmt(min(v1))} to {fmt(max(v1))} over these "
            "settings): the goal is reached later on average. ")
    if not changed:
        return lead + ("The arrows do not change: on this open grid the best direction "
                       "toward the goal is the same whatever the noise, and only the margins "
                       "between the actions (and which states are tied) depend on it.")
    return lead + (f"The action changes in some states for {', '.join(changed)}; there the "
                   "noise changes which move is best.")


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
        plot.policy(m, sol.policy, ax=ax, title=name)
        rows.append(model_row(name, m))
        out[name] = {**size_numbers(m), **solution_numbers(sol)}
        texts.append(Pre(policy_text(m, sol.policy), title=f"{name} {ARROWS}"))
        ctx.advance(1)
    img = ctx.save(fig, "fig-1-2-worlds.png", "Optimal policies of the three noisy worlds",
                   "Optimal policies of the noisy worlds: no obstacle, a solid obstacle (black) "
                   "and a puddle (red).")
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
        plot.policy(m, sol.policy, ax=ax, title=f"success {noise[0]:g}, fail {noise[1]:g}, "
                                                 f"slip {noise[2]:g}")
        changed = np.flatnonzero(sol.policy != base.policy)
        tied = tied_states(sol)
        noise_out[key] = {"success": noise[0], "fail": noise[1], "slip": noise[2],
                          **solution_numbers(sol), "changed_states": changed + 1,
                          "tied_states": tied + 1, "smallest_gap": smallest_gap(sol),
                          "max_row_sum_error": row_sum_error(m)}
        noise_rows.append((f"{noise[0]:g} / {noise[1]:g} / {noise[2]:g}", fmt(sol.V[0]),
                           fmt(sol.V[m.n_states - 1]), labels(m, tied),
                           fmt(smallest_gap(sol), 3), labels(m, changed)))
        ctx.advance(1)
    img2 = ctx.save(fig2, "fig-1-2-noise.png", "Optimal policies for three noise settings",
                    "The stochastic world under three noise settings (assignment 1.2 f).")
    blocks: list[Block] = [
        Text("Each move succeeds with probability 0.65, fails (the robot stays) with 0.15, and "
             "with 0.20 puts the robot in a uniformly chosen free neighbouring cell. The "
             "obstacle world has 15 states (state 10 is solid); the puddle world penalises "
             "every action in state 10 by −1."),
        Table(MODEL_HEADER, tuple(rows), caption="The noisy worlds and their row-sum checks "
              "(assignment 1.2 d, h, k).", align=("l", "r", "r", "r", "r", "r", "r")),
        img,
        *texts,
        Text("The policies go to the goal and stop there. With the obstacle, the robot goes "
             "around the black cell. In the puddle world no chosen move heads into the puddle "
             f"(states whose intended move enters state 10: {labels(soft, into)}); the paths "
             "go around it."),
        Text("Other transition probabilities (assignment 1.2 f), as success / fail / slip:"),
        Table(("success / fail / slip", "V*(1)", "V*(16)", "states with tied best actions",
               "smallest gap", "states whose action changes"),
              tuple(noise_rows), align=("l", "r", "r", "l", "r", "l"),
              caption="Smallest gap: the least difference, over the states without a tie, "
                      "between the best and the second-best action value."),
        img2,
        Text(_noise_text(noise_out)),
    ]
    return blocks, {"worlds": out, "noise": noise_out}


def build_1_3(ctx: Context) -> tuple[list[Block], dict[str, Any]]:
    base = ctx.world("deterministic")
    task = worlds.sequential(base, [9, 15])
    sol = value_iteration(task)
    ctx.advance(1)
    img = ctx.save(plot.policy(task, sol.policy), "fig-1-3-task.png",
                   "Policy of the task visit 10 then 16, two stages side by side",
                   "Task [10, 16]: left, the stage before state 10 is visited; right, after.")
    st = ctx.settings
    result = scaling_study(base, max_goals=st.scaling_goals, repeats=st.scaling_repeats,
                           rng=ctx.rng("1.3", "scaling"),
                           callback=lambda length, rep, s: ctx.advance(1))
    fig = plot.scaling_curve(result)
    fig.axes[0].xaxis.set_major_locator(MaxNLocator(integer=True))
    img2 = ctx.save(fig, "fig-1-3-scaling.png",
                    "Solve time and number of states against task length",
                    "Assignment 1.3 (f): value-iteration time (left axis) and states (right "
                    "axis) against the number of goals.")
    shown = sorted({1, 2, 3, st.scaling_goals // 2, st.scaling_goals} - {0})
    table_rows = tuple(
        (str(row.length), str(row.n_states), str(row.nnz), f"{row.median_iterations:g}",
         f"{row.median_seconds * 1e3:.2f}")
        for row in result.rows if row.length in shown
    )
    S = base.n_states
    blocks: list[Block] = [
        Text("\"Visit state 10, then go to 16 and stop\" cannot be written as a reward on the "
             "16 cells: the reward of state 16 would have to depend on the past. Augmenting "
             "the state with the number of goals reached so far makes it Markov again: state "
             "`i * 16 + x` is cell x in stage i (`mdpkit.worlds.sequential(world, [9, 15])`, "
             "0-based goals)."),
        Table(MODEL_HEADER, (model_row("[10, 16]", task),), align=("l",) + ("r",) * 6),
        Pre(sol.summary(), title="value iteration"),
        img,
        Pre(policy_text(task, sol.policy), title=f"Both stages {ARROWS}"),
        Text(_task_text(sol.V[0], ctx.optimal("deterministic").V[0])),
        Text(f"Scaling (assignment 1.3 f): tasks of 1 to {st.scaling_goals} random goals, "
             f"{st.scaling_repeats} goal sequences per length, solved by value iteration. A "
             f"task of L goals has 16·L states and 16·L·5 state-action pairs, so each sweep "
             f"costs O(L). {_scaling_text(result)}"),
        Table(("goals", "states", "nnz(P)", "iterations (median)", "solve ms (median)"),
              table_rows, align=("r",) * 5),
        img2,
    ]
    numbers = {
        "task": {"goals": [10, 16], **size_numbers(task), **solution_numbers(sol),
                 "V_start": float(sol.V[0])},
        "scaling": {
            "method": result.method, "repeats": result.repeats, "base_states": S,
            "lengths": result.lengths, "n_states": result.n_states,
            "nnz": [row.nnz for row in result.rows],
            "median_iterations": result.median_iterations,
            "goals": [[[g + 1 for g in seq] for seq in row.goals] for row in result.rows],
            "median_seconds": result.median_seconds,
        },
    }
    return blocks, numbers


def _task_text(v_task: float, v_direct: float) -> str:
    text = ("Before state 10 is visited (left) every arrow leads to 10, and at 10 itself the "
            "robot stays (staying there counts as the visit); afterwards (right) every arrow "
            f"leads to 16, where the robot stops. V*(1, stage 1) = {fmt(v_task)}")
    if abs(v_task - v_direct) <= 1e-6:
        return text + (", the same as for going straight to 16: state 10 lies on a shortest "
                       "path from state 1, so the detour costs nothing from there.")
    return text + f", against {fmt(v_direct)} for going straight to 16: the detour costs."


def _scaling_text(result: Any) -> str:
    t = result.median_seconds
    its = set(result.median_iterations.tolist())
    same = (f"Every task needs the same {int(its.pop())} sweeps (the stopping rule depends on "
            "γ, not on the size), so " if len(its) == 1 else "")
    return (f"{same}the time follows the cost of a sweep: the median solve time goes from "
            f"{t[0] * 1e3:.2f} ms for one goal to {t[-1] * 1e3:.2f} ms for "
            f"{int(result.lengths[-1])} goals ({int(result.n_states[-1])} states); for the "
            "smallest tasks the fixed cost of each sweep dominates.")


def _belief_episode(
    ctx: Context, pomdp: POMDP, rule: Any, steps: int
) -> list[tuple[int, Any, int]]:
    """One MLS episode from state 1: ``(hidden state, belief, action)`` at each step."""
    gen = ctx.rng("1.4", "episode")
    mdp = pomdp.mdp
    x, b = 0, np.array(pomdp.start)
    out = []
    for _ in range(steps):
        a = int(rule(b))
        out.append((x, b, a))
        y, _ = mdp.step(x, a, gen)
        z = int(gen.choice(pomdp.n_observations, p=pomdp.O[y, a]))
        b = belief_update(pomdp, b, a, z)
        x = y
    return out


def _stats_numbers(stats: Any) -> dict[str, Any]:
    return {"mean": stats.mean, "std": stats.std, "success_rate": stats.success_rate}


def _pomdp_text(below: bool, mls: dict[str, Any], same: bool) -> str:
    text = (f"MLS comes out {'below' if below else 'not below'} the fully observed policy, "
            "as in the handout (there 5.075 ± 1.514 against 5.793 ± 1.170, with episode "
            f"settings it does not give): it loses {fmt(mls['gap_to_mdp'], 3)} ± "
            f"{fmt(mls['gap_standard_error'], 2)} per episode, the price of not knowing where "
            "the robot is. The sensor says nothing until the goal is reached, so the belief "
            "only drifts toward the bottom-right corner as the robot moves without seeing the "
            "goal (the belief panels below).")
    if same:
        text += (" In this simple world MLS, QMDP and the point-based policy take the same "
                 "actions in every episode: their returns are identical, episode by episode.")
    return text


def build_1_4(ctx: Context) -> tuple[list[Block], dict[str, Any]]:
    st = ctx.settings
    pomdp = lab_pomdp()
    mdp = pomdp.mdp
    sol = solve_pomdp(pomdp, rtol=st.pomdp_rtol, rng=ctx.rng("1.4", "solver"))
    ctx.advance(1)
    rules = {"mls": ("MLS (most likely state)", mls_policy(pomdp)),
             "qmdp": ("QMDP", qmdp_policy(pomdp)),
             "pbvi": ("point-based solution (PBVI)", sol.rule)}
    evals = {}
    for key, (_, rule) in rules.items():
        evals[key] = evaluate_pomdp_policy(pomdp, rule, n_episodes=st.pomdp_episodes,
                                           horizon=st.pomdp_horizon, rng=ctx.rng("1.4", "runs"))
        ctx.advance(1)
    full = evals["mls"].mdp

    def row(name: str, stats: Any) -> tuple[str, ...]:
        rate = "n/a" if stats.success_rate is None else f"{100 * stats.success_rate:.1f} %"
        return (name, f"{stats.mean:.3f} ± {stats.std:.3f}", rate)

    rows = [row("MDP optimal policy, full observation", full)]
    numbers: dict[str, Any] = {"episodes": st.pomdp_episodes, "horizon": st.pomdp_horizon,
                               "rules": {"mdp": _stats_numbers(full)}}
    diffs = []
    for key, (name, _) in rules.items():
        stats = evals[key].rule
        rows.append(row(name, stats))
        d = full.returns - stats.returns
        se = float(d.std(ddof=1) / np.sqrt(d.size))
        numbers["rules"][key] = {**_stats_numbers(stats), "gap_to_mdp": float(d.mean()),
                                 "gap_standard_error": se}
        diffs.append((name, float(d.mean()), se))
    V_full = float(pomdp.start @ value_iteration(mdp).V)
    numbers["bounds"] = {"pbvi_lower": sol.value, "pbvi_upper": sol.upper, "qmdp": sol.qmdp,
                         "fib": sol.fib, "full_observation": V_full, "converged": sol.converged,
                         "vectors": int(sol.alphas.shape[0]),
                         "beliefs": int(sol.beliefs.shape[0]), "solve_seconds": sol.seconds}

    fig = Figure(figsize=(6.4, 4.0), layout="constrained")
    ax = fig.add_subplot()
    bins = np.linspace(min(full.returns.min(), *(e.rule.returns.min() for e in evals.values())),
                       max(full.returns.max(), *(e.rule.returns.max() for e in evals.values())),
                       31).tolist()
    ax.hist(full.returns, bins=bins, alpha=0.55, label="MDP policy, full observation",
            color="#1f3b73")
    ax.hist(evals["mls"].rule.returns, bins=bins, alpha=0.55, label="MLS", color="#c0602a")
    ax.set_xlabel(f"discounted return over {st.pomdp_horizon} steps")
    ax.set_ylabel("episodes")
    ax.set_title(f"Goal-sensor POMDP: {st.pomdp_episodes} episodes each", fontsize=10)
    ax.legend(fontsize=9)
    img = ctx.save(fig, "fig-1-4-returns.png", "Histogram of discounted returns, MLS and MDP",
                   "Discounted returns of the MLS rule and of the fully observed optimal policy "
                   "on the same start states and transition noise.")
    episode = _belief_episode(ctx, pomdp, rules["mls"][1], 6)
    fig2, axes = grid_axes(len(episode), panel_size=2.6)
    for t, (ax2, (x, b, a)) in enumerate(zip(axes, episode, strict=True)):
        plot.values(mdp, b, ax=ax2, vmin=0.0, vmax=float(max(e[1].max() for e in episode)),
                    fmt="{:.2f}", colorbar=False,
                    title=f"t = {t}: robot at {mdp.state_labels[x]}, {mdp.action_labels[a]}")
    img2 = ctx.save(fig2, "fig-1-4-belief.png", "Belief over six steps of one MLS episode",
                    "Belief tracking (eq. 1) in one MLS episode started in state 1: the belief "
                    "at each step, the true state and the action MLS takes.")
    ctx.advance(1)
    mls = numbers["rules"]["mls"]
    below = mls["mean"] < full.mean
    same = all(np.array_equal(e.rule.returns, evals["mls"].rule.returns) for e in evals.values())
    numbers["same_returns_for_all_rules"] = same
    blocks: list[Block] = [
        Text("The stochastic world seen through a goal sensor (`mdpkit.worlds.lab_pomdp()`): "
             "the observation is `Goal` exactly when the robot is in state 16 and `None` "
             "everywhere else, so the robot must infer its position from its own actions and "
             "the dynamics. The belief is updated by eq. (1) after each action and observation. "
             "MLS acts as the optimal MDP policy would in the most probable state; QMDP picks "
             "the action maximising the expected Q* under the belief; the point-based solver "
             "plans on beliefs directly."),
        Text(f"Each controller runs {st.pomdp_episodes} episodes of {st.pomdp_horizon} steps, "
             "from a start state drawn uniformly among the 15 non-goal states, with the start "
             "belief uniform over them; every controller sees the same start states and "
             "transition noise. Success: the robot reaches state 16."),
        Table(("controller", "discounted return (mean ± std)", "success"), tuple(rows),
              align=("l", "r", "r")),
        Table(("controller", "return below the MDP policy", "standard error"),
              tuple((name, f"{d:.3f}", f"{se:.3f}") for name, d, se in diffs),
              caption="Paired differences over the same episodes."),
        img,
        Text(_pomdp_text(below, mls, same)),
        img2,
        Text(f"Values at the start belief (infinite horizon): the point-based solver brackets "
             f"the optimal POMDP value in [{fmt(sol.value, 5)}, {fmt(sol.upper, 5)}]; the QMDP "
             f"bound is {fmt(sol.qmdp, 5)} and the fully observed MDP gets {fmt(V_full, 5)}. "
             "The simulated returns are lower because they stop after "
             f"{st.pomdp_horizon} steps."),
    ]
    return blocks, numbers


SPECS = (
    SectionSpec("1.1", "Markov decision problems", build_1_1, lambda s: 4),
    SectionSpec("1.2", "Other grid worlds", build_1_2, lambda s: 6),
    SectionSpec("1.3", "Tasks requiring a sequence of steps", build_1_3,
                lambda s: 1 + s.scaling_goals * s.scaling_repeats),
    SectionSpec("1.4", "Robots with sensor noise: the goal-sensor POMDP", build_1_4,
                lambda s: 5),
)
