r"""The Bellman kernels of :mod:`mdpkit.planning._numba` in numpy, for models too small to compile.

Each function takes the arguments of its numba namesake and gives the same results, bit for
bit where the arithmetic is the same: a row's sum :math:`\sum_k P_k V_{j_k}` is added up in
the CSR entry order (scipy's CSR mat-vec, as the numba loop does), ``Q`` is formed as
``r + gamma * sum``, the greedy action is the lowest index of the row maximum with NaN
skipped, and the in-place sweeps (Gauss-Seidel) run state by state in Python floats, which
are the same IEEE doubles. No compiler runs, so a small model is solved in the time the
numba kernels take to load. :func:`mdpkit.planning._backend.kernels` chooses between the two.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import scipy.sparse as sp

from mdpkit._typing import FloatArray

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

#: Blocks of ``block_gauss_seidel_sweep``: Gauss-Seidel inside a block, Jacobi across
#: blocks. A constant, so the result does not depend on the number of threads.
GS_BLOCKS = 8


def _row_dots(indptr: np.ndarray, indices: np.ndarray, data: np.ndarray, V: Any) -> FloatArray:
    """``sum_k data[k] V[indices[k]]`` per CSR row, added in entry order from 0.0."""
    n_rows = indptr.shape[0] - 1
    P = sp.csr_array((data, indices, indptr), shape=(n_rows, V.shape[0]))
    return np.asarray(P @ V, dtype=np.float64)


def _greedy(Q: FloatArray) -> tuple[FloatArray, np.ndarray]:
    """``(max, lowest argmax)`` per row of ``Q`` ``(S, A)``, NaN entries never chosen."""
    Q = np.where(np.isnan(Q), -np.inf, Q)
    arg = np.argmax(Q, axis=1)
    return Q[np.arange(Q.shape[0]), arg], arg


def _stats(new: FloatArray, old: FloatArray) -> tuple[float, float, int]:
    """``(min, max, number non-finite)`` of ``new - old``."""
    with np.errstate(over="ignore", invalid="ignore"):  # as numba: callers check
        d = new - old
    return float(d.min()), float(d.max()), int(np.count_nonzero(~np.isfinite(d)))


def _bellman(
    indptr: np.ndarray,
    indices: np.ndarray,
    data: np.ndarray,
    r_flat: FloatArray,
    gamma: float,
    V: FloatArray,
    n_actions: int,
    n_states: int,
) -> tuple[FloatArray, np.ndarray]:
    rows = n_states * n_actions
    with np.errstate(over="ignore", invalid="ignore"):  # as numba: callers check
        Q = r_flat[:rows] + gamma * _row_dots(indptr[: rows + 1], indices, data, V)
    return _greedy(Q.reshape(n_states, n_actions))


def bellman_sweep(indptr, indices, data, r_flat, gamma, V, n_actions, V_out, pol_out):  # type: ignore[no-untyped-def]  # noqa: E501
    """``V_out[i] = max_a r[i*A+a] + gamma * sum_k data[k] V[indices[k]]``; lowest argmax."""
    best, arg = _bellman(indptr, indices, data, r_flat, gamma, V, n_actions, V_out.shape[0])
    V_out[:] = best
    pol_out[:] = arg


def bellman_sweep_stats(indptr, indices, data, r_flat, gamma, V, n_actions, V_out, pol_out):  # type: ignore[no-untyped-def]  # noqa: E501
    """:func:`bellman_sweep` and ``(min, max, n_bad)`` of ``V_out - V[:S]``."""
    best, arg = _bellman(indptr, indices, data, r_flat, gamma, V, n_actions, V_out.shape[0])
    V_out[:] = best
    pol_out[:] = arg
    return _stats(V_out, V[: V_out.shape[0]])


def policy_sweep_stats(indptr, indices, data, r_flat, gamma, V, n_actions, pol, V_out):  # type: ignore[no-untyped-def]  # noqa: E501
    """``V_out[i] = r[k] + gamma * sum_j data[j] V[indices[j]]`` over row ``k = i*A + pol[i]``.

    Returns ``(min, max, n_bad)`` of ``V_out - V[:S]``.
    """
    S = V_out.shape[0]
    rows = np.arange(S) * n_actions + pol
    with np.errstate(over="ignore", invalid="ignore"):  # as numba: callers check
        acc = _row_dots(indptr[: S * n_actions + 1], indices, data, V)
        V_out[:] = r_flat[rows] + gamma * acc[rows]
    return _stats(V_out, V[:S])


def q_rows(indptr, indices, data, r_flat, gamma, V, out):  # type: ignore[no-untyped-def]
    """``out[j] = r[j] + gamma * sum_k data[k] V[indices[k]]`` for every CSR row ``j`` (Q)."""
    with np.errstate(over="ignore", invalid="ignore"):  # as numba: callers check
        out[:] = r_flat + gamma * _row_dots(indptr, indices, data, V)


def _entry_rows(indptr: np.ndarray) -> np.ndarray:
    """The CSR row of every entry, ``(nnz,)``."""
    return np.repeat(np.arange(indptr.shape[0] - 1), np.diff(indptr))


def self_loops(indptr, indices, n_actions, data, out):  # type: ignore[no-untyped-def]
    """``out[x*A + a] = P(x | x, a)``, the self-loop probability of every CSR row. ``O(nnz)``."""
    rows = _entry_rows(indptr)
    own = indices[: rows.shape[0]] == rows // n_actions
    out[:] = np.bincount(rows[own], weights=data[: rows.shape[0]][own], minlength=out.shape[0])


def gauss_seidel_sweep(indptr, indices, data, r_flat, gamma, V, n_actions, pol_out, reverse, loops):  # type: ignore[no-untyped-def]  # noqa: E501
    r"""In-place Bellman sweep in state order, or reversed, with self-loops solved.

    :math:`V(x) \leftarrow \max_a (r(x,a) + \gamma \sum_{y \ne x} P(y|x,a) V(y)) / (1 -
    \gamma P(x|x,a))`, state by state in Python floats. Returns ``(dmin, dmax, n_bad)``.
    """
    S = pol_out.shape[0]
    ip, ix, dt = indptr.tolist(), indices.tolist(), data.tolist()
    r, lp, v = r_flat.tolist(), loops.tolist(), V.tolist()
    pol = [0] * S
    cl, ch, cb = math.inf, -math.inf, 0
    for i in range(S - 1, -1, -1) if reverse else range(S):
        vx = v[i]
        best, arg = -math.inf, 0
        for a in range(n_actions):
            row = i * n_actions + a
            p = lp[row]
            acc = 0.0
            for k in range(ip[row], ip[row + 1]):
                acc += dt[k] * v[ix[k]]
            q = (r[row] + gamma * (acc - p * vx)) / (1.0 - gamma * p)
            if q > best:
                best, arg = q, a
        d = best - vx
        v[i] = best
        pol[i] = arg
        cb += not math.isfinite(d)
        cl, ch = min(cl, d), max(ch, d)
    V[:] = v
    pol_out[:] = pol
    return cl, ch, cb


def _blocks(S: int) -> list[tuple[int, int]]:
    """``(start, stop)`` of the Gauss-Seidel blocks of ``S`` states."""
    n = min(GS_BLOCKS, S)
    return [(b * S // n, (b + 1) * S // n) for b in range(n)]


def policy_buffers(
    indptr: np.ndarray, indices: np.ndarray, n_actions: int, blocked: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Arrays ``(indptr, indices, data, r, inv)`` that hold any policy's compact rows.

    Their capacity is the sum over states of the longest row, allocated once per solve
    (fresh arrays on every gather would cost a page fault per 4 KiB). The indices keep
    ``indices``' dtype; blocked ones (see ``policy_rows``) are int32 while ``2 S < 2**31``.
    """
    S = (indptr.shape[0] - 1) // n_actions
    cap = int(np.diff(indptr).reshape(S, n_actions).max(axis=1).sum()) if S else 0
    kind = (np.int32 if 2 * S < 2**31 else np.int64) if blocked else indices.dtype
    return (
        np.zeros(S + 1, dtype=np.int64),
        np.empty(cap, dtype=kind),
        np.empty(cap),
        np.empty(S),
        np.empty(S if blocked else 0),
    )


