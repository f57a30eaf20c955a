"""A learner judged against the exact answer (src/mdpkit/learning/compare.py)."""

from __future__ import annotations

import numpy as np
import pytest

from mdpkit import MDPKitError, evaluate_policy, policy_iteration, q_from_v, worlds
from mdpkit.learning import LEARNERS, compare_with_exact, td0
from mdpkit.planning.kernels import TIE_TOL, greedy, optimal_actions


@pytest.mark.parametrize("method", sorted(LEARNERS))
def test_the_comparison_is_computed_from_the_estimate(method):
    m = worlds.lab("soft_obstacle")
    opts = {"lam": 0.5} if method == "td_lambda" else {}
    cmp = compare_with_exact(m, method, n_steps=50_000, rng=2, **opts)
    exact = policy_iteration(m)
    est = cmp.estimate
    assert est.method == method
    np.testing.assert_array_equal(cmp.exact.policy, exact.policy)
    target = evaluate_policy(m, exact.policy) if method.startswith("td") else exact.V
    np.testing.assert_allclose(cmp.V_exact, target, atol=1e-12)
    assert cmp.max_error_V == pytest.approx(np.max(np.abs(est.V - target)))
    Q = q_from_v(m, est.V) if est.Q is None else est.Q
    np.testing.assert_array_equal(cmp.policy, greedy(Q))
    expected = optimal_actions(exact.Q, TIE_TOL)[np.arange(16), cmp.policy]
    np.testing.assert_array_equal(cmp.agrees, expected)
    assert cmp.policy_agreement == pytest.approx(expected.mean())
    assert (cmp.max_error_Q is None) == method.startswith("td")
    assert est.history.error is not None and not cmp.agrees.flags.writeable


def test_same_numbers_as_calling_the_learner():
    m = worlds.lab("stochastic")
    cmp = compare_with_exact(m, "td0", n_steps=20_000, rng=5)
    direct = td0(m, policy_iteration(m).policy, n_steps=20_000, rng=5)
    np.testing.assert_array_equal(cmp.estimate.V, direct.V)


def test_bad_method_and_model():
    with pytest.raises(MDPKitError, match="method must be one of td0, td_lambda, q_learning, rtdp"):
        compare_with_exact(worlds.lab("stochastic"), "sarsa", n_steps=10, rng=0)
    with pytest.raises(MDPKitError, match="mdp must be an mdpkit.MDP, got str"):
        compare_with_exact("stochastic", "td0", n_steps=10, rng=0)
