"""The numba kernels against numpy on the CSR arrays (planning/_numba.py)."""

from __future__ import annotations

import numba
import numpy as np
import pytest
import scipy.sparse as sp

from mdpkit.planning import q_values
from mdpkit.planning._loops import PARALLEL_MIN_STATES, ThreadChooser, csr
from mdpkit.planning._numba import (
    GS_BLOCKS,
    bellman_sweep,
    bellman_sweep_stats,
    block_gauss_seidel_sweep,
    gauss_seidel_sweep,
    policy_buffers,
    policy_rows,
    policy_sweep_stats,
    self_loops,
)
from mdpkit.planning.evaluation import solve_linear
from mdpkit.planning.kernels import policy_model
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
    dmin, dmax, bad = policy_sweep_stats(ip, ix, dt, r, 0.9, V, 4, act, W)
    np.testing.assert_allclose(W, Q[np.arange(300), act], rtol=1e-13)
    assert bad == 0 and dmin == np.min(W - V) and dmax == np.max(W - V)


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
    policy_sweep_stats(P.indptr, P.indices, P.data, r, 0.5, V, 2, np.array([0, 1]), W)
    np.testing.assert_allclose(W, [0.5 * 2.5, 0.5 * 4])


def own_fixed_point(m, V, x, a):
    """``x``'s Bellman equation for action ``a`` solved for ``V(x)``, the others held."""
    row = m.P[[x * m.n_actions + a]].toarray().ravel()
    rest = row @ V - row[x] * V[x]
    return (m.r[x, a] + m.gamma * rest) / (1 - m.gamma * row[x])


def test_self_loops_are_the_diagonal_of_each_action():
    m = random_mdp(60, 3, 4, 1, gamma=0.9)
    ip, ix, dt, _ = csr(m)
    loops = np.empty(180)
    self_loops(ip, ix, 3, dt, loops)
    dense = m.P.toarray()
    expect = [dense[x * 3 + a, x] for x in range(60) for a in range(3)]
    np.testing.assert_allclose(loops, expect, rtol=0, atol=1e-15)
    assert (loops > 0).any()


@pytest.mark.parametrize("reverse", [False, True])
def test_gauss_seidel_sweep_uses_new_values(rng, reverse):
    m = random_mdp(40, 3, 3, 5, gamma=0.9)
    ip, ix, dt, r = csr(m)
    loops = np.empty(120)
    self_loops(ip, ix, 3, dt, loops)
    V = rng.normal(size=40)
    expect = V.copy()
    for x in range(39, -1, -1) if reverse else range(40):
        expect[x] = max(own_fixed_point(m, expect, x, a) for a in range(3))
    pol = np.empty(40, dtype=np.int64)
    gauss_seidel_sweep(ip, ix, dt, r, 0.9, V, 3, pol, reverse, loops)
    np.testing.assert_allclose(V, expect, rtol=1e-13)


