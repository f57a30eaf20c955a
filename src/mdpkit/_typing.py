"""Type aliases shared across mdpkit, two of them public: ``RNGLike`` and ``PolicyLike``.

``RNGLike`` is what every sampling function accepts as ``rng`` and ``PolicyLike`` what every
function taking a policy accepts; both are checked at run time by :mod:`mdpkit._validate`
(``as_generator`` and ``as_policy``), these aliases only say so to a type checker.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TypeAlias

import numpy as np
import numpy.typing as npt

#: The public aliases; the array aliases below are for mdpkit's own annotations.
__all__ = ["PolicyLike", "RNGLike"]

FloatArray: TypeAlias = npt.NDArray[np.float64]
"""A float64 array: values ``(S,)``, rewards and Q-values ``(S, A)``, beliefs ``(S,)``."""

IntArray: TypeAlias = npt.NDArray[np.int64]
"""An int64 array: deterministic policies ``(S,)``, sampled states and actions."""

BoolArray: TypeAlias = npt.NDArray[np.bool_]
"""A boolean array: masks over states or state-action pairs."""

ArrayLike: TypeAlias = npt.ArrayLike
"""Anything :func:`numpy.asarray` accepts."""

RNGLike: TypeAlias = "np.random.Generator | int"
"""A source of randomness: a :class:`numpy.random.Generator` or an integer seed (SPEC 7).

``None`` is not accepted: mdpkit never draws from hidden global state.
"""

PolicyLike: TypeAlias = (
    "npt.NDArray[np.integer] | npt.NDArray[np.floating] | Sequence[int] | Sequence[Sequence[float]]"
)
"""A policy: integer actions of shape ``(S,)`` or a row-stochastic array of shape ``(S, A)``."""
