"""Belief update (handout eq. 1): hand computations, Bayes' rule by brute force, errors."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st

import mdpkit
from mdpkit.errors import MDPKitError, ValidationError
from mdpkit.pomdp import belief_update, observation_probabilities


def two_state() -> mdpkit.POMDP:
    P = np.array([[[0.9, 0.1]], [[0.2, 0.8]]])  # one action
    O = np.array([[[0.7, 0.3]], [[0.4, 0.6]]])
    return mdpkit.POMDP(mdpkit.MDP(P, np.zeros((2, 1)), 0.9), O)


def test_two_state_model_against_a_hand_computation():
    # predicted: 0.3*0.9 + 0.7*0.2 = 0.41 and 0.3*0.1 + 0.7*0.8 = 0.59;
    # z = 1 weighs them by 0.3 and 0.6: 0.123 and 0.354, normaliser 0.477
    b = belief_update(two_state(), [0.3, 0.7], 0, 1)
    np.testing.assert_allclose(b, [0.123 / 0.477, 0.354 / 0.477], rtol=0, atol=1e-15)
    # z = 0: 0.41*0.7 = 0.287 and 0.59*0.4 = 0.236, normaliser 0.523
    b = belief_update(two_state(), [0.3, 0.7], 0, 0)
    np.testing.assert_allclose(b, [0.287 / 0.523, 0.236 / 0.523], rtol=0, atol=1e-15)


def test_tiger_listening_by_hand(tiger):
    b1 = belief_update(tiger, [0.5, 0.5], 0, 0)
    np.testing.assert_allclose(b1, [0.85, 0.15], atol=1e-15)
    # a second "left": 0.85^2 / (0.85^2 + 0.15^2)
    b2 = belief_update(tiger, b1, 0, 0)
    np.testing.assert_allclose(b2[0], 0.7225 / 0.745, atol=1e-15)
    # opening a door resets the tiger: the observation then says nothing
    np.testing.assert_allclose(belief_update(tiger, b2, 1, 1), [0.5, 0.5], atol=1e-15)


def brute_force(pomdp: mdpkit.POMDP, b, a: int, z: int) -> np.ndarray:
    """P(X' = y | b, a, z) by enumerating the joint law of (X, X', Z) and conditioning."""
    P, O = pomdp.mdp.dense_P(), pomdp.O
    S = pomdp.n_states
    joint = {}
    for x, y, obs in itertools.product(range(S), range(S), range(pomdp.n_observations)):
        joint[x, y, obs] = b[x] * P[x, a, y] * O[y, a, obs]
    evidence = sum(p for (x, y, obs), p in joint.items() if obs == z)
    return np.array([sum(joint[x, y, z] for x in range(S)) / evidence for y in range(S)])


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1), S=st.integers(1, 6), A=st.integers(1, 3), Z=st.integers(1, 4)
)
def test_bayes_rule_by_brute_force_on_random_models(seed, S, A, Z, make_random):
    rng = np.random.default_rng(seed)
    pomdp = make_random(rng, S, A, Z)
    b = rng.dirichlet(np.ones(S))
    a = int(rng.integers(A))
    probs = observation_probabilities(pomdp, b, a)
    np.testing.assert_allclose(probs.sum(), 1.0, atol=1e-12)
    for z in np.flatnonzero(probs > 1e-12):
        np.testing.assert_allclose(
            belief_update(pomdp, b, a, int(z)), brute_force(pomdp, b, a, int(z)), atol=1e-12
        )


def test_a_batch_matches_one_belief_at_a_time(make_random):
    rng = np.random.default_rng(7)
    pomdp = make_random(rng, 6, 3, 3, sparsity=0.0)
    B = rng.dirichlet(np.ones(6), size=50)
    a = rng.integers(3, size=50)
    z = rng.integers(3, size=50)
    batch = belief_update(pomdp, B, a, z)
    assert batch.shape == (50, 6)
    for n in range(50):
        np.testing.assert_allclose(
            batch[n], belief_update(pomdp, B[n], int(a[n]), int(z[n])), atol=1e-15
        )
    # a scalar action and observation apply to every belief
    np.testing.assert_allclose(
        belief_update(pomdp, B, 1, 2)[3], belief_update(pomdp, B[3], 1, 2), atol=1e-15
    )


def test_sparse_and_dense_models_agree(make_random):
    rng = np.random.default_rng(3)
    dense = make_random(rng, 5, 2, 3)
    P = sp.csr_array(dense.mdp.dense_P().reshape(10, 5))
    sparse = mdpkit.POMDP(mdpkit.MDP(P, dense.mdp.r, 0.9), dense.O)
    b = rng.dirichlet(np.ones(5))
    np.testing.assert_allclose(belief_update(sparse, b, 1, 0), belief_update(dense, b, 1, 0))


def test_an_impossible_observation_raises_a_clear_error(lab_pomdp):
    # from the start belief (not at the goal) NoOp cannot show "Goal"
    with pytest.raises(MDPKitError, match=r"observation z=1 \('Goal'\) has probability 0"):
        belief_update(lab_pomdp, lab_pomdp.start, 4, 1)
    B = np.vstack([lab_pomdp.start, np.eye(16)[15]])
    with pytest.raises(MDPKitError, match="belief 0 of the batch"):
        belief_update(lab_pomdp, B, 4, 1)


def test_the_goal_sensor_rules_out_the_goal_until_it_is_seen(lab_pomdp):
    b = belief_update(lab_pomdp, lab_pomdp.start, 1, 0)  # S, then "None"
    assert b[15] == 0.0 and abs(b.sum() - 1) < 1e-12
    b_goal = belief_update(lab_pomdp, np.eye(16)[14], 2, 1)  # E from state 15 and "Goal"
    np.testing.assert_array_equal(b_goal, np.eye(16)[15])


@pytest.mark.parametrize(
    ("b", "a", "z", "message"),
    [
        ([0.5, 0.5, 0.0], 0, 0, r"b must have shape \(S,\) or \(N, S\) with S = 2"),
        ([0.5, -0.5], 0, 0, r"b\[1\] is -0.5, expected a probability >= 0"),
        ([[0.5, 0.5], [0.2, 0.2]], 0, 0, r"b\[1, :\] sums to 0.4, expected 1"),
        ([0.5, np.nan], 0, 0, r"b\[1\] is nan"),
        ([0.5, 0.5], 3, 0, r"a\[0\] is 3, expected a value in 0..2"),
        ([0.5, 0.5], 0, -1, r"z\[0\] is -1, expected a value in 0..1"),
        ([0.5, 0.5], 0.0, 0, "a must hold integers"),
        ([[0.5, 0.5], [0.5, 0.5]], [0, 1, 2], 0, r"a must be a scalar or have shape \(2,\)"),
        (["x", "y"], 0, 0, "b must be a real numeric array"),
    ],
)
def test_bad_input_names_the_field(tiger, b, a, z, message):
    with pytest.raises(ValidationError, match=message):
        belief_update(tiger, b, a, z)