def policy_rows(indptr, indices, data, r_flat, n_actions, pol, blocked, gamma, out):  # type: ignore[no-untyped-def]  # noqa: E501
    """Gather the rows of ``pol`` into a compact ``(S, S)`` CSR, in place in ``out``.

    As the numba kernel: with ``blocked`` the self-loop entry is left out,
    ``inv[x] = 1 / (1 - gamma P_pi(x, x))`` is stored, and a column outside its row's
    block becomes ``column + S``.
    """
    ptr, out_ix, out_dt, out_r, out_inv = out
    S = pol.shape[0]
    rows = np.arange(S) * n_actions + pol
    starts, lengths = indptr[rows], indptr[rows + 1] - indptr[rows]
    owner = np.repeat(np.arange(S), lengths)
    offsets = np.cumsum(lengths) - lengths
    entries = np.arange(owner.shape[0]) - np.repeat(offsets, lengths) + np.repeat(starts, lengths)
    cols, vals = indices[entries].astype(np.int64), data[entries]
    if blocked:
        own = cols == owner
        p = np.bincount(owner[own], weights=vals[own], minlength=S)
        cols, vals, owner = cols[~own], vals[~own], owner[~own]
        lo, hi = np.empty(S, dtype=np.int64), np.empty(S, dtype=np.int64)
        for start, stop in _blocks(S):
            lo[start:stop], hi[start:stop] = start, stop
        cols = np.where((cols < lo[owner]) | (cols >= hi[owner]), cols + S, cols)
        out_inv[:] = 1.0 / (1.0 - gamma * p)
    ptr[0] = 0
    ptr[1:] = np.cumsum(np.bincount(owner, minlength=S))
    out_ix[: cols.shape[0]] = cols
    out_dt[: vals.shape[0]] = vals
    out_r[:] = r_flat[rows]


