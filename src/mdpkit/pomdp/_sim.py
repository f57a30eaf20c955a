"""Vectorised sampling of observations, shared by the simulator and the belief collector."""

from __future__ import annotations

import weakref

import numpy as np

from mdpkit._typing import FloatArray, IntArray
from mdpkit.model import POMDP

__all__ = ["sample_observations"]

_CDF: weakref.WeakKeyDictionary[POMDP, FloatArray] = weakref.WeakKeyDictionary()


def _cdf(pomdp: POMDP) -> FloatArray:
    hit = _CDF.get(pomdp)
    if hit is None:
        hit = np.cumsum(pomdp.O, axis=2)
        hit[:, :, -1] = 1.0
        _CDF[pomdp] = hit
    return hit


def sample_observations(
    pomdp: POMDP, y: IntArray, a: IntArray, gen: np.random.Generator
) -> IntArray:
    """Draw ``z ~ O[y, a, :]`` for equal-length arrays ``y, a`` (inverse CDF, one uniform each)."""
    cdf = _cdf(pomdp)[y, a]
    u = np.asarray(gen.random(y.shape[0]))
    z = (u[:, None] >= cdf).sum(axis=1)
    out: IntArray = np.minimum(z, pomdp.n_observations - 1).astype(np.int64)
    return out
