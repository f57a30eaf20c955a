"""Working state of the bound-guided search: the growable lower and upper bounds.

Private to :mod:`mdpkit.pomdp.pointbased`. The lower bound is a set of alpha vectors
stored column-wise, ``AT[:, k]``, so that gathering the rows of a belief's support is
contiguous; the upper bound is a sawtooth point set stored as growable CSR arrays.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from mdpkit._typing import FloatArray, IntArray
from mdpkit.pomdp._kernels import (
    backup_kernel,
    dominator_kernel,
    expand_kernel,
    project,
    sawtooth_batch,
)
from mdpkit.pomdp._sparse import SparseArrays

__all__ = ["Expansion", "Lower", "Upper", "expand"]

#: Entries (floats) by which the vector array grows at most at once, and the block size of
#: its in-place compaction: bounds the transient memory to ``8 GROW_ENTRIES`` bytes.
GROW_ENTRIES = 16_000_000
#: Largest ``K^2`` for which pruning also removes pointwise-dominated vectors.
DOMINANCE_LIMIT = 4e8
#: Vectors whose dominators are sought in one compiled call (the deadline is checked
#: between calls).
DOMINANCE_BLOCK = 256


def _grow(a: np.ndarray, size: int, axis: int = 0, most: int | None = None) -> np.ndarray:
    """``a`` with room for ``size`` entries along ``axis`` (zero-filled).

    The capacity doubles, or grows by at most ``most`` entries when that is given (the old
    and new arrays coexist during the copy, so large arrays grow in bounded steps).
    """
    if a.shape[axis] >= size:
        return a
    shape = list(a.shape)
    step = a.shape[axis] if most is None else min(a.shape[axis], most)
    shape[axis] = max(size, a.shape[axis] + step)
    out = np.zeros(shape, dtype=a.dtype)
    out[tuple(slice(0, n) for n in a.shape)] = a
    return out


@dataclass
class Lower:
    """Alpha vectors ``AT[:, :k]`` with their first actions; ``max_k b . alpha_k <= V*(b)``.

    ``succ[k, z]`` is the vector the plan of ``k`` follows after observing ``z``. Pruning
    keeps every successor of a kept vector, so the greedy rule of the set earns at least
    ``max_k b . alpha_k`` (each vector's plan stays executable).
    """

    AT: FloatArray
    acts: IntArray
    succ: IntArray
    k: int

    @classmethod
    def start(cls, alphas: FloatArray, acts: IntArray, n_obs: int) -> Lower:
        """A set of plans that repeat their own vector (the blind policies)."""
        K = alphas.shape[0]
        cap = max(64, 2 * K)
        AT = np.zeros((alphas.shape[1], cap))
        AT[:, :K] = alphas.T
        succ = np.zeros((cap, n_obs), dtype=np.int64)
        succ[:K] = np.arange(K)[:, None]
        return cls(AT=AT, acts=_grow(np.asarray(acts, dtype=np.int64), cap), succ=succ, k=K)

    def add(self, vec: FloatArray, act: int, succ: IntArray) -> None:
        """Append one vector and its successors (cost ``O(S)``, amortised)."""
        self.AT = _grow(self.AT, self.k + 1, axis=1, most=max(64, GROW_ENTRIES // self.AT.shape[0]))
        self.acts = _grow(self.acts, self.k + 1)
        self.succ = _grow(self.succ, self.k + 1)
        self.AT[:, self.k] = vec
        self.acts[self.k] = act
        self.succ[self.k] = succ
        self.k += 1

    def at(self, idx: IntArray, val: FloatArray) -> float:
        """``max_k b . alpha_k`` for the sparse belief ``(idx, val)``: cost ``O(K |idx|)``."""
        return float(project(idx, val[:, None], self.AT, self.k).max())

    def dominators(self, deadline: float = math.inf) -> IntArray:
        """For each vector, itself or a vector at least as large in every state.

        Ties go to the larger sum, then the lower index, so the map has no cycles. Compiled
        (:func:`dominator_kernel`), in blocks; past ``deadline`` the remaining vectors map
        to themselves. Worst case ``O(K^2 S)``; chains are resolved by chasing the map.
        """
        K = self.k
        total = self.AT[:, :K].sum(axis=0)
        alias = np.arange(K)
        block = np.zeros(K, dtype=np.int64)
        for s in range(0, K, DOMINANCE_BLOCK):
            if time.perf_counter() > deadline:
                break
            dominator_kernel(self.AT, K, total, s, min(K, s + DOMINANCE_BLOCK), alias, block)
        while True:
            nxt = alias[alias]
            if np.array_equal(nxt, alias):
                return alias
            alias = nxt

    def keep(self, used: IntArray, deadline: float = math.inf) -> None:
        """Keep the vectors ``used`` and, transitively, their successors (cost ``O(K Z)``).

        On sets with ``K^2`` below :data:`DOMINANCE_LIMIT` every reference to a
        pointwise-dominated vector first moves to its dominator, whose plan is worth at
        least as much everywhere, so dominated vectors drop out too.
        """
        if self.k * self.k <= DOMINANCE_LIMIT:
            alias = self.dominators(deadline)
            used = alias[used]
            self.succ[: self.k] = alias[self.succ[: self.k]]
        mark = np.zeros(self.k, dtype=bool)
        front = np.unique(used)
        while front.size:
            mark[front] = True
            nxt = np.unique(self.succ[front].ravel())
            front = nxt[~mark[nxt]]
        keep = np.flatnonzero(mark)
        new = np.full(self.k, -1, dtype=np.int64)
        new[keep] = np.arange(keep.size)
        n = keep.size
        # in place, in column blocks: keep is increasing, so keep[j] >= j and no column is
        # overwritten before it is read; each block is copied out before it is written
        step = max(1, GROW_ENTRIES // self.AT.shape[0])
        for s in range(0, n, step):
            e = min(n, s + step)
            self.AT[:, s:e] = self.AT[:, keep[s:e]]
        self.acts[:n] = self.acts[keep]
        self.succ[:n] = new[self.succ[keep]]
        self.k = n

    def add_backup(self, m: SparseArrays, ex: Expansion, a: int) -> None:
        """Append the backup of action ``a`` at the expanded belief (:func:`backup_vector`)."""
        self.add(backup_vector(m, self, a, ex.best[a]), a, ex.best[a])

    def alphas(self) -> tuple[FloatArray, IntArray]:
        """The vectors ``(K, S)`` and a copy of the actions ``(K,)``.

        The vectors are a transposed view of the store, so a large run does not copy its
        ``S K`` floats at the end.
        """
        vecs: FloatArray = self.AT[:, : self.k].T
        return vecs, self.acts[: self.k].copy()


@dataclass
class Upper:
    r"""Sawtooth upper bound: corner values ``vc`` and points ``(b_i, v_i)``, plus FIB vectors.

    :math:`U(b) = \min\big(\max_a b \cdot f_a,\ b \cdot v_c + \sum_r c_r d_{i_r}\big)`
    with :math:`d_i = v_i - b_i \cdot v_c`: up to ``SAW_ROUNDS`` points, each the one of
    largest decrease :math:`c_r |d_{i_r}|` on what the previous ones left of ``b`` (one round
    is the sawtooth of Hauskrecht 2000; see ``_kernels._saw``). Points are stored as CSR
    arrays (memory ``O(nnz)``).
    """

    vc: FloatArray
    fibT: FloatArray
    indptr: IntArray = field(default_factory=lambda: np.zeros(257, dtype=np.int64))
    indices: IntArray = field(default_factory=lambda: np.zeros(1024, dtype=np.int64))
    data: FloatArray = field(default_factory=lambda: np.zeros(1024))
    inv: FloatArray = field(default_factory=lambda: np.zeros(1024))
    d: FloatArray = field(default_factory=lambda: np.zeros(256))
    v: FloatArray = field(default_factory=lambda: np.zeros(256))
    pval: FloatArray = field(default_factory=lambda: np.ones(256))
    chain: IntArray = field(default_factory=lambda: np.full(256, -1, dtype=np.int64))
    sig: IntArray = field(default_factory=lambda: np.zeros(256, dtype=np.int64))
    head: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    n: int = 0
    index: dict[bytes, int] = field(default_factory=dict)
    scratch: FloatArray = field(default_factory=lambda: np.zeros(0))
    work: FloatArray = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self) -> None:
        self.scratch = np.zeros(self.vc.shape[0])
        self.work = np.zeros(self.vc.shape[0])
        self.head = np.full(self.vc.shape[0], -1, dtype=np.int64)

    @property
    def arrays(self) -> tuple[np.ndarray, ...]:
        """The point set as the compiled sawtooth takes it (``_kernels._saw``)."""
        return (
            self.vc,
            self.indptr,
            self.indices,
            self.data,
            self.inv,
            self.d,
            self.head,
            self.chain,
            self.pval,
            self.sig,
        )

    def batch(self, idx: IntArray, J: FloatArray, pz: FloatArray) -> FloatArray:
        """``pz[z] U(J[:, z] / pz[z])`` for each column: the unnormalised upper bound."""
        saw = sawtooth_batch(idx, J, pz, self.scratch, self.arrays)
        fib = project(idx, J, self.fibT, self.fibT.shape[1]).max(axis=1)
        out: FloatArray = np.minimum(saw * pz, fib)
        return out

    def at(self, idx: IntArray, val: FloatArray) -> float:
        """``U(b)`` for the sparse belief ``(idx, val)``."""
        return float(self.batch(idx, val[:, None], np.ones(1))[0])

    def update(self, idx: IntArray, val: FloatArray, value: float) -> None:
        """Lower the point value at ``b`` to ``value`` (a new point unless ``b`` is stored)."""
        key = idx.tobytes() + val.tobytes()
        i = self.index.get(key)
        dv = value - float(val @ self.vc[idx])
        if i is not None:
            if value < self.v[i]:
                self.v[i] = value
                self.d[i] = dv
            return
        if dv >= 0.0:
            return  # no better than the corners: the point would never bind
        i, start = self.n, int(self.indptr[self.n])
        end = start + idx.shape[0]
        self.indptr = _grow(self.indptr, i + 2)
        self.indices = _grow(self.indices, end)
        self.data = _grow(self.data, end)
        self.inv = _grow(self.inv, end)
        self.d = _grow(self.d, i + 1)
        self.v = _grow(self.v, i + 1)
        self.pval = _grow(self.pval, i + 1)
        self.chain = _grow(self.chain, i + 1)
        self.sig = _grow(self.sig, i + 1)
        j = int(val.argmax())
        self.pval[i] = val[j]
        self.chain[i] = self.head[idx[j]]
        self.head[idx[j]] = i
        bits = np.unique(idx & 63)
        self.sig[i] = int(np.bitwise_or.reduce(np.left_shift(np.int64(1), bits)))
        self.indices[start:end] = idx
        self.data[start:end] = val
        self.inv[start:end] = 1.0 / np.maximum(val, 1e-300)  # finite, so 0 * inv == 0
        self.indptr[i + 1] = end
        self.d[i] = dv
        self.v[i] = value
        self.index[key] = i
        self.n += 1

    def lower_corner(self, x: int, value: float) -> None:
        """Lower the corner value ``vc[x]`` and refresh every ``d_i`` (cost ``O(nnz)``)."""
        if value >= self.vc[x]:
            return
        self.vc[x] = value
        n = self.n
        rows = np.repeat(np.arange(n), np.diff(self.indptr[: n + 1]))
        dots = np.bincount(rows, self.data[: self.nnz] * self.vc[self.indices[: self.nnz]], n)
        self.d[:n] = self.v[:n] - dots

    @property
    def nnz(self) -> int:
        """Stored belief entries."""
        return int(self.indptr[self.n])


@dataclass
class Expansion:
    """Everything one node of the search needs about its ``A Z`` successors.

    ``QL[a]``, ``QU[a]``: lower and upper one-step look-ahead values (``QL`` is ``-inf``
    for the actions a forward expansion skipped); ``pz[a, z]``,
    ``gapz[a, z] = U(b^{az}) - L(b^{az})``; ``best[a]``: the vector best at each successor;
    ``succ[a] = (idx, J)``: the support and unnormalised successors of action ``a``;
    ``lower``, ``upper``: ``L(b)`` and ``U(b)`` at the expanded belief itself.
    """

    QL: FloatArray
    QU: FloatArray
    pz: FloatArray
    gapz: FloatArray
    KB: IntArray
    ptr: IntArray
    sidx: IntArray
    J: FloatArray
    lower: float
    upper: float

    @property
    def best(self) -> IntArray:
        """``(A, Z)``: the vector best at each successor."""
        return self.KB

    def pz_a(self, a: int) -> FloatArray:
        """``P(z | b, a)`` for each ``z``."""
        out: FloatArray = self.pz[a]
        return out

    def gap_a(self, a: int) -> FloatArray:
        """``U - L`` at each normalised successor of ``a``."""
        out: FloatArray = self.gapz[a]
        return out

    def successor(self, a: int, z: int) -> tuple[IntArray, FloatArray]:
        """The normalised successor belief ``b^{az}`` as ``(support, values)``."""
        lo, hi = int(self.ptr[a]), int(self.ptr[a + 1])
        col = self.J[lo:hi, z]
        keep = col > 0.0
        return self.sidx[lo:hi][keep], col[keep] / self.pz[a, z]


def expand(
    m: SparseArrays,
    lo: Lower,
    up: Upper,
    idx: IntArray,
    val: FloatArray,
    *,
    forward: bool = False,
    prune: bool = True,
) -> Expansion:
    r"""Look-ahead at the sparse belief ``(idx, val)`` for every action (one compiled call).

    .. math::

        Q_L(b, a) = b \cdot r_a + \gamma \sum_z \max_k \tau_{az} \cdot \alpha_k, \quad
        Q_U(b, a) = b \cdot r_a + \gamma \sum_z \|\tau_{az}\|_1\, U(\tau_{az} / \|\tau_{az}\|_1)

    where :math:`\tau_{az}(y) = O(y, a, z) \sum_x P(x, a, y) b(x)`. Cost per action:
    ``O(nnz(P_a))`` restricted to the support for the prediction, ``O(nnz(tau) K)`` for the
    lower bound, and the sawtooth kernel for the upper bound. With ``forward`` only the
    action of largest ``Q_U`` gets its lower bound; with ``prune`` (needs a sound ``up``)
    actions that cannot beat the best ``Q_L`` are skipped (see :func:`expand_kernel`).
    """
    QL, QU, PZ, GAP, KB, ptr, sidx, J, lself, uself = expand_kernel(
        idx,
        val,
        m.indptr,
        m.indices,
        m.data,
        m.O,
        m.R,
        m.gamma,
        lo.AT,
        lo.k,
        up.fibT,
        up.arrays,
        up.work,
        up.scratch,
        forward,
        prune,
    )
    return Expansion(
        QL=QL,
        QU=QU,
        pz=PZ,
        gapz=GAP,
        KB=KB,
        ptr=ptr,
        sidx=sidx,
        J=J,
        lower=float(lself),
        upper=float(uself),
    )


def backup_vector(m: SparseArrays, lo: Lower, a: int, best: IntArray) -> FloatArray:
    r"""The vector :math:`r_a + \gamma P_a \sum_z O_{\cdot a z} \circ \alpha_{k_z}`.

    Cost ``O(nnz(P_a) Z)``. It is the exact value of the plan "do ``a``, then follow the
    plan of vector ``k_z`` after observing ``z``", so it is a valid lower bound.
    """
    vec: FloatArray = backup_kernel(
        a, np.ascontiguousarray(best), m.indptr, m.indices, m.data, m.O, m.R, m.gamma, lo.AT
    )
    return vec
