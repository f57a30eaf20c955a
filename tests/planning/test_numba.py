"""The numba kernels against numpy on the CSR arrays (planning/_numba.py)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from mdpkit.planning import q_values
from mdpkit.planning._loops import csr
from mdpkit.planning._numba import (
    bellman_sweep,
    bellman_sweep_stats,
    gauss_seidel_sweep,
    policy_sweep,
    policy_sweep_stats,
    row_sums,
)
from mdpkit.testing import random_mdp


def test_sweeps_match_numpy(rng):
    m = random_mdp(300, 4, 5, 2, gamma=0.9)
    ip, ix, dt, r = csr(m)
    V = rng.normal(size=300)
    Q = q_values(m, V)
    W, pol = np.empty(300), np.empty(300, dtype=np.int64)
    bellman_sweep(ip, ix, dt, r, 0.9, V, 4, W, pol)
    np.testing.assert_allclose(W, Q.max(axis=1), rtol=1e-13)
    np.testing.assert_array_equal(pol, Q.argmax(axis=1))
    W2, pol2 = np.empty(300), np.empty(300, dtype=np.int64)
    dmin, dmax, bad = bellman_sweep_stats(ip, ix, dt, r, 0.9, V, 4, W2, pol2)
    np.testing.assert_array_equal(W2, W)
    assert (dmin, dmax, bad) == (np.min(W - V), np.max(W - V), 0)
    act = rng.integers(0, 4, 300)
    policy_sweep(ip, ix, dt, r, 0.9, V, 4, act, W)
    np.testing.assert_allclose(W, Q[np.arange(300), act], rtol=1e-13)
    dmin, dmax, bad = policy_sweep_stats(ip, ix, dt, r, 0.9, V, 4, act, W2)
    np.testing.assert_array_equal(W2, W)
    assert bad == 0 and dmin == np.min(W - V)
    out = np.empty(1200)
    row_sums(ip, ix, dt, V, out)
    np.testing.assert_allclose(out, m.P @ V, rtol=1e-13)


def test_lowest_maximising_action_and_non_finite_count():
    # two identical actions: the kernel keeps action 0
    P = sp.csr_array(np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0], [0.0, 1.0]]))
    r = np.array([1.0, 1.0, 0.0, np.inf])
    V, W, pol = np.zeros(2), np.empty(2), np.empty(2, dtype=np.int64)
    _, _, bad = bellman_sweep_stats(P.indptr, P.indices, P.data, r, 0.5, V, 2, W, pol)
    assert pol.tolist() == [0, 1] and bad == 1


def test_remapped_columns_read_a_longer_V():
    # a shard with 2 local states whose columns index a 5-entry V (local + ghost values)
    rows = np.array(
        [[0.5, 0, 0, 0.5, 0], [0, 0, 0, 0, 1.0], [0, 1.0, 0, 0, 0], [0, 0, 0.5, 0, 0.5]]
    )
    P = sp.csr_array(rows)
    r = np.array([0.0, 1.0, 2.0, 0.0])
    V = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    W, pol = np.empty(2), np.empty(2, dtype=np.int64)
    bellman_sweep(P.indptr, P.indices, P.data, r, 0.5, V, 2, W, pol)
    np.testing.assert_allclose(W, [max(0.5 * 2.5, 1 + 0.5 * 5), max(2 + 0.5 * 2, 0.5 * 4)])
    assert pol.tolist() == [1, 0]
    policy_sweep(P.indptr, P.indices, P.data, r, 0.5, V, 2, np.array([0, 1]), W)
    np.testing.assert_allclose(W, [0.5 * 2.5, 0.5 * 4])


def test_gauss_seidel_sweep_uses_new_values(rng):
    m = random_mdp(40, 3, 3, 5, gamma=0.9)
    ip, ix, dt, r = csr(m)
    V = rng.normal(size=40)
    expect = V.copy()
    for x in range(40):
        expect[x] = q_values(m, expect)[x].max()
    pol = np.empty(40, dtype=np.int64)
    gauss_seidel_sweep(ip, ix, dt, r, 0.9, V, 3, pol)
    np.testing.assert_allclose(V, expect, rtol=1e-13)
