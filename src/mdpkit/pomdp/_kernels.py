"""Compiled kernels of the bound-guided search (numba, ``cache=True``).

The sawtooth interpolation needs, for every stored point, the smallest ratio of the query
belief to the point's belief over the point's support; the loop exits as soon as it meets a
state outside the query's support, so its cost is well below ``nnz`` of the point set.
"""

from __future__ import annotations

import numpy as np

from mdpkit._compile import watch
from mdpkit._jit import njit

__all__ = [
    "backup_kernel",
    "dominator_kernel",
    "expand_kernel",
    "fib_sweep",
    "project",
    "sawtooth_batch",
]


@njit(cache=True)
def sawtooth_batch(idx, J, pz, scratch, points):  # type: ignore[no-untyped-def]
    """:func:`_saw` at each normalised column ``J[:, z] / pz[z]`` supported on ``idx``.

    ``points`` is the point set as ``Upper.arrays`` (``_search``) gives it; ``scratch`` is
    an all-zero ``(S,)`` work vector (left all zero). Columns with ``pz[z] == 0`` get 0.
    """
    Z = J.shape[1]
    out = np.zeros(Z)
    for z in range(Z):
        if pz[z] > 0.0:
            out[z] = _saw(idx, J[:, z], pz[z], scratch, points)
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


#: Points combined by one sawtooth query (greedily, each on what the previous ones left).
SAW_ROUNDS = 4


@njit(cache=True)
def _saw(idx, col, scale, scratch, points):  # type: ignore[no-untyped-def]
    r"""Sawtooth value at the belief ``q = col / scale`` supported on ``idx``.

    .. math:: U(q) = q \cdot v_c + \sum_{r} c_r\, d_{i_r}, \qquad
              c_r = \min_{x \in supp(b_{i_r})} \frac{q_r(x)}{b_{i_r}(x)}, \quad
              q_{r+1} = q_r - c_r b_{i_r}

    with :math:`d_i = v_i - b_i \cdot v_c < 0` and :math:`q_1 = q`. Round ``r`` picks the
    point of smallest :math:`c\, d_i` on the residual :math:`q_r`, for at most
    :data:`SAW_ROUNDS` rounds; the first round alone is the sawtooth of Hauskrecht (2000).
    Every residual stays non-negative, so ``q`` is a convex combination of the chosen points
    and the corners, and by convexity of :math:`V^*` the value is an upper bound.

    ``points = (vc, indptr, indices, data, inv, d, head, chain, pval, sig)``: the corner
    values, the points as CSR rows, their reciprocal entries and ``d_i``, the chains and
    pivot values, and the support signatures (``Upper.arrays`` in ``_search``).
    Only the points whose pivot (largest entry) lies in the residual's support can have a
    positive ratio; they are reached through the chains ``head[x]``, ``chain[i]`` of the
    points pivoted at each state, so the others cost nothing. A point whose signature
    ``sig[i]`` (bit ``x mod 64`` set for each state ``x`` of its support) has a bit outside
    the residual's signature has a state outside its support (ratio 0) and is skipped.
    ``inv`` holds the reciprocals of the points' entries ``data``; the scan of a point stops
    once its running ratio can no longer beat the best point so far. ``scratch`` is an
    all-zero ``(S,)`` work vector (left all zero).
    """
    vc, indptr, indices, data, inv, d, head, chain, pval, sig = points
    m = idx.shape[0]
    base = 0.0
    for k in range(m):
        v = col[k] / scale
        scratch[idx[k]] = v
        base += v * vc[idx[k]]
    total = 0.0
    for r in range(SAW_ROUNDS):
        sq = 0
        for k in range(m):
            if scratch[idx[k]] > 0.0:
                sq |= np.int64(1) << (idx[k] & 63)
        out = ~sq
        best = 0.0
        bi = -1
        bc = 0.0
        for j in range(m):
            x = idx[j]
            if scratch[x] <= 0.0:
                continue
            i = head[x]
            while i >= 0:
                di = d[i]
                if (sig[i] & out) == 0 and di * (scratch[x] / pval[i]) < best:
                    c = scratch[x] / pval[i]
                    for k in range(indptr[i], indptr[i + 1]):
                        ratio = scratch[indices[k]] * inv[k]
                        if ratio < c:
                            c = ratio
                            if di * c >= best:
                                break  # c only falls: this point cannot beat the best
                    if di * c < best:
                        best = di * c
                        bi = i
                        bc = c
                i = chain[i]
        if bi < 0:
            break
        total += best
        if r + 1 == SAW_ROUNDS:
            break  # no later round reads the residual
        for k in range(indptr[bi], indptr[bi + 1]):
            share = bc * data[k]
            w = scratch[indices[k]] - share
            scratch[indices[k]] = w if w > 1e-12 * share else 0.0
    for k in range(m):
        scratch[idx[k]] = 0.0
    return base + total


