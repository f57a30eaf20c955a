"""Mixed observability (MOMDP): the search's arrays, kernels and lower bound over ``(x, y)``.

Private to :mod:`mdpkit.pomdp.pointbased`. A state is the pair ``(x, y)`` of a
:class:`~mdpkit.model.Factor`; the agent sees ``x`` of every new state beside the
observation ``z``, so the successors of a belief are indexed by ``(x', z)`` and every belief
the search meets has all its mass on one ``x`` (Ong, Png, Hsu & Lee 2010). Beliefs stay
sparse vectors over the flat states (their support lies in one block), so the sawtooth upper
bound is the flat one: a query only visits points pivoted inside its support, i.e. points
of the same ``x``. The alpha vectors are over ``y`` only: vector ``k`` belongs to ``xk[k]``
and is stored as column ``k`` of ``AT`` of shape ``(Y, K)``; a query at ``x`` scans only
the vectors of ``x`` (``members[x]``).
"""

from __future__ import annotations

import math
import time
import weakref
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numba import njit

from mdpkit._typing import FloatArray, IntArray
from mdpkit._validate import require_pomdp
from mdpkit.model import POMDP, Factor
from mdpkit.pomdp._kernels import _lower, _saw, dominator_kernel, sawtooth_batch
from mdpkit.pomdp._search import DOMINANCE_BLOCK, DOMINANCE_LIMIT, GROW_ENTRIES, _grow
from mdpkit.pomdp._sparse import sparse_arrays

__all__ = [
    "FExpansion",
    "FLower",
    "FactoredArrays",
    "expand_factored",
    "factored_arrays",
    "observed_partition",
]


@dataclass(frozen=True)
class FactoredArrays:
    """The sparse arrays of a POMDP with a factor, each row's entries sorted by ``(x', y')``.

    ``indptr, indices, data``: rows ``a S + s`` of the transitions; ``O (A, S, Z)``,
    ``R (A, S)``, ``gamma``; ``fx, fy (S,)`` and ``states (X, Y)`` of the factor; ``width``:
    the most ``(x', z)`` successors one action can have from one ``x`` (the successor
    record of a vector).
    """

    indptr: IntArray
    indices: IntArray
    data: FloatArray
    O: FloatArray
    R: FloatArray
    gamma: float
    fx: IntArray
    fy: IntArray
    states: IntArray
    width: int


_CACHE: weakref.WeakKeyDictionary[POMDP, FactoredArrays] = weakref.WeakKeyDictionary()


