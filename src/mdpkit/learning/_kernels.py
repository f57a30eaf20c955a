# mypy: allow-untyped-defs
"""Numba kernels: the per-sample loops of every learner, compiled once and cached on disk.

Each kernel advances one walker over a block of pre-drawn uniforms ``u`` of shape ``(n, 3)``
(column 0: restart state, 1: action, 2: next state), drawn by the caller from a
``numpy.random.Generator``; the kernels themselves hold no random state. The walker state
``cur = [x, steps_left_in_episode]`` is carried between blocks, so how a run is cut into
blocks never changes its result.

Action rules (``mode``): 0 is epsilon-greedy in the current ``Q`` with lowest-index ties
(``eps = 1`` is uniform random, drawn as ``floor(u * A)``); 1 draws from a fixed policy given
as row-wise cumulative probabilities ``pol_cdf`` of shape ``(S, A)``.
"""

from __future__ import annotations

import numpy as np

from mdpkit._compile import watch
from mdpkit._jit import njit

__all__ = [
    "q_block",
    "row_cdf",
    "rtdp_block",
    "sample_block",
    "td0_block",
    "td_lambda_block",
]

_LINEAR_SCAN = 8


@njit(cache=True, inline="always")
def _search(cdf, lo, hi, u):
    """First position ``p`` in ``[lo, hi)`` with ``u < cdf[p]`` (``hi - 1`` if none)."""
    if hi - lo <= _LINEAR_SCAN:
        for p in range(lo, hi - 1):
            if u < cdf[p]:
                return p
        return hi - 1
    left = lo
    right = hi - 1
    while left < right:
        mid = (left + right) >> 1
        if u < cdf[mid]:
            right = mid
        else:
            left = mid + 1
    return left


@njit(cache=True, inline="always")
def _alpha(n, scale, omega, offset):
    if omega == 0.0:
        return scale
    if omega == 1.0:
        return scale * (1.0 + offset) / (n + offset)
    return scale * ((1.0 + offset) / (n + offset)) ** omega


@njit(cache=True, inline="always")
def _start(u, n_states, start_cdf):
    if start_cdf.shape[0] == 0:
        x = int(u * n_states)
        return x if x < n_states else n_states - 1
    return _search(start_cdf, 0, n_states, u)


@njit(cache=True, inline="always")
def _argmax_row(Q, x):
    best = 0
    m = Q[x, 0]
    for b in range(1, Q.shape[1]):
        if Q[x, b] > m:
            m = Q[x, b]
            best = b
    return best


@njit(cache=True, inline="always")
def _act(x, u, mode, eps, pol_cdf, Q):
    n_actions = Q.shape[1]
    if mode == 1:
        return _search(pol_cdf[x], 0, n_actions, u)
    if u < eps:
        a = int(u / eps * n_actions)
        return a if a < n_actions else n_actions - 1
    return _argmax_row(Q, x)


@njit(cache=True, inline="always")
def _row_max(Q, y):
    m = Q[y, 0]
    for b in range(1, Q.shape[1]):
        if Q[y, b] > m:
            m = Q[y, b]
    return m


@njit(cache=True, inline="always")
def _walk(model, walker, Q, u, i, x, left):
    """Take one walker step on uniforms ``u[i]``.

    Restart when the episode is over, choose the action, and find the CSR position ``p`` of
    the sampled successor.

    Returns ``(x, a, k, p, left, fresh)`` with ``k = x*A + a`` and ``left`` already counted down.
    """
    indptr, _, cdf, r, _ = model
    _, episode, start_cdf, mode, eps, pol_cdf = walker
    n_states, n_actions = r.shape
    fresh = left == 0
    if fresh:
        x = _start(u[i, 0], n_states, start_cdf)
        left = episode
    a = _act(x, u[i, 1], mode, eps, pol_cdf, Q)
    k = x * n_actions + a
    p = _search(cdf, indptr[k], indptr[k + 1], u[i, 2])
    return x, a, k, p, left - 1, fresh


@njit(cache=True)
def sample_block(model, block, walker, out):
    """Fill ``out = (xs, acts, rews, ys, restarts)`` with ``len(u)`` transitions of the walker.

    ``model = (indptr, indices, cdf, r, gamma)``, ``block = (u, t0)`` and ``walker = (cur,
    episode, start_cdf, mode, eps, pol_cdf)``, as for every kernel below.
    """
    _, indices, _, r, _ = model
    u = block[0]
    cur = walker[0]
    xs, acts, rews, ys, restarts = out
    dummy_q = np.zeros((1, r.shape[1]))
    x = cur[0]
    left = cur[1]
    for i in range(u.shape[0]):
        x, a, k, p, left, fresh = _walk(model, walker, dummy_q, u, i, x, left)
        y = indices[p]
        xs[i] = x
        acts[i] = a
        rews[i] = r[x, a]
        ys[i] = y
        restarts[i] = fresh
        x = y
    cur[0] = x
    cur[1] = left


@njit(cache=True)
def td0_block(model, V, counters, block, walker, step):
    """TD(0), eq. 7, over one block.

    ``step = (by, scale, omega, offset)`` with ``by`` 0 = global count, 1 = per state;
    ``counters = (state_visits, pair_visits)``.
    """
    _, indices, _, r, gamma = model
    state_visits, pair_visits = counters
    u, t0 = block
    cur = walker[0]
    by, scale, omega, offset = step
    dummy_q = np.zeros((1, r.shape[1]))
    x = cur[0]
    left = cur[1]
    for i in range(u.shape[0]):
        x, a, k, p, left, _ = _walk(model, walker, dummy_q, u, i, x, left)
        y = indices[p]
        state_visits[x] += 1
        pair_visits[k] += 1
        if by == 0:
            alpha = _alpha(t0 + i + 1.0, scale, omega, offset)
        else:
            alpha = _alpha(float(state_visits[x]), scale, omega, offset)
        V[x] += alpha * (r[x, a] + gamma * V[y] - V[x])
        x = y
    cur[0] = x
    cur[1] = left


