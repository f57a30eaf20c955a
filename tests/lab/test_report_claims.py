"""What the lab report says agrees with its own numbers (issue 21, the second reading).

Most tests read the quick run (the session fixture ``quick_run`` of tests/lab/conftest.py)
and recompute each claim independently from ``results.json`` and the models.
"""

from __future__ import annotations

import re
from typing import Any

import numpy as np

from mdpkit import worlds
from mdpkit.lab.irl import shaping_fit
from mdpkit.lab.learning import return_variance
from mdpkit.lab.models import column_sensor_pomdp
from mdpkit.planning import evaluate_policy, policy_iteration, value_iteration
from mdpkit.planning._backend import backend_name
from mdpkit.planning.kernels import optimal_actions
from mdpkit.plot import policy as plot_policy
from mdpkit.pomdp.rules import mls_policy, qmdp_policy

WORLDS = ("deterministic", "stochastic", "hard_obstacle", "soft_obstacle")


def numbers(run: Any, section: str) -> dict[str, Any]:
    return run.results["sections"][section]["numbers"]


def section_md(run: Any, sid: str) -> str:
    md = (run.out / "report.md").read_text(encoding="utf-8")
    start = md.index(f"\n## {sid} ")
    end = md.find("\n## ", start + 1)
    return md[start : end if end > 0 else len(md)]


def paragraphs(text: str) -> list[str]:
    """The prose paragraphs of a Markdown section (no tables, code, images or headings)."""
    out, in_code = [], False
    lines = [*text.splitlines(), ""]
    for line, after in zip(lines, lines[1:], strict=False):
        if line.startswith("```"):
            in_code = not in_code
            continue
        title = after.startswith("```") or (after == "" and line.endswith(":"))
        if in_code or title or not line.strip() or line[0] in "|!#*`" or line.startswith("- "):
            continue
        out.append(line)
    return out


def sentences_start_with_a_capital(text: str) -> list[str]:
    """The sentences of ``text`` that start with a lower-case letter."""
    bad = []
    for s in re.split(r"(?<=[.!?])\s+(?=\S)", text):
        s = s.lstrip("*( ")
        if s and s[0].isalpha() and s[0].islower():
            bad.append(s[:60])
    return bad


def test_printout_is_timed_after_compilation_and_agrees_with_the_table(quick_run):
    task = numbers(quick_run, "1.3")["task"]
    scal = numbers(quick_run, "1.3")["scaling"]
    assert task["printout_solves"] >= 100
    two = scal["lengths"].index(2)
    per_sweep = task["printout_sweep_seconds"]
    table = scal["median_sweep_seconds"][two]
    assert table / 3 <= per_sweep <= 3 * table, (per_sweep, table)
    total, table_total = task["solve_seconds"], scal["median_seconds"][two]
    assert table_total / 3 <= total <= 3 * table_total, (total, table_total)
    md = section_md(quick_run, "1.3")
    assert f"Total running time: {total:.4f} seconds." in md
    n = worlds.sequential(worlds.lab("deterministic"), [9, 15]).n_states
    assert "leaves out any one-time cost" in md and f"runs the {backend_name(n)} kernels" in md


def test_every_printout_shows_the_time_of_its_table(quick_run):
    vi = numbers(quick_run, "2.2")["worlds"]["stochastic"]
    md = section_md(quick_run, "2.2")
    assert f"Total running time: {vi['seconds']:.4f} seconds." in md
    assert f"Total iterations: {vi['iterations']}." in md
    n = worlds.lab("stochastic").n_states
    assert "numpy/scipy call" not in md and f"{backend_name(n)} sweep kernel" in md


def test_printout_names_its_stopping_rule_and_its_count_agrees(quick_run):
    task = numbers(quick_run, "1.3")["task"]
    md = section_md(quick_run, "1.3")
    assert task["stopping"] == "span"
    assert "value iteration, span stopping rule" in md
    model = worlds.sequential(worlds.lab("deterministic"), [9, 15])
    span = value_iteration(model, stopping="span").iterations
    sup = value_iteration(model, stopping="supnorm").iterations
    assert task["iterations"] == span and task["supnorm_iterations"] == sup
    assert f"Total iterations: {span}." in md
    assert f"takes {span} sweeps here" in md and f"takes {sup} sweeps on the same task" in md