def factored_arrays(pomdp: POMDP) -> FactoredArrays:
    """The :class:`FactoredArrays` of a POMDP with a factor (cached; ``O(nnz log nnz)``)."""
    hit = _CACHE.get(pomdp)
    if hit is not None:
        return hit
    f = pomdp.factor
    assert f is not None
    m = sparse_arrays(pomdp)
    S = pomdp.n_states
    A = pomdp.n_actions
    rows = np.repeat(np.arange(A * S, dtype=np.int64), np.diff(m.indptr))
    key = f.x[m.indices] * f.n_y + f.y[m.indices]
    order = np.lexsort((key, rows))
    indices = np.ascontiguousarray(m.indices[order])
    data = np.ascontiguousarray(m.data[order])
    # distinct x' per (a, x): the groups of one action's successors from a block
    trip = np.unique(np.stack([rows // S, f.x[rows % S], f.x[indices]]), axis=1)
    _, counts = np.unique(trip[0] * f.n_x + trip[1], return_counts=True)
    width = int(counts.max()) * pomdp.n_observations if counts.size else 1
    for arr in (indices, data):
        arr.flags.writeable = False
    out = FactoredArrays(
        m.indptr, indices, data, m.O, m.R, m.gamma, f.x, f.y, f.states, max(width, 1)
    )
    _CACHE[pomdp] = out
    return out


@njit(cache=True)
def _lower_f(sidx, J, fy, AT, mem, cnt, buf):  # type: ignore[no-untyped-def]
    """``max_{k in mem[:cnt]} sum_i J[i, z] AT[fy[sidx[i]], k]`` per column: (argmax k, max)."""
    n, Z = J.shape
    for z in range(Z):
        for kk in range(cnt):
            buf[z, kk] = 0.0
    for i in range(n):
        row = AT[fy[sidx[i]]]
        for z in range(Z):
            w = J[i, z]
            if w != 0.0:
                for kk in range(cnt):
                    buf[z, kk] += w * row[mem[kk]]
    kb = np.zeros(Z, dtype=np.int64)
    lz = np.empty(Z)
    for z in range(Z):
        bk = 0
        bv = buf[z, 0] if cnt > 0 else -np.inf
        for kk in range(1, cnt):
            if buf[z, kk] > bv:
                bv = buf[z, kk]
                bk = kk
        kb[z] = mem[bk] if cnt > 0 else 0
        lz[z] = bv
    return kb, lz


@njit(cache=True)
def expand_f(  # type: ignore[no-untyped-def]
    idx,
    val,
    Tp,
    Ti,
    Td,
    O,
    R,
    gamma,
    fx,
    fy,
    AT,
    members,
    mcount,
    fibT,
    points,
    pred,
    scratch,
    forward,
    prune,
):
    r"""The look-ahead of ``expand_kernel`` with successors indexed by ``(x', z)``.

    .. math:: \tau_{a x' z}(y') = O(y', a, z) \sum_s P(s, a, (x', y'))\, b(s)

    Each action's predicted states are sorted by ``(x', y')``; a run of one ``x'`` is a
    group ``g`` (``gx[g]``, rows ``gstart[g] : gstart[g+1]`` of ``sidx, J``), and the
    successor ``(g, z)`` is the column ``J[rows, z]``. Lower values scan only the vectors
    of ``x'``. Returns ``QL, QU (A,)``, ``PZ, GAP, KB (G, Z)``, ``agp (A + 1,)`` (groups of
    each action), ``gstart (G + 1,)``, ``gx (G,)``, ``sidx``, ``J``, ``L(b)``, ``U(b)``.
    """
    A, S, Z = O.shape
    Y = AT.shape[0]
    m = idx.shape[0]
    total = 0
    for a in range(A):
        for j in range(m):
            row = a * S + idx[j]
            total += Tp[row + 1] - Tp[row]
    sidx = np.empty(total, dtype=np.int64)
    J = np.empty((total, Z))
    gstart = np.empty(total + 1, dtype=np.int64)
    gx = np.empty(max(total, 1), dtype=np.int64)
    agp = np.zeros(A + 1, dtype=np.int64)
    rb = np.zeros(A)
    for a in range(A):
        for j in range(m):
            rb[a] += R[a, idx[j]] * val[j]
    pos = 0
    ng = 0
    for a in range(A):
        start = pos
        for j in range(m):
            row = a * S + idx[j]
            for q in range(Tp[row], Tp[row + 1]):
                y = Ti[q]
                if pred[y] == 0.0:
                    sidx[pos] = y
                    pos += 1
                pred[y] += val[j] * Td[q]
        seg = sidx[start:pos].copy()
        keys = fx[seg] * Y + fy[seg]
        order = np.argsort(keys)
        for i in range(pos - start):
            sidx[start + i] = seg[order[i]]
        for i in range(start, pos):
            y = sidx[i]
            p = pred[y]
            pred[y] = 0.0
            for z in range(Z):
                J[i, z] = p * O[a, y, z]
            if i == start or fx[y] != fx[sidx[i - 1]]:
                gstart[ng] = i
                gx[ng] = fx[y]
                ng += 1
        agp[a + 1] = ng
    gstart[ng] = pos
    PZ = np.zeros((ng, Z))
    UZ = np.zeros((ng, Z))
    LZ = np.full((ng, Z), -np.inf)
    KB = np.zeros((ng, Z), dtype=np.int64)
    QL = np.full(A, -np.inf)
    QU = np.empty(A)
    nf = fibT.shape[1]
    buf = np.empty((Z, max(members.shape[1], nf, 1)))
    for a in range(A):
        qu = 0.0
        for g in range(agp[a], agp[a + 1]):
            lo, hi = gstart[g], gstart[g + 1]
            for i in range(lo, hi):
                for z in range(Z):
                    PZ[g, z] += J[i, z]
            sa = sidx[lo:hi]
            Ja = J[lo:hi]
            _, fz = _lower(sa, Ja, fibT, nf, buf)
            saw = sawtooth_batch(sa, Ja, PZ[g], scratch, points)
            for z in range(Z):
                if PZ[g, z] > 0.0:
                    UZ[g, z] = min(PZ[g, z] * saw[z], fz[z])
                qu += UZ[g, z]
        QU[a] = rb[a] + gamma * qu
    first = 0
    for a in range(1, A):
        if QU[a] > QU[first]:
            first = a
    best_ql = -np.inf
    for a in np.argsort(-QU, kind="mergesort"):
        if forward and a != first:
            continue
        if prune and QU[a] <= best_ql:
            continue
        ql = 0.0
        for g in range(agp[a], agp[a + 1]):
            lo, hi = gstart[g], gstart[g + 1]
            x = gx[g]
            kb, lz = _lower_f(sidx[lo:hi], J[lo:hi], fy, AT, members[x], mcount[x], buf)
            for z in range(Z):
                KB[g, z] = kb[z]
                if PZ[g, z] > 0.0:
                    LZ[g, z] = lz[z]
                    ql += lz[z]
                else:
                    LZ[g, z] = 0.0
        QL[a] = rb[a] + gamma * ql
        if QL[a] > best_ql:
            best_ql = QL[a]
    GAP = np.zeros((ng, Z))
    for g in range(ng):
        for z in range(Z):
            if PZ[g, z] > 0.0:
                GAP[g, z] = (UZ[g, z] - LZ[g, z]) / PZ[g, z]
    one = np.empty((m, 1))
    for j in range(m):
        one[j, 0] = val[j]
    x0 = fx[idx[0]]
    _, lself = _lower_f(idx, one, fy, AT, members[x0], mcount[x0], buf)
    _, fself = _lower(idx, one, fibT, nf, buf)
    uself = min(_saw(idx, val, 1.0, scratch, points), fself[0])
    return QL, QU, PZ, GAP, KB, agp, gstart[: ng + 1], gx[:ng], sidx, J, lself[0], uself


@njit(cache=True)
def backup_f(a, x, table, Tp, Ti, Td, O, R, gamma, fx, fy, states, AT):  # type: ignore[no-untyped-def]
    r"""The vector over ``y`` of "do ``a`` at ``x``, then plan ``table[x', z]``".

    .. math:: \alpha(y) = r((x, y), a) + \gamma \sum_{s'} P((x, y), a, s')
              \sum_z O(s', a, z)\, \alpha_{table[x(s'), z]}(y(s'))

    Entries ``y`` that ``x`` lacks (``states[x, y] = -1``) are 0. Cost ``O(nnz(P_a) Z)``
    over the block.
    """
    A, S, Z = O.shape
    Y = states.shape[1]
    vec = np.zeros(Y)
    for y in range(Y):
        s = states[x, y]
        if s < 0:
            continue
        row = a * S + s
        acc = 0.0
        for q in range(Tp[row], Tp[row + 1]):
            t = Ti[q]
            w = 0.0
            for z in range(Z):
                w += O[a, t, z] * AT[fy[t], table[fx[t], z]]
            acc += Td[q] * w
        vec[y] = R[a, s] + gamma * acc
    return vec


@njit(cache=True)
def fib_sweep_f(Q, Tp, Ti, Td, O, R, gamma, fx):  # type: ignore[no-untyped-def]
    r"""One fast-informed-bound iteration with observation ``(x', z)``, ``Q`` of shape ``(A, S)``.

    .. math:: Q(s, a) \leftarrow \min\Big(Q(s, a),\ r(s, a) + \gamma \sum_{x', z} \max_{a'}
              \sum_{s' \in x'} P(s, a, s') O(s', a, z) Q(s', a')\Big)

    The entries of each row are sorted by ``x'``, so each run of one ``x'`` is summed on its
    own. Returns the new ``Q`` and the largest decrease. Cost ``O(A nnz(P) Z A)``.
    """
    A, S, Z = O.shape
    out = np.empty((A, S))
    acc = np.zeros((Z, A))
    delta = 0.0
    for a in range(A):
        for x in range(S):
            row = a * S + x
            s = 0.0
            lo, hi = Tp[row], Tp[row + 1]
            for q in range(lo, hi):
                y = Ti[q]
                p = Td[q]
                for z in range(Z):
                    w = p * O[a, y, z]
                    if w != 0.0:
                        for c in range(A):
                            acc[z, c] += w * Q[c, y]
                if q + 1 == hi or fx[Ti[q + 1]] != fx[y]:
                    for z in range(Z):
                        best = acc[z, 0]
                        for c in range(A):
                            if acc[z, c] > best:
                                best = acc[z, c]
                            acc[z, c] = 0.0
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
def best_points_f(indptr, indices, data, n, fx, fy, AT, members, mcount):  # type: ignore[no-untyped-def]
    """For each of ``n`` sparse beliefs (CSR rows), the vector of its ``x`` best there."""
    out = np.zeros(n, dtype=np.int64)
    for i in range(n):
        lo, hi = indptr[i], indptr[i + 1]
        if hi == lo:
            continue
        x = fx[indices[lo]]
        bv = -np.inf
        for kk in range(mcount[x]):
            k = members[x, kk]
            v = 0.0
            for q in range(lo, hi):
                v += data[q] * AT[fy[indices[q]], k]
            if v > bv:
                bv = v
                out[i] = k
    return out


@dataclass
class FLower:
    """Factored alpha vectors: column ``k`` of ``AT (Y, cap)`` is over ``y`` at ``xk[k]``.

    ``succ[k]`` lists the vectors the plan of ``k`` continues with (``-1`` padded); the
    first ``base`` vectors (the blind plans at each ``x``) are never pruned and continue
    with themselves, and ``default[x]`` is the one a backup uses for an ``(x', z)`` the
    belief does not reach.
    """

    AT: FloatArray
    xk: IntArray
    acts: IntArray
    succ: IntArray
    k: int
    members: IntArray
    mcount: IntArray
    base: int
    default: IntArray
    fx: IntArray
    fy: IntArray

    @classmethod
    def start(cls, blind: FloatArray, f: Factor, width: int) -> FLower:
        """The blind vectors ``(A, S)`` cut into one vector per ``(x, a)``."""
        A = blind.shape[0]
        K = f.n_x * A
        cap = max(64, 2 * K)
        AT = np.zeros((f.n_y, cap))
        ok = f.states >= 0
        for x in range(f.n_x):
            for a in range(A):
                col = np.where(ok[x], blind[a, np.maximum(f.states[x], 0)], 0.0)
                AT[:, x * A + a] = col
        xk = np.zeros(cap, dtype=np.int64)
        xk[:K] = np.repeat(np.arange(f.n_x), A)
        acts = np.zeros(cap, dtype=np.int64)
        acts[:K] = np.tile(np.arange(A), f.n_x)
        succ = np.full((cap, width), -1, dtype=np.int64)
        means = AT[:, :K].sum(axis=0).reshape(f.n_x, A)
        default = np.arange(f.n_x) * A + means.argmax(axis=1)
        lo = cls(AT, xk, acts, succ, K, np.zeros((f.n_x, 0), dtype=np.int64),
                 np.zeros(f.n_x, dtype=np.int64), K, default, f.x, f.y)  # fmt: skip
        lo._index()
        return lo

    def _index(self) -> None:
        """Rebuild ``members[x]``: the vectors of each ``x`` in index order."""
        X = self.mcount.shape[0]
        xs = self.xk[: self.k]
        counts = np.bincount(xs, minlength=X)
        mem = np.zeros((X, max(16, 2 * int(counts.max(initial=1)))), dtype=np.int64)
        order = np.argsort(xs, kind="stable")
        starts = np.concatenate(([0], np.cumsum(counts)[:-1]))
        rank = np.arange(self.k) - np.repeat(starts, counts)
        mem[xs[order], rank] = order
        self.members, self.mcount = mem, counts.astype(np.int64)

    def add(self, vec: FloatArray, act: int, x: int, succ: IntArray) -> None:
        """Append one vector of ``x`` with its successors (amortised ``O(Y)``)."""
        most = max(64, GROW_ENTRIES // self.AT.shape[0])
        self.AT = _grow(self.AT, self.k + 1, axis=1, most=most)
        self.xk = _grow(self.xk, self.k + 1)
        self.acts = _grow(self.acts, self.k + 1)
        if self.succ.shape[0] < self.k + 1:
            grown = np.full((max(self.k + 1, 2 * self.succ.shape[0]), self.succ.shape[1]), -1)
            grown[: self.succ.shape[0]] = self.succ
            self.succ = grown
        k = self.k
        self.AT[:, k] = vec
        self.xk[k], self.acts[k] = x, act
        self.succ[k] = -1
        self.succ[k, : succ.shape[0]] = succ
        c = int(self.mcount[x])
        if c >= self.members.shape[1]:
            wider = np.zeros((self.members.shape[0], 2 * self.members.shape[1]), dtype=np.int64)
            wider[:, : self.members.shape[1]] = self.members
            self.members = wider
        self.members[x, c] = k
        self.mcount[x] = c + 1
        self.k = k + 1

    def at(self, idx: IntArray, val: FloatArray) -> float:
        """``max_{k: xk = x} b . alpha_k`` at a belief of one ``x``: cost ``O(K_x |idx|)``."""
        x = int(self.fx[idx[0]])
        buf = np.empty((1, max(self.members.shape[1], 1)))
        _, lz = _lower_f(idx, val[:, None], self.fy, self.AT, self.members[x], self.mcount[x], buf)
        return float(lz[0])

    def add_backup(self, m: FactoredArrays, ex: FExpansion, a: int) -> None:
        """Append the backup of action ``a`` at the expanded belief."""
        Z = ex.PZ.shape[1]
        table = np.repeat(self.default[:, None], Z, axis=1)
        groups = slice(int(ex.agp[a]), int(ex.agp[a + 1]))
        table[ex.gx[groups]] = ex.KB[groups]
        vec = backup_f(a, ex.x, table, m.indptr, m.indices, m.data, m.O, m.R, m.gamma,
                       m.fx, m.fy, m.states, self.AT)  # fmt: skip
        self.add(vec, a, ex.x, ex.KB[groups].ravel())

    def best_at(self, pts: tuple[IntArray, IntArray, FloatArray, int]) -> IntArray:
        """The vector best at each of the CSR beliefs ``(indptr, indices, data, n)``."""
        ip, ix, dt, n = pts
        out: IntArray = best_points_f(ip, ix, dt, n, self.fx, self.fy, self.AT,
                                      self.members, self.mcount)  # fmt: skip
        return out

    def keep(self, used: IntArray, deadline: float = math.inf) -> None:
        """Keep the base vectors, ``used`` and their successors; dominance within each ``x``."""
        K = self.k
        if K * K <= DOMINANCE_LIMIT:
            total = self.AT[:, :K].sum(axis=0)
            alias = np.arange(K)
            for s in range(0, K, DOMINANCE_BLOCK):
                if time.perf_counter() > deadline:
                    break
                dominator_kernel(self.AT, K, total, s, min(K, s + DOMINANCE_BLOCK), alias,
                                 self.xk)  # fmt: skip
            while not np.array_equal(alias[alias], alias):
                alias = alias[alias]
            alias[: self.base] = np.arange(self.base)  # plans continue with themselves
            used = alias[used]
            s_ = self.succ[:K]
            self.succ[:K] = np.where(s_ >= 0, alias[np.maximum(s_, 0)], -1)
        mark = np.zeros(K, dtype=bool)
        front = np.unique(np.concatenate([np.arange(self.base), used]))
        while front.size:
            mark[front] = True
            nxt = self.succ[front].ravel()
            nxt = np.unique(nxt[nxt >= 0])
            front = nxt[~mark[nxt]]
        keep = np.flatnonzero(mark)
        new = np.full(K, -1, dtype=np.int64)
        new[keep] = np.arange(keep.size)
        n = keep.size
        step = max(1, GROW_ENTRIES // self.AT.shape[0])
        for s in range(0, n, step):
            e = min(n, s + step)
            self.AT[:, s:e] = self.AT[:, keep[s:e]]
        self.xk[:n] = self.xk[keep]
        self.acts[:n] = self.acts[keep]
        kept = self.succ[keep]
        self.succ[:n] = np.where(kept >= 0, new[np.maximum(kept, 0)], -1)
        self.k = n
        self._index()

    def alphas(self) -> tuple[FloatArray, IntArray, IntArray]:
        """The vectors ``(K, Y)`` (a view), and copies of their actions and ``x``."""
        vecs: FloatArray = self.AT[:, : self.k].T
        return vecs, self.acts[: self.k].copy(), self.xk[: self.k].copy()


@dataclass
class FExpansion:
    """One node's successors, indexed by ``(group, z)`` (see :func:`expand_f`)."""

    QL: FloatArray
    QU: FloatArray
    PZ: FloatArray
    GAP: FloatArray
    KB: IntArray
    agp: IntArray
    gstart: IntArray
    gx: IntArray
    sidx: IntArray
    J: FloatArray
    lower: float
    upper: float
    x: int

    def pz_a(self, a: int) -> FloatArray:
        """``P(x', z | b, a)`` of the successors of ``a`` (flattened ``(group, z)``)."""
        out: FloatArray = self.PZ[self.agp[a] : self.agp[a + 1]].ravel()
        return out

    def gap_a(self, a: int) -> FloatArray:
        """``U - L`` at the normalised successors of ``a``."""
        out: FloatArray = self.GAP[self.agp[a] : self.agp[a + 1]].ravel()
        return out

    def successor(self, a: int, j: int) -> tuple[IntArray, FloatArray]:
        """The normalised successor ``j`` of action ``a`` as ``(support, values)``."""
        Z = self.PZ.shape[1]
        g, z = int(self.agp[a]) + j // Z, j % Z
        lo, hi = int(self.gstart[g]), int(self.gstart[g + 1])
        col = self.J[lo:hi, z]
        keep = col > 0.0
        return self.sidx[lo:hi][keep], col[keep] / self.PZ[g, z]


def expand_factored(
    m: FactoredArrays,
    lo: FLower,
    up: object,
    idx: IntArray,
    val: FloatArray,
    *,
    forward: bool = False,
    prune: bool = True,
) -> FExpansion:
    """:func:`expand_f` at the sparse belief ``(idx, val)`` (all of it on one ``x``)."""
    out = expand_f(idx, val, m.indptr, m.indices, m.data, m.O, m.R, m.gamma, m.fx, m.fy,
                   lo.AT, lo.members, lo.mcount, up.fibT, up.arrays, up.work,  # type: ignore[attr-defined]
                   up.scratch, forward, prune)  # type: ignore[attr-defined]  # fmt: skip
    QL, QU, PZ, GAP, KB, agp, gstart, gx, sidx, J, lself, uself = out
    return FExpansion(QL, QU, PZ, GAP, KB, agp, gstart, gx, sidx, J, float(lself),
                      float(uself), int(m.fx[idx[0]]))  # fmt: skip


def observed_partition(pomdp: POMDP) -> IntArray | None:
    r"""The finest state partition that every observation reveals, or ``None``.

    States ``s`` and ``s'`` share a block when some observation can follow both
    (:math:`O(s, a, z) > 0` and :math:`O(s', a, z) > 0` for one ``(a, z)``), and the blocks
    are the connected components of that relation. So each observation names the block
    of the new state: the blocks are a fully observed factor, and
    ``POMDP(p.mdp, p.O, start=p.start, observed=observed_partition(p))`` is the same
    problem with mixed observability (its start belief should lie in one block).

    Parameters
    ----------
    pomdp : POMDP

    Returns
    -------
    (S,) int array or None
        The block of each state, numbered in the order of their first state; ``None`` when
        there is only one block.

    Notes
    -----
    Cost ``O(S A Z)``: one connected-components pass over the bipartite graph of states
    and observations.

    Examples
    --------
    >>> import numpy as np, mdpkit
    >>> P = np.full((4, 1, 4), 0.25)
    >>> O = np.array([[[1, 0, 0]], [[0, .5, .5]], [[0, 1, 0]], [[1, 0, 0]]])
    >>> observed_partition(mdpkit.POMDP(mdpkit.MDP(P, np.zeros((4, 1)), 0.9), O))
    array([0, 1, 1, 0])
    """
    from scipy.sparse import csgraph

    S, A, Z = require_pomdp(pomdp).O.shape
    rows, cols = np.nonzero(pomdp.O.reshape(S, A * Z) > 0)
    n = S + A * Z
    graph = sp.coo_array((np.ones(rows.size), (rows, S + cols)), shape=(n, n))
    _, labels = csgraph.connected_components(graph, directed=False)
    lab = labels[:S]
    _, first, inverse = np.unique(lab, return_index=True, return_inverse=True)
    if first.size <= 1:
        return None
    rank = np.empty(first.size, dtype=np.int64)
    rank[np.argsort(first)] = np.arange(first.size)
    out: IntArray = rank[inverse]
    return out
