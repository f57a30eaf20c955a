"""Numba kernels straight on the CSR arrays of ``P`` (shape ``(S*A, S)``, row ``x*A + a``).

Each kernel is one pass over ``indptr/indices/data`` (cost ``O(nnz(P))``), computing the
row maximum on the fly without a temporary ``(S*A,)`` vector. ``V`` is indexed by the column
indices, so it may be longer than the output (remapped columns of a distributed shard).
Indices are read as unsigned integers, which spares numba's negative-index check on every
gather (about 1.4 times faster measured); the CSR check of :mod:`mdpkit.model` guarantees
they are in range. Compiled once per machine (``cache=True``); ``parallel=True`` spreads
states over threads.
"""

from __future__ import annotations

import numpy as np
from numba import prange, uint64

from mdpkit._compile import watch
from mdpkit._jit import njit
from mdpkit.planning._numpy import GS_BLOCKS, policy_buffers

__all__ = [
    "GS_BLOCKS",
    "bellman_sweep",
    "bellman_sweep_stats",
    "block_gauss_seidel_sweep",
    "gauss_seidel_sweep",
    "policy_buffers",
    "policy_rows",
    "policy_sweep_stats",
    "q_rows",
    "self_loops",
]

#: Number of chunks the stats kernels split the states into (per-chunk partial min/max).
_CHUNKS = 256


@njit(inline="always")
def _row_dot(indptr, indices, data, V, row):  # type: ignore[no-untyped-def]
    """``sum_k data[k] V[indices[k]]`` over CSR row ``row`` (unsigned gathers)."""
    acc = 0.0
    for k in range(uint64(indptr[row]), uint64(indptr[row + uint64(1)])):
        acc += data[k] * V[uint64(indices[k])]
    return acc


@njit(inline="always")
def _state_max(indptr, indices, data, r_flat, gamma, V, n_actions, x):  # type: ignore[no-untyped-def]  # noqa: E501
    """``(max_a Q(x, a), lowest argmax)``, walking the state's ``A`` rows contiguously."""
    base = uint64(x) * uint64(n_actions)
    best = -np.inf
    arg = 0
    k = uint64(indptr[base])
    for a in range(n_actions):
        row = base + uint64(a)
        end = uint64(indptr[row + uint64(1)])
        acc = 0.0
        while k < end:
            acc += data[k] * V[uint64(indices[k])]
            k += uint64(1)
        q = r_flat[row] + gamma * acc
        better = q > best
        best = q if better else best
        arg = a if better else arg
    return best, arg


@njit(inline="always")
def _state_max_loops(indptr, indices, data, r_flat, gamma, V, n_actions, x, loops):  # type: ignore[no-untyped-def]  # noqa: E501
    """Like :func:`_state_max`, each action's self-loop solved (see :func:`gauss_seidel_sweep`)."""
    base = uint64(x) * uint64(n_actions)
    best = -np.inf
    arg = 0
    vx = V[uint64(x)]
    for a in range(n_actions):
        row = base + uint64(a)
        p = loops[row]
        acc = _row_dot(indptr, indices, data, V, row)
        q = (r_flat[row] + gamma * (acc - p * vx)) / (1.0 - gamma * p)
        better = q > best
        best = q if better else best
        arg = a if better else arg
    return best, arg


@njit(cache=True)
def _count_bad(partial_sums, V_new, V):  # type: ignore[no-untyped-def]
    """Number of states with a non-finite change ``V_new - V[:S]``.

    The sweeps only sum the changes (a NaN or an infinity makes the sum non-finite, as
    does an overflow of huge finite changes); the exact count is taken only then.
    """
    if np.isfinite(partial_sums.sum()):
        return 0
    n_bad = 0
    for i in range(V_new.shape[0]):
        n_bad += not np.isfinite(V_new[i] - V[i])
    return n_bad


@njit(cache=True, parallel=True)
def bellman_sweep(indptr, indices, data, r_flat, gamma, V, n_actions, V_out, pol_out):  # type: ignore[no-untyped-def]  # noqa: E501
    """``V_out[i] = max_a r[i*A+a] + gamma * sum_k data[k] V[indices[k]]``; lowest argmax."""
    for i in prange(V_out.shape[0]):
        best, arg = _state_max(indptr, indices, data, r_flat, gamma, V, n_actions, i)
        V_out[i] = best
        pol_out[i] = arg