def test_scaling_prose_is_computed_from_the_results(quick_run):
    s = numbers(quick_run, "1.3")["scaling"]
    md = section_md(quick_run, "1.3")
    nnz = s["nnz"][-1] / s["nnz"][0]
    sweeps = s["median_iterations"][-1] / s["median_iterations"][0]
    per = s["median_sweep_seconds"][-1] / s["median_sweep_seconds"][0]
    total = s["median_seconds"][-1] / s["median_seconds"][0]
    for factor in (nnz, sweeps, per, total):
        assert f"×{factor:.3g}" in md, factor
    assert "the time follows the cost of a sweep" not in md
    lead = "from the number of sweeps" if sweeps >= per else "from the time per sweep"
    assert f"Most of the growth comes {lead}." in md
    # the sweeps of the span rule are the farthest state's moves plus one, in every task
    assert s["sweeps_are_moves_plus_one"] == s["tasks"] == len(s["moves_to_finish"])
    assert "V*(1, stage 0)" in md and "stage 1)" not in md
    for p in paragraphs(md):
        assert not sentences_start_with_a_capital(p), p


def test_puddle_row_and_the_shaped_comparison_in_4_2(quick_run):
    e = numbers(quick_run, "4.2")["worlds"]["soft_obstacle"]
    md = section_md(quick_run, "4.2")
    row = next(line for line in md.splitlines() if "| 10 (puddle) |" in line)
    cells = [c.strip() for c in row.strip("|").split("|")]
    shown = [float(c.replace("−", "-")) for c in cells[2:7]]
    assert np.allclose(shown, e["puddle_r_ml"], rtol=1e-2, atol=1e-3)
    assert "-1 for every action" in row
    assert max(e["puddle_r_ml"]) > 0 > max(e["puddle_true_r"])  # the sign flip explained
    for w in WORLDS:
        fit = numbers(quick_run, "4.2")["worlds"][w]["shaping"]
        assert (
            fit["max_residual_well_sampled"] < 0.05 < 0.9 < fit["max_raw_difference_well_sampled"]
        )
    shaped = np.asarray(e["shaping"]["shaped"])[e["puddle_state"] - 1]
    best = int(np.argmax(e["puddle_counts"]))
    assert abs(shaped[best] - e["puddle_r_ml"][best]) < 0.02
    assert "shaped r*(10, a) + shaping" in md


def test_shaping_fit_recovers_an_exactly_shaped_reward():
    m = worlds.lab("stochastic")
    gen = np.random.default_rng(3)
    c = gen.normal(size=m.n_states)
    P = m.dense_P()
    r_ml = m.r + c[:, None] - m.gamma * P @ c
    fit = shaping_fit(m, r_ml, np.full(m.r.shape, 50.0))
    assert fit["max_residual_well_sampled"] < 1e-9
    assert fit["weighted_rms_residual"] < 1e-9
    # a reward that is no shaping of r* leaves a residual
    off = shaping_fit(m, r_ml + gen.normal(scale=0.1, size=m.r.shape), np.full(m.r.shape, 50.0))
    assert off["max_residual_well_sampled"] > 1e-3


def test_no_tie_is_presented_as_a_preference(quick_run):
    v = numbers(quick_run, "1.4")["variant"]["qmdp_against_mls"]
    rule = qmdp_policy(column_sensor_pomdp())
    md = section_md(quick_run, "1.4")
    assert "a move that is safe in either row" not in md
    strict = v["strict_step"]
    q = np.asarray(strict["belief"]) @ rule.alphas.T
    best = optimal_actions(q[None, :])[0]
    assert best[strict["qmdp"]] and not best[strict["mls"]]
    assert f"t = {strict['t']} of the MLS episode" in md
    tie = v["tie_step"]
    if tie is not None:
        q = np.asarray(tie["belief"]) @ rule.alphas.T
        best = optimal_actions(q[None, :])[0]
        assert best[tie["qmdp"]] and best[tie["mls"]]
        assert f"At t = {tie['t']} of its episode" in md and "but that is a tie" in md


