"""Monte-Carlo evaluation of belief rules beside the fully observed MDP policy (1.4 f)."""

from __future__ import annotations

import numpy as np
import pytest

import mdpkit
from mdpkit.errors import MDPKitError
from mdpkit.planning import policy_model
from mdpkit.pomdp import (
    evaluate_pomdp_policy,
    mls_policy,
    qmdp_policy,
    simulate_episode,
)


def exact_h_step(mdp: mdpkit.MDP, policy, start: np.ndarray, H: int) -> float:
    """Expected ``sum_{t<H} gamma^t r`` of a fully observed policy from ``start``."""
    P_pi, r_pi = policy_model(mdp, policy)
    V = np.zeros(mdp.n_states)
    for _ in range(H):
        V = r_pi + mdp.gamma * (P_pi @ V)
    return float(start @ V)


def test_mls_comes_out_a_little_below_the_mdp_policy(lab_pomdp):
    ev = evaluate_pomdp_policy(
        lab_pomdp, mls_policy(lab_pomdp), n_episodes=1000, horizon=50, rng=2009
    )
    assert ev.n_episodes == 1000 and ev.horizon == 50 and ev.goal_states == (15,)
    assert ev.mean < ev.mdp.mean
    assert ev.mean >= 0.75 * ev.mdp.mean
    # the gap is real, not noise: paired differences on common random numbers
    d = ev.mdp.returns - ev.rule.returns
    assert d.mean() > 4 * d.std(ddof=1) / np.sqrt(d.size)
    for stats in (ev.rule, ev.mdp):
        assert 0.9 <= stats.success_rate <= 1.0
        assert stats.reached.shape == (1000,) and stats.std > 0
    text = ev.summary("MLS")
    assert text.startswith("POMDP MLS EVALUATION:\nAverage total discounted reward per episode:")
    assert "MDP OPTIMAL POLICY EVALUATION:" in text and "Percentage of successful trials" in text


def test_the_mdp_side_matches_its_exact_expected_return(lab_pomdp):
    ev = evaluate_pomdp_policy(lab_pomdp, mls_policy(lab_pomdp), n_episodes=4000, horizon=40, rng=5)
    pi = mdpkit.value_iteration(lab_pomdp.mdp).policy
    exact = exact_h_step(lab_pomdp.mdp, pi, lab_pomdp.start, 40)
    assert abs(ev.mdp.mean - exact) < 4 * ev.mdp.std / np.sqrt(4000)


def test_same_seed_same_numbers_and_a_new_seed_new_ones(lab_pomdp):
    rule = qmdp_policy(lab_pomdp)
    a = evaluate_pomdp_policy(lab_pomdp, rule, n_episodes=200, horizon=30, rng=11)
    b = evaluate_pomdp_policy(
        lab_pomdp, rule, n_episodes=200, horizon=30, rng=np.random.default_rng(11)
    )
    c = evaluate_pomdp_policy(lab_pomdp, rule, n_episodes=200, horizon=30, rng=12)
    np.testing.assert_array_equal(a.rule.returns, b.rule.returns)
    np.testing.assert_array_equal(a.mdp.returns, b.mdp.returns)
    assert not np.array_equal(a.rule.returns, c.rule.returns)


def test_a_file_without_a_goal_reports_no_success_rate(data):
    tiger = data("tiger.95.POMDP")
    ev = evaluate_pomdp_policy(tiger, qmdp_policy(tiger), n_episodes=300, horizon=50, rng=0)
    assert ev.success_rate is None and ev.mdp.success_rate is None and ev.goal_states == ()
    assert "Percentage of successful trials: n/a." in ev.rule.line()
    # fully observed, the right door opens every step: 10 (1 - 0.95^50) / 0.05
    np.testing.assert_allclose(ev.mdp.returns, 10 * (1 - 0.95**50) / 0.05)
    # QMDP listens twice before opening, so it earns far less
    assert ev.mean < ev.mdp.mean / 4
    ev = evaluate_pomdp_policy(
        tiger, qmdp_policy(tiger), n_episodes=100, horizon=20, rng=0, goal_states=[0]
    )
    assert ev.goal_states == (0,) and ev.success_rate > 0.9


def test_undiscounted_models_use_the_finite_horizon_mdp_policy(tiger):
    flat = mdpkit.POMDP(tiger.mdp.with_gamma(1.0), tiger.O)
    rule = mls_policy(flat, np.array([2, 1]))
    ev = evaluate_pomdp_policy(flat, rule, n_episodes=50, horizon=10, rng=0)
    np.testing.assert_allclose(ev.mdp.returns, 100.0)


def test_a_stochastic_mdp_policy_is_sampled(lab_pomdp):
    uniform = np.full((16, 5), 0.2)
    ev = evaluate_pomdp_policy(
        lab_pomdp, mls_policy(lab_pomdp), n_episodes=2000, horizon=30, rng=1, mdp_policy=uniform
    )
    exact = exact_h_step(lab_pomdp.mdp, uniform, lab_pomdp.start, 30)
    assert abs(ev.mdp.mean - exact) < 4 * ev.mdp.std / np.sqrt(2000)


def test_one_episode_keeps_the_true_state_in_the_belief(lab_pomdp):
    trace = simulate_episode(lab_pomdp, mls_policy(lab_pomdp), horizon=25, rng=3)
    assert trace.beliefs.shape == (26, 16) and trace.actions.shape == (25,)
    np.testing.assert_allclose(trace.beliefs.sum(axis=1), 1.0)
    assert np.all(trace.beliefs[np.arange(26), trace.states] > 0)
    assert trace.discounted_return == pytest.approx(trace.rewards @ 0.95 ** np.arange(25))
    seen = trace.observations == 1
    np.testing.assert_array_equal(seen, trace.states[1:] == 15)
    again = simulate_episode(lab_pomdp, mls_policy(lab_pomdp), horizon=25, rng=3, start_state=0)
    assert again.states[0] == 0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"n_episodes": 0}, "n_episodes must be an integer >= 1, got 0"),
        ({"horizon": True}, "horizon must be an integer >= 1, got True"),
        ({"goal_states": [99]}, r"goal_states\[0\] is 99, expected a state in 0..15"),
        ({"goal_states": "goal"}, "goal_states must be 'auto', None or state indices"),
        ({"goal_states": np.ones(3, dtype=bool)}, r"boolean goal_states must have shape \(16,\)"),
        ({"rng": None}, "rng must be a numpy.random.Generator or an int seed"),
        ({"mdp_policy": np.full(16, 9)}, r"mdp_policy\[0\] is 9"),
    ],
)
def test_bad_options_name_the_field(lab_pomdp, kwargs, message):
    options = {"n_episodes": 10, "horizon": 5, "rng": 0, **kwargs}
    with pytest.raises(MDPKitError, match=message):
        evaluate_pomdp_policy(lab_pomdp, mls_policy(lab_pomdp), **options)


def test_a_rule_must_use_the_batch_form(lab_pomdp):
    with pytest.raises(MDPKitError, match="rule must be callable"):
        evaluate_pomdp_policy(lab_pomdp, "mls", rng=0)
    with pytest.raises(MDPKitError, match="must return 10 integer actions"):
        evaluate_pomdp_policy(lab_pomdp, lambda B: 0, n_episodes=10, rng=0)
    with pytest.raises(MDPKitError, match="rule chose action 7, expected 0..4"):
        evaluate_pomdp_policy(lab_pomdp, lambda B: np.full(len(B), 7), n_episodes=10, rng=0)
