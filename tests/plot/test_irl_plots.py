"""The per-action reward figure (src/mdpkit/plot/irl.py)."""

from __future__ import annotations

import numpy as np
import pytest

from mdpkit import MDPKitError, plot, worlds


def test_reward_per_action_one_panel_per_action_common_scale():
    m = worlds.lab("deterministic")
    r = np.zeros((16, 5))
    r[15, 4] = 0.5
    r[3, 0] = -2.0
    fig = plot.reward_per_action(m, r, title="t")
    panels = fig.axes[:5]
    assert [ax.get_title().split(" ")[0] for ax in panels] == ["N", "S", "E", "W", "NoOp"]
    # cell 16 of the NoOp panel shows 0.50, cell 4 of the N panel -2.00
    assert "0.50" in {t.get_text() for t in panels[4].texts}
    assert "-2.00" in {t.get_text() for t in panels[0].texts}
    # one colour bar for the common scale
    assert len(fig.axes) == 6


def test_reward_per_action_rejects_a_state_reward():
    m = worlds.lab("deterministic")
    with pytest.raises(MDPKitError, match=r"shape \(S, A\) = \(16, 5\)"):
        plot.reward_per_action(m, np.zeros(16))
    with pytest.raises(MDPKitError, match="single-stage"):
        plot.reward_per_action(worlds.sequential(m, [9, 15]), np.zeros((32, 5)))
