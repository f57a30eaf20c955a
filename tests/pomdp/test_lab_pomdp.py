"""The goal-sensor POMDP of assignment 1.4 (worlds.lab_pomdp)."""

from __future__ import annotations

import numpy as np
import pytest

import mdpkit
from mdpkit.errors import MDPKitError


def test_goal_is_seen_exactly_in_the_goal_cell_whatever_the_action(lab_pomdp):
    assert lab_pomdp.observation_labels == ("None", "Goal")
    assert lab_pomdp.O.shape == (16, 5, 2)
    np.testing.assert_array_equal(lab_pomdp.O[15], np.tile([0.0, 1.0], (5, 1)))
    np.testing.assert_array_equal(lab_pomdp.O[:15], np.tile([1.0, 0.0], (15, 5, 1)))


def test_the_hidden_model_is_the_stochastic_world_and_start_avoids_the_goal(lab_pomdp):
    world = mdpkit.worlds.lab("stochastic")
    np.testing.assert_array_equal(lab_pomdp.mdp.dense_P(), world.dense_P())
    np.testing.assert_array_equal(lab_pomdp.mdp.r, world.r)
    assert lab_pomdp.gamma == 0.95
    np.testing.assert_allclose(lab_pomdp.start, np.r_[np.full(15, 1 / 15), 0.0])


def test_other_lab_worlds_get_the_same_sensor():
    p = mdpkit.worlds.lab_pomdp("hard_obstacle")
    assert p.n_states == 15 and p.O[14, 0, 1] == 1.0 and p.start[14] == 0.0


def test_a_model_without_a_grid_or_a_goal_is_refused(tiger):
    with pytest.raises(MDPKitError, match="needs a single-stage grid world"):
        mdpkit.worlds.goal_sensor_pomdp(tiger.mdp)
    with pytest.raises(MDPKitError, match="no goal cell 'G'"):
        mdpkit.worlds.goal_sensor_pomdp(mdpkit.worlds.grid(["...", "..."]))
    with pytest.raises(MDPKitError, match="unknown world 'maze'"):
        mdpkit.worlds.lab_pomdp("maze")
