"""The IRL figure: src/mdpkit/plot/irl.py."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from mdpkit import MDPKitError, lp_irl, ml_irl, plot, sample_demonstrations, worlds
from mdpkit.plot.irl import MISMATCH, TIED, optimal_action_sets


def _frames(ax):
    return [
        p
        for p in ax.patches
        if isinstance(p, Rectangle)
        and not p.get_fill()
        and p.get_edgecolor()[:3] == pytest.approx(_rgb(MISMATCH))
    ]


def _rgb(hex_colour):
    h = hex_colour.lstrip("#")
    return tuple(int(h[i : i + 2], 16) / 255 for i in (0, 2, 4))


def test_soft_obstacle_figure_shows_the_tie_beside_the_puddle(tmp_path, solved):
    mdp, sol = solved["soft_obstacle"]
    r = lp_irl(mdp, sol.policy)
    fig = plot.irl_comparison(mdp, r, title="soft obstacle")
    assert isinstance(fig, Figure)
    grids = [ax for ax in fig.axes if ax.get_title()]
    assert [ax.get_title() for ax in grids] == [
        "true reward (max over actions)",
        "recovered reward",
        "policy under recovered reward",
    ]
    frames = _frames(grids[2])
    assert len(frames) == 1 and frames[0].get_xy() == pytest.approx((2.05, 0.05))  # state 9
    tied = [p for p in grids[2].patches if p.get_facecolor()[:3] == pytest.approx(_rgb(TIED))]
    assert len(tied) == 2  # states 5 and 9 show their second optimal move
    assert "tied actions (2 states)" in grids[2].get_xlabel()
    target = plot.save(fig, tmp_path / "irl.png")
    assert target.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_ml_figure_has_no_mismatch(tmp_path, solved):
    mdp, sol = solved["deterministic"]
    demos = sample_demonstrations(mdp, 3200, 10.0, 0, Q=sol.Q)
    fig = plot.irl_comparison(mdp, ml_irl(mdp, demos, 10.0))
    grids = [ax for ax in fig.axes if ax.get_title()]
    assert grids[1].get_title() == "recovered reward (max over actions)"
    assert _frames(grids[2]) == []
    plot.save(fig, tmp_path / "ml.png")
    assert (tmp_path / "ml.png").stat().st_size > 0


def test_goal_tie_in_the_deterministic_world_is_flagged(solved):
    mdp, sol = solved["deterministic"]
    fig = plot.irl_comparison(mdp, lp_irl(mdp, sol.policy))
    frames = _frames([ax for ax in fig.axes if ax.get_title()][2])
    assert [f.get_xy() for f in frames] == [pytest.approx((3.05, 3.05))]  # the goal, state 16


def test_optimal_action_sets():
    sets = optimal_action_sets(np.array([[1.0, 1.0, 0.0], [0.0, 2.0, 1.0]]))
    np.testing.assert_allclose(sets, [[0.5, 0.5, 0.0], [0.0, 1.0, 0.0]])


def test_bad_input():
    m = worlds.lab("deterministic")
    with pytest.raises(MDPKitError, match=r"r must have shape \(S,\) = \(16,\)"):
        plot.irl_comparison(m, np.zeros(3))
    with pytest.raises(MDPKitError, match=r"r\[0, 0\] is inf, expected a finite number"):
        plot.irl_comparison(m, np.full((16, 5), np.inf))
    with pytest.raises(MDPKitError, match="draws single-stage grid worlds"):
        plot.irl_comparison(m.with_geometry(None), np.zeros(16))
