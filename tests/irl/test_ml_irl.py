"""Closed-form maximum-likelihood IRL: src/mdpkit/irl/ml.py."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import mdpkit
from mdpkit import MDPKitError, ml_irl, sample_demonstrations, worlds
from mdpkit.irl import demo_counts, ml_q

NOOP = 4


@pytest.mark.parametrize(
    ("name", "eta"),
    [
        ("deterministic", 10.0),
        ("stochastic", 10.0),
        # Their smallest gaps Q*(best) - Q*(second) are 0.003 and 0.005: at eta = 10 the
        # demonstrator is a coin flip there; eta = 100 makes the best action visible.
        ("hard_obstacle", 100.0),
        ("soft_obstacle", 100.0),
    ],
)
def test_enough_demonstrations_give_back_the_optimal_policy(
    solved, name, eta, goal_state, optimal_sets
):
    mdp, sol = solved[name]
    demos = sample_demonstrations(mdp, 200 * mdp.n_states, eta, 2024, Q=sol.Q)
    r = ml_irl(mdp, demos, eta)
    assert r.shape == (mdp.n_states, mdp.n_actions)
    again = mdpkit.policy_iteration(mdp.with_reward(r)).policy
    best = optimal_sets(sol.Q)
    assert best[np.arange(mdp.n_states), again].all()  # every state, ties allowed
    unique = best.sum(axis=1) == 1
    np.testing.assert_array_equal(again[unique], sol.policy[unique])
    assert again[goal_state(mdp)] == NOOP


def test_q_ml_is_the_optimal_q_of_the_recovered_reward(solved):
    mdp, sol = solved["stochastic"]
    demos = sample_demonstrations(mdp, 400, 3.0, 5, Q=sol.Q)
    r = ml_irl(mdp, demos, 3.0)
    Q = mdpkit.policy_iteration(mdp.with_reward(r), tol=1e-12).Q
    np.testing.assert_allclose(Q, ml_q(mdp, demos, 3.0), atol=1e-9)


def test_closed_form_matches_the_handout_formula(solved):
    mdp, _ = solved["soft_obstacle"]
    demos = sample_demonstrations(mdp, 320, 4.0, 11)
    alpha = 0.5
    N = demo_counts(mdp, demos)
    Q = np.log(N + alpha) / 4.0
    expected = Q - mdp.gamma * np.einsum("xay,y->xa", mdp.dense_P(), Q.max(axis=1))
    np.testing.assert_allclose(ml_irl(mdp, demos, 4.0, alpha=alpha), expected, atol=1e-12)


def test_missing_pairs_and_states_stay_finite(solved):
    mdp, _ = solved["deterministic"]
    demos = (np.array([0, 0, 15]), np.array([1, 1, 4]))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = ml_irl(mdp, demos, 10.0)
        empty = ml_irl(mdp, (np.array([], dtype=int), np.array([], dtype=int)), 10.0)
    assert np.all(np.isfinite(r)) and np.all(np.isfinite(empty))
    Q = ml_q(mdp, demos, 10.0)
    assert Q[5].tolist() == [0.0] * 5  # never demonstrated: log(1) / eta, no preference
    assert Q[0, 1] == pytest.approx(np.log(3) / 10) and Q[0, 0] == 0.0
    policy = mdpkit.policy_iteration(mdp.with_reward(r)).policy
    assert policy[0] == 1 and policy[15] == NOOP


@pytest.mark.parametrize(
    ("demos", "eta", "kwargs", "match"),
    [
        ("nonsense", 1.0, {}, r"demos must be a pair \(states, actions\)"),
        (([0, 1], [0]), 1.0, {}, r"demos has 2 states but 1 actions"),
        (([0, 16], [0, 0]), 1.0, {}, r"demos states\[1\] is 16, expected 0..15"),
        (([0, 1], [0, 5]), 1.0, {}, r"demos actions\[1\] is 5, expected 0..4"),
        (([0, 1], [0.0, 1.0]), 1.0, {}, r"demos actions must hold integers"),
        (([[0, 1]], [[0, 1]]), 1.0, {}, r"demos states must be 1-D"),
        (([0], [0]), 0.0, {}, r"eta must be a finite number > 0, got 0.0"),
        (([0], [0]), -2.0, {}, r"eta must be a finite number .*, got -2.0"),
        (([0], [0]), 1.0, {"alpha": 0.0}, r"alpha must be a finite number > 0, got 0.0"),
        (([0], [0]), 1.0, {"alpha": float("inf")}, r"alpha must be a finite number > 0, got inf"),
        (([0], [0]), 1.0, {"alpha": "one"}, r"alpha must be a real number, got 'one'"),
    ],
)
def test_bad_input(demos, eta, kwargs, match):
    with pytest.raises(MDPKitError, match=match):
        ml_irl(worlds.lab("deterministic"), demos, eta, **kwargs)


def test_bad_model():
    with pytest.raises(MDPKitError, match="mdp must be an mdpkit.MDP"):
        ml_irl(np.eye(2), ([0], [0]), 1.0)


def test_gamma_one_is_refused(solved):
    m = worlds.lab("deterministic")
    undiscounted = mdpkit.MDP(m.P, m.r, 1.0)
    demos = sample_demonstrations(m, 100, 5.0, rng=0)
    with pytest.raises(MDPKitError, match="gamma = 1 is not supported by ml_irl"):
        ml_irl(undiscounted, demos, 5.0)
