"""Compiled kernels of the bound-guided search (numba, ``cache=True``).

The sawtooth interpolation needs, for every stored point, the smallest ratio of the query
belief to the point's belief over the point's support; the loop exits as soon as it meets a
state outside the query's support, so its cost is well below ``nnz`` of the point set.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["project", "sawtooth_batch"]


@njit(cache=True)
def sawtooth_batch(idx, J, pz, scratch, vc, indptr, indices, data, d, pivot, pval, n):  # type: ignore[no-untyped-def]
    r"""Sawtooth bound at the normalised columns ``J[:, z] / pz[z]`` supported on ``idx``.

    .. math:: U(q) = q \cdot v_c + \min\big(0, \min_i d_i \min_{x \in supp(b_i)}
              q(x) / b_i(x)\big)

    ``scratch`` is an all-zero ``(S,)`` work vector (left all zero). Columns with
    ``pz[z] == 0`` get 0. Cost per column at most ``O(|idx| + nnz(points))``; point ``i``
    is skipped when ``d_i`` times a cheap upper bound on its ratio, the ratio at the state
    ``pivot[i]`` where ``b_i`` is largest (value ``pval[i]``), cannot beat the best so far.
    """
    m, Z = J.shape
    out = np.zeros(Z)
    for z in range(Z):
        if pz[z] <= 0.0:
            continue
        base = 0.0
        for k in range(m):
            v = J[k, z] / pz[z]
            scratch[idx[k]] = v
            base += v * vc[idx[k]]
        best = 0.0
        for i in range(n):
            di = d[i]
            if di * (scratch[pivot[i]] / pval[i]) >= best:
                continue
            c = np.inf
            for k in range(indptr[i], indptr[i + 1]):
                r = scratch[indices[k]] / data[k]
                if r < c:
                    c = r
                    if c <= 0.0:
                        break
            if di * c < best:
                best = di * c
        for k in range(m):
            scratch[idx[k]] = 0.0
        out[z] = base + best
    return out


@njit(cache=True)
def project(idx, J, AT, K):  # type: ignore[no-untyped-def]
    r"""``V[z, k] = \sum_i J[i, z] AT[idx[i], k]`` for ``k < K``, skipping the zeros of ``J``.

    The lower bound (alpha vectors as columns of ``AT``) or the FIB vectors at the
    unnormalised successors ``J[:, z]``: cost ``O(nnz(J) K)``, not ``O(|idx| Z K)``.
    """
    m, Z = J.shape
    out = np.zeros((Z, K))
    for i in range(m):
        row = AT[idx[i]]
        for z in range(Z):
            w = J[i, z]
            if w != 0.0:
                for k in range(K):
                    out[z, k] += w * row[k]
    return out