@njit(cache=True)
def td_lambda_block(model, V, trace, counters, block, walker, step):
    """TD(lambda) with accumulating traces, eq. 10, over one block.

    ``trace = (lam, trace_tol, Z, active, in_active, n_active, alpha_state)``. Only states
    whose trace exceeds ``trace_tol`` are kept in ``active[:n_active[0]]``; traces are
    cleared at every restart (a new episode).
    """
    _, indices, _, r, gamma = model
    lam, trace_tol, Z, active, in_active, n_active, alpha_state = trace
    state_visits, pair_visits = counters
    u, t0 = block
    cur = walker[0]
    by, scale, omega, offset = step
    dummy_q = np.zeros((1, r.shape[1]))
    decay = gamma * lam
    x = cur[0]
    left = cur[1]
    n = n_active[0]
    for i in range(u.shape[0]):
        x, a, k, p, left, fresh = _walk(model, walker, dummy_q, u, i, x, left)
        if fresh:
            for j in range(n):
                s = active[j]
                Z[s] = 0.0
                in_active[s] = False
            n = 0
        y = indices[p]
        state_visits[x] += 1
        pair_visits[k] += 1
        if by == 0:
            alpha_g = _alpha(t0 + i + 1.0, scale, omega, offset)
        else:
            alpha_g = 0.0
            alpha_state[x] = _alpha(float(state_visits[x]), scale, omega, offset)
        delta = r[x, a] + gamma * V[y] - V[x]
        kept = 0
        for j in range(n):
            s = active[j]
            z = Z[s] * decay
            if z > trace_tol:
                Z[s] = z
                active[kept] = s
                kept += 1
            else:
                Z[s] = 0.0
                in_active[s] = False
        n = kept
        if not in_active[x]:
            in_active[x] = True
            active[n] = x
            n += 1
        Z[x] += 1.0
        for j in range(n):
            s = active[j]
            if by == 0:
                V[s] += alpha_g * (Z[s] * delta)
            else:
                V[s] += alpha_state[s] * (Z[s] * delta)
        x = y
    cur[0] = x
    cur[1] = left
    n_active[0] = n


@njit(cache=True)
def q_block(model, Q, counters, block, walker, step):
    """Q-learning, eq. 8, over one block; ``by`` 0 = global, 1 = per state, 2 = per pair."""
    _, indices, _, r, gamma = model
    state_visits, pair_visits = counters
    u, t0 = block
    cur = walker[0]
    by, scale, omega, offset = step
    x = cur[0]
    left = cur[1]
    for i in range(u.shape[0]):
        x, a, k, p, left, _ = _walk(model, walker, Q, u, i, x, left)
        y = indices[p]
        state_visits[x] += 1
        pair_visits[k] += 1
        if by == 2:
            n = float(pair_visits[k])
        elif by == 1:
            n = float(state_visits[x])
        else:
            n = t0 + i + 1.0
        alpha = _alpha(n, scale, omega, offset)
        Q[x, a] += alpha * (r[x, a] + gamma * _row_max(Q, y) - Q[x, a])
        x = y
    cur[0] = x
    cur[1] = left


@njit(cache=True)
def rtdp_block(model, Q, estimate, counters, block, walker):
    """Model-based RTDP, eqs. 11-12, over one block; ``estimate = (V, counts, r_hat)``.

    ``counts[p]`` counts observed transitions to ``indices[p]`` in the CSR row of the pair,
    so the estimate is ``P_hat[x, a, y] = counts / N(x, a)`` (eq. 11 unrolled); ``V`` holds
    ``max_b Q[y, b]``.
    """
    indptr, indices, _, r, gamma = model
    V, counts, r_hat = estimate
    state_visits, pair_visits = counters
    u = block[0]
    cur = walker[0]
    x = cur[0]
    left = cur[1]
    for i in range(u.shape[0]):
        x, a, k, p, left, _ = _walk(model, walker, Q, u, i, x, left)
        lo = indptr[k]
        hi = indptr[k + 1]
        y = indices[p]
        state_visits[x] += 1
        pair_visits[k] += 1
        counts[p] += 1.0
        r_hat[x, a] = r[x, a]
        inv = 1.0 / pair_visits[k]
        acc = 0.0
        for q in range(lo, hi):
            c = counts[q]
            if c > 0.0:
                acc += (c * inv) * V[indices[q]]
        Q[x, a] = r_hat[x, a] + gamma * acc
        V[x] = _row_max(Q, x)
        x = y
    cur[0] = x
    cur[1] = left


@njit(cache=True)
def row_cdf(indptr, data):
    """Cumulative probabilities within each CSR row, the last entry of a row set to 1."""
    out = np.empty(data.shape[0], dtype=np.float64)
    for k in range(indptr.shape[0] - 1):
        acc = 0.0
        for p in range(indptr[k], indptr[k + 1]):
            acc += data[p]
            out[p] = acc
        if indptr[k + 1] > indptr[k]:
            out[indptr[k + 1] - 1] = 1.0
    return out


watch()  # time numba's compiler, so that compiling is not reported as work
