"""An IRL method judged on a world (src/mdpkit/irl/compare.py)."""

from __future__ import annotations

import numpy as np
import pytest

from mdpkit import MDPKitError, lp_irl, solve, worlds
from mdpkit.irl import compare_irl, goal_states, match_policies
from mdpkit.testing import random_mdp


def test_match_uses_the_one_tie_rule():
    Q = np.array([[1.0, 1.0 - 5e-10, 0.0], [2.0, 1.0, 0.0]])
    assert match_policies(Q, [0, 0], [1, 0]) == ["tie", "yes"]
    assert match_policies(Q, [0, 0], [2, 1]) == ["no", "no"]
    assert match_policies(Q, [0, 0], [1, 0], tol=1e-12) == ["no", "yes"]


def test_goal_states():
    assert goal_states(worlds.lab("deterministic")) == [15]
    assert goal_states(random_mdp(5, 2, 2, 0)) == []
    with pytest.raises(MDPKitError, match="mdp must be an mdpkit.MDP, got dict"):
        goal_states({})


def test_lp_comparison_replans_under_the_recovered_reward():
    m = worlds.lab("hard_obstacle")
    cmp = compare_irl(m, "lp", l1=0.1)
    np.testing.assert_array_equal(cmp.r, lp_irl(m, solve(m).policy, l1=0.1))
    again = solve(m.with_reward(cmp.r))
    np.testing.assert_array_equal(cmp.recovered.policy, again.policy)
    assert cmp.match == tuple(match_policies(cmp.true.Q, cmp.true.policy, again.policy))
    assert cmp.n_match + cmp.n_tie + cmp.match.count("no") == m.n_states
    assert cmp.details["status"] == 0 and cmp.details["l1"] == 0.1
    assert not cmp.r.flags.writeable


@pytest.mark.parametrize("method", ["ml", "maxent"])
def test_demonstration_methods_are_seeded(method):
    m = worlds.lab("deterministic")
    a = compare_irl(m, method, n_demos=160, rng=4)
    b = compare_irl(m, method, n_demos=160, rng=4)
    np.testing.assert_array_equal(a.r, b.r)
    assert a.details["n_demos"] == 160 and a.details["seed"] == 4
    assert a.r.shape == (16, 5)


def test_bad_arguments():
    m = worlds.lab("deterministic")
    with pytest.raises(MDPKitError, match="method must be one of lp, ml, maxent; got 'bayes'"):
        compare_irl(m, "bayes")
    with pytest.raises(MDPKitError, match="n_demos must be an integer >= 1, got 2.5"):
        compare_irl(m, "ml", n_demos=2.5)
