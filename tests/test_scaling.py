"""The scaling study of assignment 1.3 (f) and its plot (src/mdpkit/scaling.py, plot/scaling.py)."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.figure import Figure

from mdpkit import MDPKitError, Progress, plot, value_iteration, worlds
from mdpkit.planning.solve import METHODS
from mdpkit.scaling import ScalingResult, ScalingRow, planners, scaling_study


@pytest.fixture(scope="module")
def study() -> ScalingResult:
    return scaling_study(worlds.lab("deterministic"), max_goals=4, repeats=3, rng=7)


def test_one_row_per_length_with_the_task_sizes(study):
    base = worlds.lab("deterministic")
    assert study.lengths.tolist() == [1, 2, 3, 4]
    assert study.n_states.tolist() == [16, 32, 48, 64]
    assert [row.nnz for row in study.rows] == [L * base.nnz for L in (1, 2, 3, 4)]
    assert (study.method, study.repeats, study.base_states) == ("value_iteration", 3, 16)
    for row in study.rows:
        assert len(row.goals) == len(row.iterations) == len(row.seconds) == 3
        assert len(row.build_seconds) == 3
        assert all(len(g) == row.length for g in row.goals)
        assert all(0 <= x < 16 for g in row.goals for x in g)
        assert all(it >= 1 for it in row.iterations)
        assert all(s > 0 for s in row.seconds + row.build_seconds)


def test_recorded_iterations_are_those_of_the_task():
    base = worlds.lab("deterministic")
    result = scaling_study(base, max_goals=3, repeats=2, rng=7)
    for row in result.rows:
        for g, it in zip(row.goals, row.iterations, strict=True):
            assert value_iteration(worlds.sequential(base, list(g))).iterations == it


def test_same_seed_same_goals_and_generator_accepted():
    base = worlds.lab("stochastic")
    a = scaling_study(base, max_goals=3, repeats=2, rng=5)
    b = scaling_study(base, max_goals=3, repeats=2, rng=np.random.default_rng(5))
    c = scaling_study(base, max_goals=3, repeats=2, rng=6)
    goals = [row.goals for row in a.rows]
    assert goals == [row.goals for row in b.rows]
    assert goals != [row.goals for row in c.rows]
    assert [row.iterations for row in a.rows] == [row.iterations for row in b.rows]


def test_goals_cover_the_states_uniformly():
    result = scaling_study(worlds.grid(["..."], 1.0, 0.0, 0.0), max_goals=1, repeats=60, rng=0)
    counts = np.bincount([g[0] for g in result.rows[0].goals], minlength=3)
    assert counts.min() > 10


def test_policy_iteration_and_callback():
    calls = []
    result = scaling_study(
        worlds.lab("hard_obstacle"),
        max_goals=3,
        repeats=2,
        method="pi",
        callback=calls.append,
    )
    assert result.method == "policy_iteration"
    assert result.n_states.tolist() == [15, 30, 45]
    assert all(isinstance(info, Progress) and info.method == "scaling_study" for info in calls)
    assert [(info.iteration, info.total) for info in calls] == [(k, 6) for k in range(1, 7)]
    assert [info.value.shape for info in calls] == [(15 * L,) for L in (1, 2, 3) for _ in "ab"]
    assert [info.policy.shape for info in calls] == [(15 * L,) for L in (1, 2, 3) for _ in "ab"]


def test_callback_returning_true_stops_after_the_current_length():
    result = scaling_study(
        worlds.lab("deterministic"),
        max_goals=5,
        repeats=2,
        callback=lambda info: info.iteration == 3,
    )
    assert result.lengths.tolist() == [1, 2]
    assert len(result.rows[1].goals) == 2


@pytest.mark.parametrize("name", sorted(METHODS))
def test_every_planner_of_the_method_table(name):
    """The study times whatever the dispatcher's table holds."""
    base = worlds.lab("stochastic")
    result = scaling_study(base, max_goals=2, repeats=1, method=name, rng=3)
    exact = METHODS["pi"](worlds.sequential(base, result.rows[1].goals[0]))
    assert result.rows[1].n_states == exact.V.shape[0]
    assert planners()[name] is METHODS[name]