def test_policy_rows_gathers_the_policy_chain(rng):
    S, A = 53, 4
    m = random_mdp(S, A, 5, 4, gamma=0.9)
    ip, ix, dt, r = csr(m)
    pol = rng.integers(0, A, size=S)
    P_pi, expect_r = policy_model(m, pol)
    out = policy_buffers(ip, ix, A, False)
    policy_rows(ip, ix, dt, r, A, pol, False, 0.9, out)
    ptr, cols, vals, r_pi, _ = out
    got = sp.csr_array((vals[: ptr[-1]], cols[: ptr[-1]], ptr), shape=(S, S))
    np.testing.assert_array_equal(got.toarray(), P_pi.toarray())
    np.testing.assert_array_equal(r_pi, expect_r)
    blocked = policy_buffers(ip, ix, A, True)
    policy_rows(ip, ix, dt, r, A, pol, True, 0.9, blocked)
    ptr_b, cols_b, vals_b, _, inv = blocked
    dense = P_pi.toarray()
    np.testing.assert_allclose(inv, 1 / (1 - 0.9 * dense.diagonal()), rtol=1e-15)
    for x in range(S):  # the row without its self-loop; other blocks' columns shifted by S
        b = next(b for b in range(GS_BLOCKS) if x < (b + 1) * S // GS_BLOCKS)
        lo, hi = b * S // GS_BLOCKS, (b + 1) * S // GS_BLOCKS
        row_cols = cols_b[ptr_b[x] : ptr_b[x + 1]]
        real = np.where(row_cols >= S, row_cols - S, row_cols)
        assert x not in real and ((row_cols >= S) == ((real < lo) | (real >= hi))).all()
        expect = dense[x].copy()
        expect[x] = 0.0
        np.testing.assert_array_equal(np.bincount(real, vals_b[ptr_b[x] : ptr_b[x + 1]], S), expect)


@pytest.mark.parametrize("reverse", [False, True])
def test_block_gauss_seidel_sweep_is_blockwise_and_converges_to_v_pi(rng, reverse):
    S, A = 97, 3
    m = random_mdp(S, A, 4, 8, gamma=0.95)
    ip, ix, dt, r = csr(m)
    pol = rng.integers(0, A, size=S)
    out = policy_buffers(ip, ix, A, True)
    policy_rows(ip, ix, dt, r, A, pol, True, 0.95, out)
    ptr, cols, vals, r_pi, inv = out
    X = np.empty(2 * S)
    X[:S] = rng.normal(size=S)
    old = X[:S].copy()
    expect = old.copy()
    for b in range(GS_BLOCKS):
        lo, hi = b * S // GS_BLOCKS, (b + 1) * S // GS_BLOCKS
        for x in range(hi - 1, lo - 1, -1) if reverse else range(lo, hi):
            seen = old.copy()
            seen[lo:hi] = expect[lo:hi]  # the block's own new values, the others' old ones
            expect[x] = own_fixed_point(m, seen, x, pol[x])
    dmin, dmax, bad = block_gauss_seidel_sweep(ptr, cols, vals, r_pi, 0.95, X, inv, reverse)
    np.testing.assert_allclose(X[:S], expect, rtol=1e-13)
    np.testing.assert_array_equal(X[S:], old)
    assert dmin == pytest.approx((expect - old).min())
    assert dmax == pytest.approx((expect - old).max())
    assert bad == 0
    for k in range(1000):
        block_gauss_seidel_sweep(ptr, cols, vals, r_pi, 0.95, X, inv, k % 2 == 1)
    P_pi, r_vec = policy_model(m, pol)
    np.testing.assert_allclose(X[:S], solve_linear(P_pi, r_vec, 0.95), rtol=0, atol=1e-10)


def test_block_gauss_seidel_sweep_counts_non_finite_changes():
    S = 20
    m = random_mdp(S, 1, 2, 1, gamma=0.9)
    ip, ix, dt, r = csr(m)
    out = policy_buffers(ip, ix, 1, True)
    policy_rows(ip, ix, dt, r, 1, np.zeros(S, dtype=np.int64), True, 0.9, out)
    ptr, cols, vals, r_pi, inv = out
    r_pi[[3, 11]] = np.nan
    X = np.zeros(2 * S)
    assert block_gauss_seidel_sweep(ptr, cols, vals, r_pi, 0.9, X, inv, False)[2] >= 2


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs two numba threads")
def test_thread_chooser_keeps_the_faster_setting_and_probes_the_other():
    many = numba.config.NUMBA_NUM_THREADS
    calls = []
    now = [0.0]

    def kernel(slow_threads):
        """A kernel that costs 8 units on ``slow_threads`` threads and 1 otherwise."""
        n = numba.get_num_threads()
        calls.append(n)
        now[0] += 8.0 if n == slow_threads else 1.0
        return n

    for slow, fast in ((many, 1), (1, many)):
        calls.clear()
        run = ThreadChooser(PARALLEL_MIN_STATES, clock=lambda: now[0])
        for _ in range(400):
            assert run(kernel, slow) == calls[-1]
        assert calls[:2] == [1, many]
        assert calls[2] == fast and calls[32] == slow  # the first probe, at call 32
        probes = [i for i in range(33, 400) if calls[i] == slow]
        assert probes == [32 + 160, 32 + 2 * 160]  # 8 times slower: once in 20 * 8 calls
    small = ThreadChooser(PARALLEL_MIN_STATES - 1)
    calls.clear()
    small(kernel, 1)
    assert calls == [numba.get_num_threads()]  # small models: called as it is
