"""Relative value iteration: the gain of the average-reward criterion (planning/average.py)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import mdpkit
from mdpkit import MDP, ConvergenceWarning, MDPKitError, worlds
from mdpkit.testing import random_mdp


def stationary_gain(m: MDP, pol) -> float:
    """Gain of a unichain policy: the stationary distribution (left null vector) times r_pi."""
    P = m.dense_P()[np.arange(m.n_states), pol]
    w, vec = np.linalg.eig(P.T)
    mu = np.real(vec[:, np.argmin(np.abs(w - 1))])
    mu /= mu.sum()
    return float(mu @ m.r[np.arange(m.n_states), pol])


def test_gain_of_a_two_state_chain_is_its_closed_form():
    # P = [[1-p, p], [q, 1-q]]: stationary (q, p) / (p + q); gain = (q r0 + p r1) / (p + q)
    p, q, r0, r1 = 0.3, 0.6, 2.0, -1.0
    m = MDP(np.array([[[1 - p, p]], [[q, 1 - q]]]), np.array([[r0], [r1]]), 1.0)
    sol = mdpkit.relative_value_iteration(m, tol=1e-12)
    assert sol.gain == pytest.approx((q * r0 + p * r1) / (p + q), abs=1e-11)
    lo, hi = sol.gain_bounds
    assert lo <= (q * r0 + p * r1) / (p + q) + 1e-12 and hi >= (q * r0 + p * r1) / (p + q) - 1e-12
    # bias: h + g = r + P h with h[0] = 0
    h = sol.V
    assert h[0] == 0.0
    np.testing.assert_allclose(h + sol.gain, m.r[:, 0] + m.dense_P()[:, 0] @ h, atol=1e-10)


def test_gain_is_the_best_over_all_stationary_policies():
    m = random_mdp(4, 3, 4, 11, gamma=1.0)
    best = max(stationary_gain(m, np.array(p)) for p in itertools.product(range(3), repeat=4))
    sol = mdpkit.relative_value_iteration(m, tol=1e-10)
    assert sol.gain == pytest.approx(best, abs=1e-9)
    assert stationary_gain(m, sol.policy) == pytest.approx(best, abs=1e-9)


def test_periodic_chain_needs_the_aperiodicity_transform():
    m = MDP(np.array([[[0.0, 1.0]], [[1.0, 0.0]]]), np.array([[1.0], [0.0]]), 1.0)
    with pytest.warns(ConvergenceWarning):
        mdpkit.relative_value_iteration(m, max_iter=50)
    sol = mdpkit.relative_value_iteration(m, tau=0.5, tol=1e-12)
    assert sol.converged and sol.gain == pytest.approx(0.5, abs=1e-11)


def test_lab_world_without_discount():
    sol = mdpkit.relative_value_iteration(worlds.lab("stochastic").with_gamma(1.0))
    assert sol.converged and sol.gain == pytest.approx(1.0, abs=1e-8)
    assert int(sol.policy[15]) == 4 and not sol.V.flags.writeable


def test_bad_options():
    m = worlds.lab("stochastic")
    with pytest.raises(MDPKitError, match="tau must be a finite number > 0 and <= 1, got 0"):
        mdpkit.relative_value_iteration(m, tau=0)
    with pytest.raises(MDPKitError, match="reference must be an integer in 0..15, got 16"):
        mdpkit.relative_value_iteration(m, reference=16)
    with pytest.raises(MDPKitError, match="mdp must be an mdpkit.MDP"):
        mdpkit.relative_value_iteration([])
