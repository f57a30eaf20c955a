"""Dense per-action arrays of a POMDP, built once per model and cached.

The solvers work on small models (tens of states), where dense arrays are fastest; the
belief update and the simulator use the sparse per-action transition matrices instead.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from mdpkit._typing import FloatArray
from mdpkit.model import POMDP

__all__ = ["Arrays", "model_arrays", "sparse_transitions"]

#: Largest ``A * Z * S * S`` for which the dense joint kernel ``M`` is built.
DENSE_LIMIT = 20_000_000


@dataclass(frozen=True)
class Arrays:
    """Dense views of a POMDP.

    Attributes
    ----------
    T : (A, S, S) float array
        ``T[a, x, y] = P(x, a, y)``.
    O : (A, S, Z) float array
        ``O[a, y, z] = O(y, a, z)``.
    R : (A, S) float array
        ``R[a, x] = r(x, a)``.
    M : (A, Z, S, S) float array
        ``M[a, z, x, y] = P(x, a, y) O(y, a, z)``: the unnormalised belief kernel of eq. (1).
    gamma : float
    """

    T: FloatArray
    O: FloatArray
    R: FloatArray
    M: FloatArray
    gamma: float

    @property
    def shape(self) -> tuple[int, int, int]:
        """``(S, A, Z)``."""
        A, S, Z = self.O.shape
        return S, A, Z


_CACHE: weakref.WeakKeyDictionary[POMDP, Arrays] = weakref.WeakKeyDictionary()
_SPARSE: weakref.WeakKeyDictionary[POMDP, tuple[sp.csr_array, ...]] = weakref.WeakKeyDictionary()


def model_arrays(pomdp: POMDP) -> Arrays:
    """The dense :class:`Arrays` of ``pomdp`` (memory ``A*Z*S^2`` floats; cached per model)."""
    hit = _CACHE.get(pomdp)
    if hit is not None:
        return hit
    from mdpkit.errors import ValidationError

    S, A, Z = pomdp.n_states, pomdp.n_actions, pomdp.n_observations
    if A * Z * S * S > DENSE_LIMIT:
        raise ValidationError(
            f"model too large for the dense POMDP solvers: A*Z*S^2 = {A * Z * S * S:,} "
            f"> {DENSE_LIMIT:,} (S={S}, A={A}, Z={Z})"
        )
    T = np.ascontiguousarray(pomdp.mdp.dense_P().transpose(1, 0, 2))
    O = np.ascontiguousarray(pomdp.O.transpose(1, 0, 2))
    R = np.ascontiguousarray(pomdp.mdp.r.T)
    M = np.ascontiguousarray(T[:, None, :, :] * O.transpose(0, 2, 1)[:, :, None, :])
    out = Arrays(T=T, O=O, R=R, M=M, gamma=float(pomdp.gamma))
    for arr in (T, O, R, M):
        arr.flags.writeable = False
    _CACHE[pomdp] = out
    return out


def sparse_transitions(pomdp: POMDP) -> tuple[sp.csr_array, ...]:
    """The ``A`` transposed transition matrices ``P_a^T`` (CSR, ``(S, S)``), cached per model."""
    hit = _SPARSE.get(pomdp)
    if hit is None:
        mdp = pomdp.mdp
        hit = tuple(sp.csr_array(mdp.transition(a).T) for a in range(mdp.n_actions))
        _SPARSE[pomdp] = hit
    return hit
