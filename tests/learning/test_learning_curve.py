"""The learning-curve plot (src/mdpkit/plot/learning.py), under the Agg backend."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.figure import Figure

from mdpkit import ValidationError, plot, q_learning, rtdp, td0, worlds


def test_one_curve_per_result_log_log(h, tmp_path):
    mdp, sol = h.solved("stochastic")
    q = q_learning(mdp, n_steps=50_000, rng=0, reference=sol.Q)
    r = rtdp(mdp, n_steps=50_000, rng=0, reference=sol.Q)
    fig = plot.learning_curve({"Q-learning": q, "RTDP": r.history}, title="two")
    assert isinstance(fig, Figure)
    ax = fig.axes[0]
    assert ax.get_xscale() == "log" and ax.get_yscale() == "log"
    assert [line.get_label() for line in ax.get_lines()] == ["Q-learning", "RTDP"]
    np.testing.assert_array_equal(ax.get_lines()[0].get_xdata(), q.history.steps)
    np.testing.assert_array_equal(ax.get_lines()[1].get_ydata(), r.history.error)
    assert ax.get_title() == "two"
    out = plot.save(fig, tmp_path / "curve.png")
    assert out.read_bytes()[:4] == b"\x89PNG"


def test_draws_into_given_axes_and_handles_zero_error(h):
    mdp, sol = h.solved("deterministic")
    est = rtdp(mdp, n_steps=200_000, rng=0, reference=sol.Q)
    fig = Figure()
    ax = fig.add_subplot()
    assert plot.learning_curve(est, ax) is fig
    assert ax.get_title() == "Learning curve: RTDP"
    exact = td0(
        mdp,
        sol.policy,
        n_steps=1000,
        rng=0,
        reference=np.zeros(16),
        V0=np.zeros(16),
        step_size=None,
    )
    plot.learning_curve(exact)


def test_results_without_errors_are_refused():
    est = td0(worlds.lab("deterministic"), np.zeros(16, dtype=int), n_steps=100, rng=0)
    with pytest.raises(ValidationError, match="has no error curve: pass reference="):
        plot.learning_curve(est)
    with pytest.raises(ValidationError, match="must be an Estimate or a History"):
        plot.learning_curve([1, 2])
    with pytest.raises(ValidationError, match="empty mapping"):
        plot.learning_curve({})