def block_gauss_seidel_sweep(indptr, indices, data, r_flat, gamma, X, inv, reverse):  # type: ignore[no-untyped-def]  # noqa: E501
    r"""Evaluation sweep over a compact blocked ``P_pi`` (from ``policy_rows``), in place.

    ``X[:S]`` holds ``V``, updated in place; ``X[S:]`` gets the old copy. Inside each block,
    state by state (reversed with ``reverse``), :math:`V(x) \leftarrow (r_\pi(x) + \gamma
    \sum_{y \ne x} P_\pi(x, y) V(y)) / (1 - \gamma P_\pi(x, x))`. Returns
    ``(min, max, n_bad)`` of the change.
    """
    S = r_flat.shape[0]
    X[S:] = X[:S]
    ip, ix, dt = indptr.tolist(), indices.tolist(), data.tolist()
    r, w, x = r_flat.tolist(), inv.tolist(), X.tolist()
    cl, ch, cb = math.inf, -math.inf, 0
    for start, stop in _blocks(S):
        for i in range(stop - 1, start - 1, -1) if reverse else range(start, stop):
            acc = 0.0
            for k in range(ip[i], ip[i + 1]):
                acc += dt[k] * x[ix[k]]
            v = (r[i] + gamma * acc) * w[i]
            d = v - x[i]
            x[i] = v
            cb += not math.isfinite(d)
            cl, ch = min(cl, d), max(ch, d)
    X[:S] = x[:S]
    return cl, ch, cb