@njit(cache=True, parallel=True)
def bellman_sweep_stats(indptr, indices, data, r_flat, gamma, V, n_actions, V_out, pol_out):  # type: ignore[no-untyped-def]  # noqa: E501
    """:func:`bellman_sweep` fused with ``(min, max)`` of ``V_out - V[:S]`` and a non-finite count.

    Returns ``(dmin, dmax, n_bad)``; ``n_bad`` counts states whose new value is not finite.
    """
    S = V_out.shape[0]
    n_chunks = min(_CHUNKS, S)
    lo = np.full(n_chunks, np.inf)
    hi = np.full(n_chunks, -np.inf)
    total = np.zeros(n_chunks)
    for c in prange(n_chunks):
        cl = np.inf
        ch = -np.inf
        cs = 0.0
        for i in range(c * S // n_chunks, (c + 1) * S // n_chunks):
            best, arg = _state_max(indptr, indices, data, r_flat, gamma, V, n_actions, i)
            V_out[i] = best
            pol_out[i] = arg
            d = best - V[i]
            cs += d
            cl = min(cl, d)
            ch = max(ch, d)
        lo[c] = cl
        hi[c] = ch
        total[c] = cs
    return lo.min(), hi.max(), _count_bad(total, V_out, V)


@njit(cache=True, parallel=True)
def policy_sweep_stats(indptr, indices, data, r_flat, gamma, V, n_actions, pol, V_out):  # type: ignore[no-untyped-def]  # noqa: E501
    """Evaluate one policy sweep, ``V_out[i] = r[k] + gamma * sum_j data[j] V[indices[j]]``.

    The sum runs over CSR row ``k = i*A + pol[i]``. Returns ``(min, max, n_bad)`` of
    ``d = V_out - V[:S]``; ``n_bad`` counts non-finite ``d``.
    """
    S = V_out.shape[0]
    n_chunks = min(_CHUNKS, S)
    lo = np.full(n_chunks, np.inf)
    hi = np.full(n_chunks, -np.inf)
    total = np.zeros(n_chunks)
    for c in prange(n_chunks):
        cl = np.inf
        ch = -np.inf
        cs = 0.0
        for i in range(c * S // n_chunks, (c + 1) * S // n_chunks):
            row = uint64(i) * uint64(n_actions) + uint64(pol[i])
            v = r_flat[row] + gamma * _row_dot(indptr, indices, data, V, row)
            V_out[i] = v
            d = v - V[i]
            cs += d
            cl = min(cl, d)
            ch = max(ch, d)
        lo[c] = cl
        hi[c] = ch
        total[c] = cs
    return lo.min(), hi.max(), _count_bad(total, V_out, V)


@njit(cache=True)
def gauss_seidel_sweep(indptr, indices, data, r_flat, gamma, V, n_actions, pol_out, reverse, loops):  # type: ignore[no-untyped-def]  # noqa: E501
    r"""In-place Bellman sweep in state order, or reversed, with self-loops solved.

    For each state in turn, :math:`V(x) \leftarrow \max_a \frac{r(x,a) + \gamma \sum_{y \ne x}
    P(y|x,a) V(y)}{1 - \gamma P(x|x,a)}` (``loops[x*A+a] = P(x|x,a)``; the fixed point of
    ``x``'s own Bellman equation given the others, Puterman 1994, §6.3.3).
    Returns ``(dmin, dmax, n_bad)`` of the in-place changes.
    """
    S = pol_out.shape[0]
    cl = np.inf
    ch = -np.inf
    cb = 0
    for j in range(S):
        i = S - 1 - j if reverse else j
        best, arg = _state_max_loops(indptr, indices, data, r_flat, gamma, V, n_actions, i, loops)
        d = best - V[i]
        V[i] = best
        pol_out[i] = arg
        cb += not np.isfinite(d)
        cl = min(cl, d)
        ch = max(ch, d)
    return cl, ch, cb


@njit(cache=True, parallel=True)
def self_loops(indptr, indices, n_actions, data, out):  # type: ignore[no-untyped-def]
    """``out[x*A + a] = P(x | x, a)``, the self-loop probability of every CSR row. ``O(nnz)``."""
    for row in prange(out.shape[0]):
        x = row // n_actions
        acc = 0.0
        for k in range(uint64(indptr[row]), uint64(indptr[row + 1])):
            if indices[k] == x:
                acc += data[k]
        out[row] = acc


@njit(inline="always")
def _block(b, S):  # type: ignore[no-untyped-def]
    """``(start, stop)`` of Gauss-Seidel block ``b`` of ``S`` states."""
    n_blocks = min(GS_BLOCKS, S)
    return b * S // n_blocks, (b + 1) * S // n_blocks


@njit(cache=True, parallel=True)
def policy_rows(indptr, indices, data, r_flat, n_actions, pol, blocked, gamma, out):  # type: ignore[no-untyped-def]  # noqa: E501
    r"""Gather the rows of ``pol`` into a compact ``(S, S)`` CSR, in place in ``out``.

    ``out = (indptr, indices, data, r, inv)`` from :func:`policy_buffers`; row ``x`` is
    row ``x*A + pol[x]`` of ``P`` (and of ``r_flat``). Evaluation sweeps over it stream
    through contiguous memory instead of picking one row in ``A``: on a 10^6-state grid a
    sweep takes a third of the time. With ``blocked`` (for
    :func:`block_gauss_seidel_sweep`) the self-loop entry is left out and
    ``inv[x] = 1 / (1 - gamma P_pi(x, x))`` is stored instead, and a column outside its
    row's Gauss-Seidel block (:data:`GS_BLOCKS`) becomes ``column + S``, where the sweep
    keeps the old values (no test per entry). Cost ``O(S + nnz(P_pi))``.
    """
    ptr, out_ix, out_dt, out_r, out_inv = out
    S = pol.shape[0]
    lengths = np.empty(S, dtype=np.int64)
    for i in prange(S):
        row = uint64(i) * uint64(n_actions) + uint64(pol[i])
        n = indptr[row + uint64(1)] - indptr[row]
        if blocked:
            for k in range(uint64(indptr[row]), uint64(indptr[row + uint64(1)])):
                n -= indices[k] == i
        lengths[i] = n
    ptr[0] = 0
    ptr[1:] = np.cumsum(lengths)
    for b in prange(min(GS_BLOCKS, S)):
        start, stop = _block(b, S)
        for i in range(start, stop):
            row = uint64(i) * uint64(n_actions) + uint64(pol[i])
            dst = uint64(ptr[i])
            p = 0.0
            for k in range(uint64(indptr[row]), uint64(indptr[row + uint64(1)])):
                y = np.int64(indices[k])
                if blocked and y == i:
                    p += data[k]
                    continue
                out_ix[dst] = y + S if blocked and not start <= y < stop else y
                out_dt[dst] = data[k]
                dst += uint64(1)
            out_r[i] = r_flat[row]
            if blocked:
                out_inv[i] = 1.0 / (1.0 - gamma * p)


@njit(cache=True, parallel=True)
def block_gauss_seidel_sweep(indptr, indices, data, r_flat, gamma, X, inv, reverse):  # type: ignore[no-untyped-def]  # noqa: E501
    r"""Evaluation sweep over a compact blocked ``P_pi`` (from :func:`policy_rows`), in place.

    ``X`` holds ``2S`` values: ``V`` in ``X[:S]``, updated in place, and a copy of ``V``
    made here in ``X[S:]``. The states are cut into :data:`GS_BLOCKS` blocks spread over
    the threads; inside a block they are updated in order (or reversed), each by

    .. math:: V(x) \leftarrow \frac{r_\pi(x) + \gamma \sum_{y \ne x} P_\pi(x, y) V(y)}
              {1 - \gamma P_\pi(x, x)},

    reading the block's new values and the other blocks' old ones (the remapped columns),
    so the result does not depend on the threads. The fixed point is :math:`V^\pi`.
    Returns ``(min, max, n_bad)`` of the change. Cost ``O(nnz(P_pi))``.
    """
    S = r_flat.shape[0]
    X[S:] = X[:S]
    n_blocks = min(GS_BLOCKS, S)
    lo = np.full(n_blocks, np.inf)
    hi = np.full(n_blocks, -np.inf)
    total = np.zeros(n_blocks)
    for b in prange(n_blocks):
        start, stop = _block(b, S)
        cl = np.inf
        ch = -np.inf
        cs = 0.0
        for j in range(stop - start):
            i = stop - 1 - j if reverse else start + j
            acc = _row_dot(indptr, indices, data, X, uint64(i))
            v = (r_flat[i] + gamma * acc) * inv[i]
            d = v - X[i]
            X[i] = v
            cs += d
            cl = min(cl, d)
            ch = max(ch, d)
        lo[b] = cl
        hi[b] = ch
        total[b] = cs
    return lo.min(), hi.max(), _count_bad(total, X[:S], X[S:])


@njit(cache=True, parallel=True)
def q_rows(indptr, indices, data, r_flat, gamma, V, out):  # type: ignore[no-untyped-def]
    """``out[j] = r[j] + gamma * sum_k data[k] V[indices[k]]`` for every CSR row ``j`` (Q)."""
    for j in prange(out.shape[0]):
        out[j] = r_flat[j] + gamma * _row_dot(indptr, indices, data, V, uint64(j))


watch()  # time numba's compiler, so that compiling is not reported as work
