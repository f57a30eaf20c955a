"""The MacQueen-Porteus bounds hold from any starting values (planning/stopping.py)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from mdpkit.planning import q_values, row_max
from mdpkit.planning.stopping import bound_corrected, error_bound, macqueen_bounds, supnorm_bound
from mdpkit.testing import random_mdp


@settings(max_examples=60, deadline=None)
@given(
    S=st.integers(1, 20),
    A=st.integers(1, 4),
    gamma=st.floats(0.0, 0.99),
    seed=st.integers(0, 2**31),
    scale=st.floats(0.0, 100.0),
)
def test_bounds_hold_elementwise_for_any_V(S, A, gamma, seed, scale, oracle):
    m = random_mdp(S, A, 3, seed, gamma=gamma)
    V_star, _ = oracle.optimum(m)
    V = np.random.default_rng(seed).normal(0, scale, S)
    V_new = row_max(q_values(m, V))
    d = V_new - V
    lo, hi = macqueen_bounds(d.min(), d.max(), gamma)
    slack = 1e-9 * (1 + np.abs(V_star).max() + scale)
    assert np.all(V_star - V_new >= lo - slack) and np.all(V_star - V_new <= hi + slack)
    corrected = bound_corrected(V_new, lo, hi)
    assert np.max(np.abs(corrected - V_star)) <= error_bound(lo, hi) + slack
    assert error_bound(lo, hi) <= supnorm_bound(d.min(), d.max(), gamma) + 1e-15
    assert np.max(np.abs(V_new - V_star)) <= supnorm_bound(d.min(), d.max(), gamma) + slack
