"""Belief rules: MLS (ties to the lowest state), QMDP on tiger, alpha-vector rules."""

from __future__ import annotations

import numpy as np
import pytest

import mdpkit
from mdpkit.errors import MDPKitError, ValidationError
from mdpkit.pomdp import AlphaVectorPolicy, MLSPolicy, belief_update, mls_policy, qmdp_policy

LISTEN, OPEN_LEFT, OPEN_RIGHT = 0, 1, 2


def test_mls_acts_as_the_mdp_policy_in_the_most_likely_state(lab_pomdp):
    pi = mdpkit.value_iteration(lab_pomdp.mdp).policy
    rule = mls_policy(lab_pomdp)
    np.testing.assert_array_equal(rule.mdp_policy, pi)
    for x in range(16):
        b = np.full(16, 0.2 / 15)
        b[x] = 0.8
        assert rule(b) == pi[x]
    B = np.eye(16)
    np.testing.assert_array_equal(rule(B), pi)


def test_mls_breaks_ties_toward_the_lowest_state_index():
    rule = MLSPolicy(np.array([3, 1, 2, 0]))
    assert rule(np.array([0.0, 0.4, 0.2, 0.4])) == 1
    assert rule(np.array([0.25, 0.25, 0.25, 0.25])) == 3
    # a tie in exact arithmetic stays a tie after round-off (0.1 + 0.2 > 0.3 in floating
    # point, where a plain argmax would pick state 1)
    b = np.array([0.3, 0.1 + 0.2, 0.4 - 0.1])
    assert np.argmax(b) == 1
    assert MLSPolicy(np.array([5, 6, 7]))(b) == 5


def test_mls_of_a_given_policy_and_of_a_stochastic_one(lab_pomdp):
    rule = mls_policy(lab_pomdp, np.full(16, 4))
    assert rule(lab_pomdp.start) == 4
    probs = np.zeros((16, 5))
    probs[:, 2] = 0.6
    probs[:, 1] = 0.4
    assert mls_policy(lab_pomdp, probs)(lab_pomdp.start) == 2
    with pytest.raises(ValidationError, match=r"mdp_policy\[0\] is 7, expected an action in 0..4"):
        mls_policy(lab_pomdp, np.full(16, 7))


def test_qmdp_listens_when_unsure_and_opens_the_far_door_when_confident(tiger, data):
    for model in (tiger, data("tiger.95.POMDP")):
        rule = qmdp_policy(model)
        assert rule(model.start) == LISTEN
        assert rule(np.array([0.85, 0.15])) == LISTEN
        # tiger behind the left door: open the right one, and vice versa
        assert rule(np.array([0.97, 0.03])) == OPEN_RIGHT
        assert rule(np.array([0.03, 0.97])) == OPEN_LEFT
        # two consistent "left" observations from the uniform belief make it confident
        b = belief_update(model, belief_update(model, model.start, LISTEN, 0), LISTEN, 0)
        assert b[0] > 0.96 and rule(b) == OPEN_RIGHT


def test_qmdp_vectors_are_the_mdp_q_values(tiger):
    rule = qmdp_policy(tiger)
    Q = mdpkit.value_iteration(tiger.mdp).Q
    np.testing.assert_allclose(rule.alphas, Q.T)
    np.testing.assert_array_equal(rule.actions, [0, 1, 2])
    # QMDP at the uniform belief: listen = -1 + 0.95 * 200 = 189 (V_MDP = 10 / 0.05 = 200)
    np.testing.assert_allclose(rule.values(tiger.start), 189.0, atol=1e-6)


def test_qmdp_refuses_an_undiscounted_model(tiger):
    undiscounted = mdpkit.POMDP(tiger.mdp.with_gamma(1.0), tiger.O)
    with pytest.raises(MDPKitError, match="gamma = 1 is not supported by qmdp_policy"):
        qmdp_policy(undiscounted)


