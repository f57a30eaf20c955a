"""Sparse per-action arrays of a POMDP, built once per model and cached.

Memory is linear in ``nnz(P) + S A Z``: the solvers never form an ``S x S`` dense array.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from mdpkit._typing import FloatArray
from mdpkit.model import POMDP

__all__ = ["SparseArrays", "sparse_arrays"]


@dataclass(frozen=True)
class SparseArrays:
    """Per-action sparse views of a POMDP.

    Attributes
    ----------
    T : tuple of A CSR arrays (S, S)
        ``T[a][x, y] = P(x, a, y)``.
    Tt : tuple of A CSR arrays (S, S)
        The transposes, ``Tt[a][y, x] = P(x, a, y)`` (for the belief prediction).
    O : (A, S, Z) float array
        ``O[a, y, z] = O(y, a, z)``.
    R : (A, S) float array
        ``R[a, x] = r(x, a)``.
    gamma : float
    """

    T: tuple[sp.csr_array, ...]
    Tt: tuple[sp.csr_array, ...]
    O: FloatArray
    R: FloatArray
    gamma: float

    @property
    def shape(self) -> tuple[int, int, int]:
        """``(S, A, Z)``."""
        A, S, Z = self.O.shape
        return S, A, Z

    @property
    def nbytes(self) -> int:
        """Bytes held: ``O(nnz(P) + S A Z)``."""
        mats = sum(m.data.nbytes + m.indices.nbytes + m.indptr.nbytes for m in self.T + self.Tt)
        return int(mats + self.O.nbytes + self.R.nbytes)


_CACHE: weakref.WeakKeyDictionary[POMDP, SparseArrays] = weakref.WeakKeyDictionary()


def sparse_arrays(pomdp: POMDP) -> SparseArrays:
    """The :class:`SparseArrays` of ``pomdp`` (cached per model; cost ``O(nnz(P) + S A Z)``)."""
    hit = _CACHE.get(pomdp)
    if hit is not None:
        return hit
    mdp = pomdp.mdp
    T = tuple(sp.csr_array(mdp.transition(a)) for a in range(mdp.n_actions))
    for m in T:
        m.eliminate_zeros()
    Tt = tuple(sp.csr_array(m.T) for m in T)
    O = np.ascontiguousarray(pomdp.O.transpose(1, 0, 2))
    R = np.ascontiguousarray(mdp.r.T)
    O.flags.writeable = False
    R.flags.writeable = False
    out = SparseArrays(T=T, Tt=Tt, O=O, R=R, gamma=float(pomdp.gamma))
    _CACHE[pomdp] = out
    return out
