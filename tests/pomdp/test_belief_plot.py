"""The belief heat maps along one episode (mdpkit.plot.belief_episode)."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.figure import Figure

import mdpkit
import mdpkit.plot
from mdpkit.errors import MDPKitError
from mdpkit.pomdp import mls_policy, simulate_episode


def test_panels_for_chosen_steps_and_a_png(tmp_path, lab_pomdp):
    trace = simulate_episode(lab_pomdp, mls_policy(lab_pomdp), horizon=20, rng=0)
    fig = mdpkit.plot.belief_episode(lab_pomdp, trace)
    assert isinstance(fig, Figure)
    titles = [ax.get_title() for ax in fig.axes if ax.get_title()]
    # by default: the steps up to the first certain belief (here, the goal is seen at t = 5)
    first_goal = int(np.flatnonzero(trace.observations == 1)[0]) + 1
    assert titles[0] == "t = 0 (start)" and len(titles) == min(8, first_goal + 1)
    assert titles[-1] == f"t = {first_goal}: {'NSEW'[trace.actions[first_goal - 1]]}, saw Goal"
    fig = mdpkit.plot.belief_episode(lab_pomdp, trace, steps=[0, 5, 20], title="MLS")
    assert [ax.get_title() for ax in fig.axes if ax.get_title()][2].startswith("t = 20: ")
    path = mdpkit.plot.save(fig, tmp_path / "beliefs.png")
    assert path.read_bytes()[:4] == b"\x89PNG"


def test_bad_steps_and_models_without_a_grid(lab_pomdp, tiger):
    trace = simulate_episode(lab_pomdp, mls_policy(lab_pomdp), horizon=5, rng=0)
    with pytest.raises(MDPKitError, match=r"steps\[1\] must be an integer in 0\.\.5, got 9"):
        mdpkit.plot.belief_episode(lab_pomdp, trace, steps=[0, 9])
    with pytest.raises(MDPKitError, match="steps is empty"):
        mdpkit.plot.belief_episode(lab_pomdp, trace, steps=[])
    tiger_trace = simulate_episode(tiger, mls_policy(tiger, [2, 1]), horizon=3, rng=0)
    with pytest.raises(MDPKitError, match="needs a POMDP over a single-stage grid world"):
        mdpkit.plot.belief_episode(tiger, tiger_trace)