def test_alpha_vector_rule_batch_and_ties():
    rule = AlphaVectorPolicy(np.array([[1.0, 0.0], [0.0, 1.0], [0.5, 0.5]]), np.array([2, 0, 1]))
    np.testing.assert_array_equal(rule(np.array([[0.9, 0.1], [0.1, 0.9], [0.5, 0.5]])), [2, 0, 2])
    assert isinstance(rule(np.array([0.5, 0.5])), int)
    np.testing.assert_allclose(rule.values(np.array([[0.5, 0.5], [1.0, 0.0]])), [0.5, 1.0])
    assert not rule.alphas.flags.writeable


@pytest.mark.parametrize(
    ("alphas", "actions", "message"),
    [
        (np.zeros((0, 2)), np.zeros(0, dtype=int), r"alphas must have shape \(K, S\) with K >= 1"),
        (np.zeros((2, 2)), np.zeros(3, dtype=int), r"actions must have shape \(2,\)"),
    ],
)
def test_alpha_vector_rule_validation(alphas, actions, message):
    with pytest.raises(MDPKitError, match=message):
        AlphaVectorPolicy(alphas, actions)


def test_a_rule_refuses_a_belief_of_the_wrong_size(tiger):
    with pytest.raises(MDPKitError, match=r"belief must have shape \(2,\) or \(N, 2\)"):
        qmdp_policy(tiger)(np.ones(3) / 3)


def _factored_pomdp(observed):
    S = len(observed)
    P = np.zeros((S, 1, S))
    P[:, 0, :] = 1.0 / S
    m = mdpkit.MDP(P, np.zeros((S, 1)), 0.9)
    return mdpkit.POMDP(m, np.ones((S, 1, 1)), observed=np.asarray(observed))


def test_factor_ranks_states_within_each_observed_value():
    p = _factored_pomdp([1, 0, 1, 1, 0])
    f = p.factor
    assert (f.n_x, f.n_y) == (2, 3)
    assert f.y.tolist() == [0, 0, 1, 2, 1]
    assert f.states.tolist() == [[1, 4, -1], [0, 2, 3]]
    assert mdpkit.POMDP(p.mdp, p.O).factor is None


@pytest.mark.parametrize(
    ("observed", "match"),
    [
        ([0, 0, 2, 2, 0], "value 1 is used by no state"),
        ([0, -1, 0, 0, 0], r"observed\[1\]"),
        ([0.0, 1, 1, 1, 1], "integer"),
        ([0, 1], r"shape \(5,\)"),
    ],
)
def test_observed_factor_refuses_bad_arrays(observed, match):
    p = _factored_pomdp([0, 0, 1, 1, 1])
    with pytest.raises(mdpkit.MDPKitError, match=match):
        mdpkit.POMDP(p.mdp, p.O, observed=np.asarray(observed))


def test_factored_policy_scores_only_vectors_of_the_observed_value():
    p = _factored_pomdp([1, 0, 1, 1, 0])
    f = p.factor
    alphas = np.array([[1.0, 2.0, 0.0], [5.0, 0.0, 0.0], [0.0, 0.0, 3.0]])
    pol = AlphaVectorPolicy(alphas, np.array([0, 1, 2]), observed=np.array([1, 0, 1]), factor=f)
    b = np.array([0.0, 0.25, 0.0, 0.0, 0.75])  # x = 0: y = 0 (state 1), y = 1 (state 4)
    assert pol.value(b) == pytest.approx(0.25 * 5.0)
    assert pol.action(b) == 1
    b1 = np.array([0.5, 0.0, 0.0, 0.5, 0.0])  # x = 1: y = 0 and y = 2
    assert pol.value(b1) == pytest.approx(max(0.5 * 1.0, 0.5 * 3.0))
    assert pol(b1) == 2
    assert pol.value(np.stack([b, b1])).tolist() == pytest.approx([1.25, 1.5])
    with pytest.raises(mdpkit.MDPKitError, match="spreads over several observed values"):
        pol.value(np.full(5, 0.2))
    with pytest.raises(mdpkit.MDPKitError, match="together"):
        AlphaVectorPolicy(alphas, np.array([0, 1, 2]), observed=np.array([1, 0, 1]))
    with pytest.raises(mdpkit.MDPKitError, match=r"\(K, 3\)"):
        AlphaVectorPolicy(
            alphas[:, :2], np.array([0, 1, 2]), observed=np.array([1, 0, 1]), factor=f
        )
