"""Policy and value figures, text renderings (src/mdpkit/plot/grid.py, text.py)."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.patches import Circle, FancyArrow, Rectangle

import mdpkit
from mdpkit import MDPKitError, plot, worlds
from mdpkit.plot.text import policy_text, values_text
from mdpkit.testing import random_mdp

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_policy_plot_draws_one_arrow_per_move_and_a_ring_for_noop(lab_world, tmp_path):
    name, m = lab_world
    sol = mdpkit.policy_iteration(m)
    fig = plot.policy(m, sol.policy, title=name)
    ax = fig.axes[0]
    arrows = [p for p in ax.patches if isinstance(p, FancyArrow)]
    rings = [p for p in ax.patches if isinstance(p, Circle)]
    assert len(arrows) == int(np.sum(sol.policy < 4)) and len(rings) == int(np.sum(sol.policy == 4))
    cells = [p for p in ax.patches if isinstance(p, Rectangle)]
    colors = [p.get_facecolor()[:3] for p in cells]
    assert len(cells) == 16
    if name == "hard_obstacle":
        assert (0.0667, 0.0667, 0.0667) in [tuple(round(c, 4) for c in col) for col in colors]
    labels = {t.get_text() for t in ax.texts}
    assert {str(i) for i in range(1, m.n_states + 1)} <= labels
    out = plot.save(fig, tmp_path / f"{name}.png")
    assert out.read_bytes()[:8] == PNG_MAGIC and out.stat().st_size > 2000


def test_stochastic_policy_scales_arrows(tmp_path):
    m = worlds.lab("stochastic")
    pol = np.full((16, 5), 0.2)
    fig = plot.policy(m, pol)
    arrows = [p for p in fig.axes[0].patches if isinstance(p, FancyArrow)]
    assert len(arrows) == 16 * 4


def test_values_heat_map(tmp_path):
    m = worlds.lab("soft_obstacle")
    V = mdpkit.value_iteration(m).V
    fig = plot.values(m, V, title="V*")
    assert isinstance(fig, Figure)
    texts = {t.get_text() for t in fig.axes[0].texts}
    assert f"{V[15]:.2f}" in texts
    plot.save(fig, tmp_path / "v.png")
    with pytest.raises(MDPKitError, match=r"V must have shape \(16,\)"):
        plot.values(m, np.zeros(3))


def test_plots_draw_into_given_axes():
    m = worlds.lab("deterministic")
    fig = Figure()
    ax = fig.subplots()
    assert plot.policy(m, np.zeros(16, int), ax=ax) is fig
    with pytest.raises(MDPKitError, match="ax must hold 1 axes"):
        plot.policy(m, np.zeros(16, int), ax=[ax, ax])


def test_multi_stage_geometry_gives_one_panel_per_stage():
    base = worlds.lab("deterministic")
    geo = base.geometry.with_stages(2, ("to goal 10", "to goal 16"), (9, 15))
    two = mdpkit.MDP(_stack(base), np.zeros((32, 5)), 0.95, geometry=geo)
    fig = plot.policy(two, np.zeros(32, int), title="task")
    assert [a.get_title() for a in fig.axes] == ["task: to goal 10", "task: to goal 16"]
    text = policy_text(two, np.zeros(32, int))
    head = text.splitlines()[0]
    assert head.startswith("to goal 10") and "to goal 16" in head
    assert len(text.splitlines()) == 5


def _stack(base):
    """Two independent copies of ``base`` as stages 0 and 1 (state i*S + x)."""
    import scipy.sparse as sp

    S, A = base.n_states, base.n_actions
    P = base.P.toarray()
    big = np.zeros((2 * S * A, 2 * S))
    for i in range(2):
        big[i * S * A : (i + 1) * S * A, i * S : (i + 1) * S] = P
    return sp.csr_array(big)


def test_plot_needs_grid_geometry():
    with pytest.raises(MDPKitError, match="no grid geometry"):
        plot.policy(random_mdp(4, 2, 2, 0), np.zeros(4, int))


def test_save_is_atomic(tmp_path):
    fig = plot.policy(worlds.lab("deterministic"), np.zeros(16, int))
    with pytest.raises(MDPKitError, match="does not exist"):
        plot.save(fig, tmp_path / "missing" / "x.png")
    target = tmp_path / "x.png"
    target.write_bytes(b"old")

    class Boom(Exception):
        pass

    def broken(*args, **kwargs):
        raise Boom

    fig.savefig = broken
    with pytest.raises(Boom):
        plot.save(fig, target)
    assert target.read_bytes() == b"old" and sorted(p.name for p in tmp_path.iterdir()) == ["x.png"]


def test_text_renderings():
    m = worlds.lab("hard_obstacle")
    pol = mdpkit.policy_iteration(m).policy
    lines = policy_text(m, pol).splitlines()
    assert len(lines) == 4 and lines[1].split()[2] == "#" and lines[3].split()[3] == "○"
    vt = values_text(m, np.arange(15.0), "{:.1f}")
    assert vt.splitlines()[1].split() == ["1.0", "5.0", "####", "12.0"]
    no_geo = random_mdp(3, 2, 2, 1)
    assert len(policy_text(no_geo, [0, 1, 0]).splitlines()) == 3


def test_saved_files_get_the_usual_permissions(tmp_path):
    import os

    mask = os.umask(0o022)
    try:
        out = plot.save(
            plot.policy(worlds.lab("deterministic"), np.zeros(16, int)), tmp_path / "p.png"
        )
    finally:
        os.umask(mask)
    assert out.stat().st_mode & 0o777 == 0o644


def test_policy_differences_frames_ties_and_mistakes():
    from mdpkit.plot.grid import TIED_FRAME, WRONG

    m = worlds.lab("hard_obstacle")
    sol = mdpkit.policy_iteration(m)
    pol = sol.policy.copy()
    # state 5 (index 4) has a near-tie; state 1 (index 0): N bumps the wall, not optimal
    pol[0] = 0
    tied = np.flatnonzero((sol.Q >= sol.V[:, None] - 1e-9).sum(axis=1) > 1)
    fig = plot.policy_differences(m, pol, sol.policy, sol.Q)
    ax = fig.axes[0]
    frames = [p for p in ax.patches if isinstance(p, Rectangle) and not p.get_fill()]
    wrong = [p for p in frames if p.get_edgecolor()[:3] == matplotlib_rgb(WRONG)]
    blue = [p for p in frames if p.get_edgecolor()[:3] == matplotlib_rgb(TIED_FRAME)]
    assert len(wrong) == 1 and not blue and tied.size == 0
    assert wrong[0].get_xy() == (0.05, 0.05)
    assert ax.get_xlabel() == "not optimal: 1 · other tied optimal action: 0"


def test_policy_differences_marks_a_tied_alternative():
    m = worlds.lab("deterministic")
    sol = mdpkit.policy_iteration(m)
    pol = sol.policy.copy()
    pol[0] = 2  # E instead of S at state 1: both shortest paths
    fig = plot.policy_differences(m, pol, sol.policy, sol.Q)
    frames = [p for p in fig.axes[0].patches if isinstance(p, Rectangle) and not p.get_fill()]
    assert len(frames) == 1 and frames[0].get_linestyle() == "--"
    with pytest.raises(MDPKitError, match="Q_star must have shape"):
        plot.policy_differences(m, pol, sol.policy, sol.Q[:, :4])


def matplotlib_rgb(color: str) -> tuple[float, float, float]:
    from matplotlib.colors import to_rgb

    return to_rgb(color)
