"""The built-in simulators behind one set of kernels, dispatched on ``kind``.

The search kernels call these by name, so for the built-in simulators (whose ``params``
share the layout of :func:`~mdpkit.online.generative.pack`) they compile once and are
cached on disk; a user's kernels replace these names (:func:`~mdpkit.online._tree.variant`).
"""

from __future__ import annotations

from typing import Any

from numba import njit

from mdpkit.online import generative as ex
from mdpkit.worlds import _rocksample_sim as rs
from mdpkit.worlds import _tag_sim as tg

__all__ = ["sim_default", "sim_initial", "sim_obs_prob", "sim_step", "sim_upper"]

_ROCKSAMPLE, _TAG = ex.ROCKSAMPLE, ex.TAG


@njit(cache=True)
def sim_step(kind: int, params: Any, s: int, a: int, u: float) -> Any:
    """``step(params, s, a, u)`` of the built-in simulator ``kind``."""
    if kind == _ROCKSAMPLE:
        return rs._step(params, s, a, u)
    if kind == _TAG:
        return tg._step(params, s, a, u)
    return ex._explicit_step(params, s, a, u)


@njit(cache=True)
def sim_initial(kind: int, params: Any, u: float) -> Any:
    """``initial(params, u)`` of the built-in simulator ``kind``."""
    if kind == _ROCKSAMPLE:
        return rs._initial(params, u)
    if kind == _TAG:
        return tg._initial(params, u)
    return ex._explicit_initial(params, u)


@njit(cache=True)
def sim_default(kind: int, params: Any, s: int, u: float) -> Any:
    """``default_action(params, s, u)`` of the built-in simulator ``kind``."""
    if kind == _ROCKSAMPLE:
        return rs._default(params, s, u)
    if kind == _TAG:
        return tg._default(params, s, u)
    return ex._explicit_default(params, s, u)


@njit(cache=True)
def sim_upper(kind: int, params: Any, s: int) -> Any:
    """``upper(params, s)`` of the built-in simulator ``kind``."""
    if kind == _ROCKSAMPLE:
        return rs._upper(params, s)
    if kind == _TAG:
        return tg._upper(params, s)
    return ex._explicit_upper(params, s)


@njit(cache=True)
def sim_obs_prob(kind: int, params: Any, s: int, a: int, y: int, z: int) -> Any:
    """``observation_probability(params, s, a, y, z)`` of the built-in simulator ``kind``."""
    if kind == _ROCKSAMPLE:
        return rs._obs_prob(params, s, a, y, z)
    if kind == _TAG:
        return tg._obs_prob(params, s, a, y, z)
    return ex._explicit_obs_prob(params, s, a, y, z)