@njit(cache=True)
def _lower(sidx, J, AT, K, buf):  # type: ignore[no-untyped-def]
    """``buf[z, k] = sum_i J[i, z] AT[sidx[i], k]``; returns the argmax and max per column."""
    n, Z = J.shape
    for z in range(Z):
        for k in range(K):
            buf[z, k] = 0.0
    for i in range(n):
        row = AT[sidx[i]]
        for z in range(Z):
            w = J[i, z]
            if w != 0.0:
                for k in range(K):
                    buf[z, k] += w * row[k]
    kb = np.zeros(Z, dtype=np.int64)
    lz = np.empty(Z)
    for z in range(Z):
        bk = 0
        bv = buf[z, 0] if K > 0 else -np.inf
        for k in range(1, K):
            if buf[z, k] > bv:
                bv = buf[z, k]
                bk = k
        kb[z] = bk
        lz[z] = bv
    return kb, lz


@njit(cache=True)
def expand_kernel(  # type: ignore[no-untyped-def]
    idx,
    val,
    Tp,
    Ti,
    Td,
    O,
    R,
    gamma,
    AT,
    K,
    fibT,
    points,
    pred,
    scratch,
    forward,
    prune,
):
    r"""One-step look-ahead at the sparse belief ``(idx, val)`` for every action.

    .. math::

        \tau_{az}(y) = O(y, a, z) \sum_x P(x, a, y)\, b(x), \quad
        Q_L(b, a) = b \cdot r_a + \gamma \sum_z \max_k \tau_{az} \cdot \alpha_k, \quad
        Q_U(b, a) = b \cdot r_a + \gamma \sum_z \min\big(\|\tau_{az}\|_1
        U_{saw}(\tau_{az} / \|\tau_{az}\|_1),\ \max_j \tau_{az} \cdot f_j\big)

    ``Tp, Ti, Td``: the stacked CSR rows ``a S + x`` of the transitions; ``pred`` and
    ``scratch`` are all-zero ``(S,)`` work vectors (left all zero). With ``forward`` the
    lower bound is projected only for the action of largest ``Q_U`` (``QL`` of the others is
    ``-inf``), which is all that a descent step needs.

    Returns ``QL, QU (A,)``, ``PZ, GAP (A, Z)`` (``GAP = U - L`` at each normalised
    successor, 0 where ``PZ = 0``), ``KB (A, Z)`` the vector best at each successor,
    ``ptr (A + 1,)``, ``sidx``, ``J`` (the supports and unnormalised successors of each
    action, stacked), and ``L(b)``, ``U(b)`` at ``b`` itself. With ``prune``, actions are
    projected in decreasing order of ``Q_U``; one whose ``Q_U`` is no larger than the best
    ``Q_L`` so far cannot be the action of the backup and is skipped (its ``QL`` and ``GAP``
    are ``-inf`` and ``inf``). Cost per action ``O(nnz(P_a) + nnz(tau) K)`` over the support
    of ``b``, plus the sawtooth.
    """
    A, S, Z = O.shape
    m = idx.shape[0]
    total = 0
    for a in range(A):
        for j in range(m):
            row = a * S + idx[j]
            total += Tp[row + 1] - Tp[row]
    ptr = np.zeros(A + 1, dtype=np.int64)
    sidx = np.empty(total, dtype=np.int64)
    J = np.empty((total, Z))
    PZ = np.zeros((A, Z))
    LZ = np.full((A, Z), -np.inf)
    UZ = np.zeros((A, Z))
    KB = np.zeros((A, Z), dtype=np.int64)
    QL = np.full(A, -np.inf)
    QU = np.empty(A)
    rb = np.zeros(A)
    nf = fibT.shape[1]
    buf = np.empty((Z, max(K, nf, 1)))
    for a in range(A):
        for j in range(m):
            rb[a] += R[a, idx[j]] * val[j]
    pos = 0
    for a in range(A):
        start = pos
        for j in range(m):
            x = idx[j]
            bx = val[j]
            row = a * S + x
            for q in range(Tp[row], Tp[row + 1]):
                y = Ti[q]
                if pred[y] == 0.0:
                    sidx[pos] = y
                    pos += 1
                pred[y] += bx * Td[q]
        seg = np.sort(sidx[start:pos])
        sidx[start:pos] = seg
        for i in range(start, pos):
            y = sidx[i]
            p = pred[y]
            pred[y] = 0.0
            for z in range(Z):
                J[i, z] = p * O[a, y, z]
                PZ[a, z] += J[i, z]
        ptr[a + 1] = pos
        sa = sidx[start:pos]
        Ja = J[start:pos]
        _, fz = _lower(sa, Ja, fibT, nf, buf)
        saw = sawtooth_batch(sa, Ja, PZ[a], scratch, points)
        qu = 0.0
        for z in range(Z):
            if PZ[a, z] > 0.0:
                UZ[a, z] = min(PZ[a, z] * saw[z], fz[z])
            qu += UZ[a, z]
        QU[a] = rb[a] + gamma * qu
    first = 0
    for a in range(1, A):
        if QU[a] > QU[first]:
            first = a
    order = np.argsort(-QU, kind="mergesort")
    best_ql = -np.inf
    for a in order:
        if forward and a != first:
            continue
        if prune and QU[a] <= best_ql:
            continue  # Q_L(b, a) <= Q_U(b, a) <= max Q_L: a cannot be the backup's action
        sa = sidx[ptr[a] : ptr[a + 1]]
        kb, lz = _lower(sa, J[ptr[a] : ptr[a + 1]], AT, K, buf)
        ql = 0.0
        for z in range(Z):
            if PZ[a, z] > 0.0:
                LZ[a, z] = lz[z]
                KB[a, z] = kb[z]
                ql += lz[z]
            else:
                LZ[a, z] = 0.0
                KB[a, z] = kb[z]
        QL[a] = rb[a] + gamma * ql
        if QL[a] > best_ql:
            best_ql = QL[a]
    GAP = np.zeros((A, Z))
    for a in range(A):
        for z in range(Z):
            if PZ[a, z] > 0.0:
                GAP[a, z] = (UZ[a, z] - LZ[a, z]) / PZ[a, z]
    one = np.empty((m, 1))
    for j in range(m):
        one[j, 0] = val[j]
    _, lself = _lower(idx, one, AT, K, buf)
    _, fself = _lower(idx, one, fibT, nf, buf)
    uself = min(_saw(idx, val, 1.0, scratch, points), fself[0])
    return QL, QU, PZ, GAP, KB, ptr, sidx, J, lself[0], uself