def test_total_seconds_and_table(study):
    assert study.seconds == pytest.approx(sum(sum(row.seconds) for row in study.rows))
    lines = study.table()
    assert len(lines) == 1 + len(study.rows)
    assert [line.split()[:2] for line in lines[1:]] == [
        ["1", "16"],
        ["2", "32"],
        ["3", "48"],
        ["4", "64"],
    ]
    assert (
        scaling_study(
            worlds.lab("hard_obstacle"), max_goals=1, repeats=1, method="policy_iteration"
        ).method
        == "policy_iteration"
    )


def test_medians():
    row = ScalingRow(
        length=2,
        n_states=32,
        nnz=160,
        goals=((0, 1),) * 4,
        iterations=(10, 30, 20, 40),
        seconds=(0.4, 0.1, 0.3, 0.2),
        build_seconds=(1.0, 3.0, 2.0, 9.0),
    )
    assert row.median_iterations == 25.0
    assert row.median_seconds == pytest.approx(0.25)
    assert row.median_build_seconds == pytest.approx(2.5)
    result = ScalingResult(rows=(row,), method="value_iteration", repeats=4, base_states=16)
    np.testing.assert_allclose(result.median_seconds, [0.25])
    np.testing.assert_allclose(result.median_iterations, [25.0])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"max_goals": 0}, r"max_goals must be an integer >= 1, got 0"),
        ({"max_goals": -3}, r"max_goals must be an integer >= 1, got -3"),
        ({"max_goals": 2.5}, r"max_goals must be an integer >= 1, got 2\.5"),
        ({"max_goals": True}, r"max_goals must be an integer >= 1, got True"),
        ({"repeats": 0}, r"repeats must be an integer >= 1, got 0"),
        ({"method": "auto"}, r"method must be one of vi, .*; got 'auto'"),
        ({"method": 3}, r"method must be one of vi, .*; got 3"),
        ({"rng": None}, r"rng must be a numpy\.random\.Generator or an int seed"),
        ({"rng": -1}, r"rng seed must be >= 0, got -1"),
        ({"tol": 0.0}, r"tol must be a finite number > 0, got 0\.0"),
        ({"tol": "1e-3"}, r"tol must be a real number, got '1e-3'"),
        ({"callback": 5}, r"callback must be callable"),
    ],
)
def test_bad_arguments(kwargs, match):
    with pytest.raises(MDPKitError, match=match):
        scaling_study(worlds.lab("deterministic"), **{"max_goals": 2, "repeats": 1, **kwargs})


def test_world_must_be_an_mdp():
    with pytest.raises(MDPKitError, match=r"world must be an mdpkit\.MDP, got str"):
        scaling_study("deterministic")


# ------------------------------------------------------------------ plot
def test_plot_draws_time_and_states(study, tmp_path):
    fig = plot.scaling_curve(study)
    assert isinstance(fig, Figure)
    ax, twin = fig.axes
    assert ax.get_xlabel() == "task length (number of goals)"
    assert twin.get_ylabel() == "states"
    (median,) = ax.get_lines()
    np.testing.assert_allclose(median.get_ydata(), study.median_seconds)
    (states,) = twin.get_lines()
    np.testing.assert_array_equal(states.get_ydata(), [16, 32, 48, 64])
    assert "value iteration" in ax.get_title()
    path = plot.save(fig, tmp_path / "scaling.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plot_into_given_axes_with_title(study):
    fig = Figure()
    ax = fig.add_subplot()
    assert plot.scaling_curve(study, ax, title="mine") is fig
    assert ax.get_title() == "mine"


def test_plot_refuses_other_input():
    with pytest.raises(MDPKitError, match=r"result must be a ScalingResult.*got dict"):
        plot.scaling_curve({"rows": []})
