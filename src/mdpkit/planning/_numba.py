"""Numba kernels straight on the CSR arrays of ``P`` (shape ``(S*A, S)``, row ``x*A + a``).

Each kernel is one pass over ``indptr/indices/data`` (cost ``O(nnz(P))``), computing the
row maximum on the fly without a temporary ``(S*A,)`` vector. ``V`` is indexed by the column
indices, so it may be longer than the output (remapped columns of a distributed shard).
Compiled once per machine (``cache=True``); ``parallel=True`` spreads states over threads.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

__all__ = [
    "bellman_sweep",
    "bellman_sweep_stats",
    "gauss_seidel_sweep",
    "policy_sweep",
    "policy_sweep_stats",
    "row_sums",
]

#: Number of chunks the stats kernels split the states into (per-chunk partial min/max).
_CHUNKS = 256


@njit(cache=True, parallel=True)
def bellman_sweep(indptr, indices, data, r_flat, gamma, V, n_actions, V_out, pol_out):  # type: ignore[no-untyped-def]  # noqa: E501
    """``V_out[i] = max_a r[i*A+a] + gamma * sum_k data[k] V[indices[k]]``; lowest argmax."""
    S = V_out.shape[0]
    for i in prange(S):
        base = i * n_actions
        best = -np.inf
        arg = 0
        for a in range(n_actions):
            row = base + a
            acc = 0.0
            for k in range(indptr[row], indptr[row + 1]):
                acc += data[k] * V[indices[k]]
            q = r_flat[row] + gamma * acc
            if q > best:
                best = q
                arg = a
        V_out[i] = best
        pol_out[i] = arg


@njit(cache=True, parallel=True)
def policy_sweep(indptr, indices, data, r_flat, gamma, V, n_actions, pol, V_out):  # type: ignore[no-untyped-def]  # noqa: E501
    """Evaluate one policy sweep: ``V_out[i] = r[k] + gamma * sum_j data[j] V[indices[j]]``.

    The sum runs over CSR row ``k = i*A + pol[i]``.
    """
    S = V_out.shape[0]
    for i in prange(S):
        row = i * n_actions + pol[i]
        acc = 0.0
        for k in range(indptr[row], indptr[row + 1]):
            acc += data[k] * V[indices[k]]
        V_out[i] = r_flat[row] + gamma * acc


@njit(cache=True, parallel=True)
def bellman_sweep_stats(indptr, indices, data, r_flat, gamma, V, n_actions, V_out, pol_out):  # type: ignore[no-untyped-def]  # noqa: E501
    """:func:`bellman_sweep` fused with ``(min, max)`` of ``V_out - V[:S]`` and a non-finite count.

    Returns ``(dmin, dmax, n_bad)``; ``n_bad`` counts states whose new value is not finite.
    """
    S = V_out.shape[0]
    n_chunks = min(_CHUNKS, S)
    lo = np.full(n_chunks, np.inf)
    hi = np.full(n_chunks, -np.inf)
    bad = np.zeros(n_chunks, dtype=np.int64)
    for c in prange(n_chunks):
        start = c * S // n_chunks
        stop = (c + 1) * S // n_chunks
        cl = np.inf
        ch = -np.inf
        cb = 0
        for i in range(start, stop):
            base = i * n_actions
            best = -np.inf
            arg = 0
            for a in range(n_actions):
                row = base + a
                acc = 0.0
                for k in range(indptr[row], indptr[row + 1]):
                    acc += data[k] * V[indices[k]]
                q = r_flat[row] + gamma * acc
                if q > best:
                    best = q
                    arg = a
            V_out[i] = best
            pol_out[i] = arg
            d = best - V[i]
            if not np.isfinite(d):
                cb += 1
            if d < cl:
                cl = d
            if d > ch:
                ch = d
        lo[c] = cl
        hi[c] = ch
        bad[c] = cb
    return lo.min(), hi.max(), bad.sum()


@njit(cache=True, parallel=True)
def policy_sweep_stats(indptr, indices, data, r_flat, gamma, V, n_actions, pol, V_out):  # type: ignore[no-untyped-def]  # noqa: E501
    """Run :func:`policy_sweep` fused with the statistics of the change.

    Returns ``(min, max, n_bad)`` of ``d = V_out - V[:S]``; ``n_bad`` counts non-finite ``d``.
    """
    S = V_out.shape[0]
    n_chunks = min(_CHUNKS, S)
    lo = np.full(n_chunks, np.inf)
    hi = np.full(n_chunks, -np.inf)
    bad = np.zeros(n_chunks, dtype=np.int64)
    for c in prange(n_chunks):
        start = c * S // n_chunks
        stop = (c + 1) * S // n_chunks
        cl = np.inf
        ch = -np.inf
        cb = 0
        for i in range(start, stop):
            row = i * n_actions + pol[i]
            acc = 0.0
            for k in range(indptr[row], indptr[row + 1]):
                acc += data[k] * V[indices[k]]
            v = r_flat[row] + gamma * acc
            V_out[i] = v
            d = v - V[i]
            if not np.isfinite(d):
                cb += 1
            if d < cl:
                cl = d
            if d > ch:
                ch = d
        lo[c] = cl
        hi[c] = ch
        bad[c] = cb
    return lo.min(), hi.max(), bad.sum()


@njit(cache=True)
def gauss_seidel_sweep(indptr, indices, data, r_flat, gamma, V, n_actions, pol_out):  # type: ignore[no-untyped-def]  # noqa: E501
    """In-place Bellman sweep in state order (Gauss-Seidel); returns ``(dmin, dmax, n_bad)``."""
    S = pol_out.shape[0]
    cl = np.inf
    ch = -np.inf
    cb = 0
    for i in range(S):
        base = i * n_actions
        best = -np.inf
        arg = 0
        for a in range(n_actions):
            row = base + a
            acc = 0.0
            for k in range(indptr[row], indptr[row + 1]):
                acc += data[k] * V[indices[k]]
            q = r_flat[row] + gamma * acc
            if q > best:
                best = q
                arg = a
        d = best - V[i]
        V[i] = best
        pol_out[i] = arg
        if not np.isfinite(d):
            cb += 1
        if d < cl:
            cl = d
        if d > ch:
            ch = d
    return cl, ch, cb


@njit(cache=True)
def row_sums(indptr, indices, data, V, out):  # type: ignore[no-untyped-def]  # noqa: E501
    """Compute the unavoidable kernel on one thread.

    ``out[j] = sum_k data[k] V[indices[k]]`` per CSR row ``j``.
    """
    for j in range(out.shape[0]):
        acc = 0.0
        for k in range(indptr[j], indptr[j + 1]):
            acc += data[k] * V[indices[k]]
        out[j] = acc