@njit(cache=True)
def backup_kernel(a, kb, Tp, Ti, Td, O, R, gamma, AT):  # type: ignore[no-untyped-def]
    r"""The vector :math:`r_a(x) + \gamma \sum_y P(x, a, y) \sum_z O(y, a, z) \alpha_{k_z}(y)`.

    Cost ``O(nnz(P_a) Z)``.
    """
    A, S, Z = O.shape
    w = np.empty(S)
    for y in range(S):
        s = 0.0
        for z in range(Z):
            s += O[a, y, z] * AT[y, kb[z]]
        w[y] = s
    vec = np.empty(S)
    for x in range(S):
        row = a * S + x
        s = 0.0
        for q in range(Tp[row], Tp[row + 1]):
            s += Td[q] * w[Ti[q]]
        vec[x] = R[a, x] + gamma * s
    return vec


@njit(cache=True)
def fib_sweep(Q, Tp, Ti, Td, O, R, gamma):  # type: ignore[no-untyped-def]
    r"""One fast-informed-bound iteration on ``Q`` of shape ``(A, S)``.

    .. math:: Q(x, a) \leftarrow \min\Big(Q(x, a),\ r(x, a) + \gamma \sum_z \max_{a'}
              \sum_y P(x, a, y) O(y, a, z) Q(y, a')\Big)

    Returns the new ``Q`` and the largest decrease. Cost ``O(A nnz(P) Z A)``.
    """
    A, S, Z = O.shape
    out = np.empty((A, S))
    acc = np.empty((Z, A))
    delta = 0.0
    for a in range(A):
        for x in range(S):
            row = a * S + x
            for z in range(Z):
                for c in range(A):
                    acc[z, c] = 0.0
            for q in range(Tp[row], Tp[row + 1]):
                y = Ti[q]
                p = Td[q]
                for z in range(Z):
                    w = p * O[a, y, z]
                    if w != 0.0:
                        for c in range(A):
                            acc[z, c] += w * Q[c, y]
            s = 0.0
            for z in range(Z):
                best = acc[z, 0]
                for c in range(1, A):
                    if acc[z, c] > best:
                        best = acc[z, c]
                s += best
            v = R[a, x] + gamma * s
            if v < Q[a, x]:
                if Q[a, x] - v > delta:
                    delta = Q[a, x] - v
                out[a, x] = v
            else:
                out[a, x] = Q[a, x]
    return out, delta


@njit(cache=True)
def dominator_kernel(AT, K, total, lo, hi, alias, block):  # type: ignore[no-untyped-def]
    r"""For ``lo <= i < hi``: ``alias[i]`` = the dominator of largest sum, or ``i``.

    Only vectors of the same ``block`` (the observed value of factored vectors; all 0 for
    flat ones) are compared. ``j`` dominates ``i`` when
    :math:`\alpha_j(x) \ge \alpha_i(x)` for every ``x`` and
    ``j`` is ahead of ``i`` (larger sum, or an equal sum and a lower index). Candidates are
    tried only when their sum beats the best dominator so far, and a comparison stops at
    the first state where ``i`` is larger, so the cost is far below ``O(K^2 S)`` in
    practice; first row ``AT[0]`` is contiguous, so most pairs are settled from cache.
    """
    S = AT.shape[0]
    for i in range(lo, hi):
        ti = total[i]
        best = -1
        bt = -np.inf
        for j in range(K):
            tj = total[j]
            if j == i or tj < ti or (tj == ti and j > i) or tj <= bt or block[j] != block[i]:
                continue
            ok = True
            for x in range(S):
                if AT[x, i] > AT[x, j]:
                    ok = False
                    break
            if ok:
                best = j
                bt = tj
        alias[i] = best if best >= 0 else i


watch()  # time numba's compiler, so that compiling is not reported as work
