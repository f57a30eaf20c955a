"""Backward induction against brute force over all policies (planning/finite_horizon.py)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import mdpkit
from mdpkit import MDPKitError, worlds
from mdpkit.testing import random_mdp


@pytest.mark.parametrize(("S", "A", "T", "gamma"), [(2, 2, 3, 1.0), (3, 2, 2, 0.9), (2, 3, 2, 1.0)])
def test_equals_brute_force_over_every_time_dependent_policy(S, A, T, gamma):
    m = random_mdp(S, A, 2, S * 10 + T, gamma=gamma)
    P = m.dense_P()
    terminal = np.arange(S, dtype=float)
    best = np.full(S, -np.inf)
    for flat in itertools.product(range(A), repeat=S * T):
        pols = np.array(flat).reshape(T, S)
        V = terminal.copy()
        for t in range(T - 1, -1, -1):
            V = m.r[np.arange(S), pols[t]] + gamma * P[np.arange(S), pols[t]] @ V
        best = np.maximum(best, V)
    sol = mdpkit.finite_horizon(m, T, terminal)
    assert sol.V.shape == (T + 1, S) and sol.policy.shape == (T, S)
    np.testing.assert_allclose(sol.V[0], best, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(sol.V[T], terminal)


def test_long_horizon_approaches_the_discounted_optimum():
    m = worlds.lab("stochastic")
    sol = mdpkit.finite_horizon(m, 800)
    assert np.max(np.abs(sol.V[0] - mdpkit.policy_iteration(m).V)) < 1e-6
    assert sol.converged and sol.iterations == 800 and not sol.V.flags.writeable


def test_bad_arguments():
    m = worlds.lab("stochastic")
    with pytest.raises(MDPKitError, match="horizon must be an integer"):
        mdpkit.finite_horizon(m, 0)
    with pytest.raises(MDPKitError, match="horizon must be an integer"):
        mdpkit.finite_horizon(m, 2.0)
    with pytest.raises(MDPKitError, match=r"terminal must have shape \(16,\)"):
        mdpkit.finite_horizon(m, 3, np.zeros(3))
    with pytest.raises(MDPKitError, match=r"terminal\[0\] is nan"):
        mdpkit.finite_horizon(m, 3, np.full(16, np.nan))