def test_corridor_strict_step_is_where_mls_acts_on_the_goal_and_puddle_split():
    pomdp = column_sensor_pomdp()
    mls, qmdp = mls_policy(pomdp), qmdp_policy(pomdp)
    b = np.zeros(pomdp.mdp.n_states)
    b[[8, 9]] = 0.5  # the goal and the puddle below it: one column, one observation
    q = b @ qmdp.alphas.T
    assert mls(b) == 4 and not optimal_actions(q[None, :])[0][4]
    assert qmdp(b) == 0 and q[0] - q[4] > 0.1


def test_which_lambda_is_stated_per_policy(quick_run):
    n = numbers(quick_run, "3.3")
    md = section_md(quick_run, "3.3")
    assert "For the optimal policy:" in md and "For the random policy:" in md
    lambdas = n["lambdas"]
    for w in WORLDS:
        for key, best in (("optimal", n["best_lambda"]), ("random", n["best_lambda_random"])):
            errs = np.asarray(n["worlds"][w][f"{key}_errors"])
            assert best[w] == lambdas[int(np.argmin(errs.mean(axis=0)))]
    rand_zero = sum(n["best_lambda_random"][w] == 0.0 for w in WORLDS)
    opt_zero = sum(n["best_lambda"][w] == 0.0 for w in WORLDS)
    assert f"on {rand_zero} of the 4 worlds for the random policy and on {opt_zero}" in md
    var = n["return_variance"]
    assert var["deterministic"]["optimal"] == [0.0, 0.0]
    assert all(v[1] > v[0] > 0 for w in WORLDS for k, v in var[w].items() if v[0] > 0)


def test_return_variance_agrees_with_simulation():
    m = worlds.lab("stochastic")
    pol = policy_iteration(m).policy
    V = evaluate_policy(m, pol)
    exact = return_variance(m, pol, V, 5)
    gen = np.random.default_rng(0)
    n, x0 = 40_000, 0
    x = np.full(n, x0)
    G = np.zeros(n)
    for k in range(5):
        y, r = m.step(x, pol[x], gen)
        G += m.gamma**k * r
        x = y
    G += m.gamma**5 * V[x]
    assert abs(G.mean() - V[x0]) < 4 * G.std() / np.sqrt(n)
    assert abs(G.var() - exact[5, x0]) < 0.05 * exact[5, x0]


def test_noise_text_says_what_the_tied_states_show(quick_run):
    noise = numbers(quick_run, "1.2")["noise"]
    md = section_md(quick_run, "1.2")
    tied = {tuple(e["tied_states"]) for e in noise.values()}
    assert "only the margins between the actions (and which states are tied)" not in md
    if len(tied) == 1:
        states = ", ".join(map(str, next(iter(tied))))
        assert f"Neither do the tied states: {states} in every setting" in md


def test_lp_irl_extra_rewards_are_forced_by_the_constraints(quick_run):
    e = numbers(quick_run, "4.1")["worlds"]["soft_obstacle"]
    assert e["extra_reward_states"] and all(c < 0 for c in e["extra_reward_objective_coefficients"])
    assert e["margins_broken_without_extra"]
    assert all(m < 0 for _, _, m in e["margins_broken_without_extra"])
    md = section_md(quick_run, "4.1")
    assert "recovered reward is non-zero at states" in md


def test_belief_figure_shows_every_step(quick_run):
    fig = numbers(quick_run, "1.4")["belief_figure"]
    assert fig["steps_shown"] == fig["certain_from"] + 1
    assert f"Every step is shown, from t = 0 to t = {fig['certain_from']}" in section_md(
        quick_run, "1.4"
    )


def test_policy_figure_marks_the_tied_states():
    from matplotlib.patches import Rectangle

    m = worlds.lab("deterministic")
    sol = policy_iteration(m)
    fig = plot_policy(m, sol.policy, Q=sol.Q)
    tied = int(np.count_nonzero(optimal_actions(sol.Q).sum(axis=1) > 1))
    ax = fig.axes[0]
    dashed = [p for p in ax.patches if isinstance(p, Rectangle) and p.get_linestyle() == "--"]
    assert tied == 9 and len(dashed) == tied
    assert ax.get_xlabel().endswith(f"{tied} states")
    plain = plot_policy(m, sol.policy)
    assert not [
        p for p in plain.axes[0].patches if isinstance(p, Rectangle) and p.get_linestyle() == "--"
    ]
