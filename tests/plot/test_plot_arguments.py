"""Every figure function refuses bad arguments with a message naming them (src/mdpkit/plot/)."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest
from matplotlib.figure import Figure

import mdpkit
from mdpkit import MDPKitError, plot, worlds
from mdpkit.plot.grid import grid_axes, single_axes
from mdpkit.pomdp import simulate_episode


@cache
def _world() -> mdpkit.MDP:
    return worlds.lab("deterministic")


@cache
def _solution() -> mdpkit.Solution:
    return mdpkit.policy_iteration(_world())


@cache
def _trace():
    pomdp = worlds.lab_pomdp()
    return pomdp, simulate_episode(pomdp, mdpkit.qmdp_policy(pomdp), horizon=3, rng=0)


def _zeros() -> np.ndarray:
    return np.zeros(16)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: plot.policy({}, _solution().policy), r"mdp must be an mdpkit\.MDP, got dict"),
        (lambda: plot.policy_text("1", _solution().policy), r"mdp must be an mdpkit\.MDP, got str"),
        (lambda: plot.values(None, _zeros()), r"mdp must be an mdpkit\.MDP, got NoneType"),
        (lambda: plot.values_text(1j, _zeros()), r"mdp must be an mdpkit\.MDP, got complex"),
        (lambda: plot.values(_world(), _zeros(), vmin="0"), r"vmin must be a real number, got '0'"),
        (
            lambda: plot.values(_world(), _zeros(), vmax=np.nan),
            r"vmax must be a finite number, got nan",
        ),
        (
            lambda: plot.values(_world(), np.r_[np.nan, np.zeros(15)]),
            r"V\[0\] is nan, expected a finite number",
        ),
        (lambda: plot.values(_world(), _zeros(), cmap="nope"), r"cmap must be one of .*'nope'"),
        (
            lambda: plot.values(_world(), _zeros(), annotate="yes"),
            r"annotate must be True or False, got 'yes'",
        ),
        (lambda: plot.values(_world(), _zeros(), fmt="{:d}"), r"fmt '\{:d\}' cannot format"),
        (lambda: plot.values_text(_world(), _zeros(), fmt=3), r"fmt must be a format string"),
        (lambda: plot.values_text(_world(), np.zeros(3)), r"V must have shape \(16,\), got \(3,\)"),
        (
            lambda: plot.policy(_world(), _solution().policy, ax="1"),
            r"ax must be a matplotlib Axes or a sequence of them, got str",
        ),
        (
            lambda: plot.policy_differences(
                _world(), _solution().policy, _solution().policy, _solution().Q, tol="1e-9"
            ),
            r"tol must be a real number, got '1e-9'",
        ),
        (
            lambda: plot.policy_differences(
                _world(), _solution().policy, _solution().policy, np.full((16, 5), np.inf)
            ),
            r"Q_star\[0, 0\] is inf, expected a finite number",
        ),
        (
            lambda: plot.irl_comparison(_world(), _zeros(), tol=-1.0),
            r"tol must be a finite number >= 0, got -1\.0",
        ),
        (lambda: plot.irl_comparison([], _zeros()), r"mdp must be an mdpkit\.MDP, got list"),
        (
            lambda: plot.irl_comparison(_world(), np.r_[np.inf, np.zeros(15)]),
            r"r\[0\] is inf, expected a finite number",
        ),
        (
            lambda: plot.reward_per_action(_world(), _world().r, panel_size=0),
            r"panel_size must be a finite number > 0, got 0",
        ),
        (lambda: plot.save({}, "out.png"), r"fig must be a matplotlib Figure, got dict"),
        (
            lambda: plot.save(Figure(), "out.png", dpi=96.0),
            r"dpi must be an integer >= 1, got 96\.0",
        ),
        (lambda: plot.save(Figure(), None), r"path must be a file path .*got NoneType"),
        (
            lambda: plot.belief_episode(_world(), _trace()[1]),
            r"pomdp must be an mdpkit\.POMDP, got MDP",
        ),
        (
            lambda: plot.belief_episode(_trace()[0], {"beliefs": []}),
            r"trace must be an EpisodeTrace .*got dict",
        ),
        (
            lambda: plot.belief_episode(*_trace(), max_panels=0),
            r"max_panels must be an integer >= 1, got 0",
        ),
        (
            lambda: plot.belief_episode(*_trace(), columns=2.0),
            r"columns must be an integer >= 1, got 2\.0",
        ),
        (
            lambda: plot.belief_episode(*_trace(), steps=[0, 9]),
            r"steps\[1\] must be an integer in 0\.\.3, got 9",
        ),
        (
            lambda: plot.belief_episode(*_trace(), steps=3),
            r"steps must be a sequence of int steps, got int",
        ),
        (lambda: plot.error_bar_curves([1, 2], "1"), r"series must be a mapping .*got str"),
        (
            lambda: plot.error_bar_curves([1, np.nan], {"a": np.ones((2, 2))}),
            r"x\[1\] is nan, expected a finite number",
        ),
        (
            lambda: plot.error_bar_curves(1j, {"a": np.ones((2, 2))}),
            r"x must be a real numeric array, got dtype complex128",
        ),
        (
            lambda: plot.error_bar_curves([1, 2], {"a": np.ones((2, 2))}, logy=1),
            r"logy must be True or False, got 1",
        ),
        (
            lambda: plot.error_bar_curves([1, 2], {"a": [[1.0, None]]}),
            r"series\['a'\] must be a real numeric array",
        ),
        (lambda: plot.learning_curve(None), r"must be an Estimate or a History"),
        (
            lambda: plot.scaling_curve({}),
            r"result must be a ScalingResult from mdpkit\.scaling\.scaling_study, got dict",
        ),
        (lambda: single_axes([1]), r"ax must be a matplotlib Axes, got list"),
        (lambda: grid_axes(0), r"n_panels must be an integer >= 1, got 0"),
    ],
)
def test_bad_arguments_raise_a_message_naming_them(call, match, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(MDPKitError, match=match):
        call()


def test_valid_calls_still_draw_into_subfigures():
    """Axes of a subfigure are accepted; the functions return the top-level figure."""
    fig = Figure()
    sub = fig.subfigures(1, 2)
    ax = sub[0].subplots()
    out = plot.error_bar_curves([1.0, 2.0], {"a": np.ones((3, 2))}, ax=ax)
    assert out is fig
    assert plot.policy(_world(), _solution().policy, ax=sub[1].subplots()) is fig
