"""Arguments of the lab worlds and their goal-sensor POMDP (worlds/lab.py, lab_pomdp.py)."""

from __future__ import annotations

import numpy as np
import pytest

from mdpkit import MDPKitError, worlds


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: worlds.lab({}), r"name must be one of deterministic, .*; got \{\}"),
        (lambda: worlds.lab(None), r"name must be one of .*soft_obstacle; got None"),
        (lambda: worlds.lab("maze"), r"unknown world 'maze'; valid worlds: deterministic"),
        (lambda: worlds.lab_pomdp(1j), r"name must be one of .*; got 1j"),
        (lambda: worlds.lab_pomdp("maze"), r"unknown world 'maze'"),
        (lambda: worlds.goal_sensor_pomdp("1"), r"mdp must be an mdpkit\.MDP, got str"),
        (lambda: worlds.goal_sensor_pomdp(None), r"mdp must be an mdpkit\.MDP, got NoneType"),
        (
            lambda: worlds.goal_sensor_pomdp(worlds.grid(["..."])),
            r"no goal cell 'G' for the goal sensor",
        ),
        (
            lambda: worlds.goal_sensor_pomdp(
                worlds.sequential(worlds.lab("deterministic"), [3, 15])
            ),
            r"needs a single-stage grid world",
        ),
    ],
)
def test_bad_arguments_raise_a_message_naming_them(call, match):
    with pytest.raises(MDPKitError, match=match):
        call()


def test_goal_sensor_sees_the_goal_exactly_in_the_goal_cells():
    """O[y, a, Goal] = 1 on the goal state, O[y, a, None] = 1 elsewhere; start uniform off it."""
    p = worlds.lab_pomdp("hard_obstacle")
    goal = p.mdp.n_states - 1
    expected = np.zeros((15, 5, 2))
    expected[:goal, :, 0] = 1.0
    expected[goal, :, 1] = 1.0
    np.testing.assert_array_equal(p.O, expected)
    np.testing.assert_allclose(p.start, np.r_[np.full(14, 1 / 14), 0.0])
