"""The compiled generative RockSample[n, k]: no flat state space, states as integers.

State ``(x + n y) 2^k + m`` (bit ``i`` of ``m``: rock ``i`` is good), the same numbering
as the explicit :func:`~mdpkit.worlds.rocksample`; the exit is ``n^2 2^k`` and ends the
episode (``done``). Observations ``0`` good, ``1`` bad, ``2`` none.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from mdpkit._validate import integer, positive
from mdpkit.errors import ValidationError

__all__ = ["rocksample_simulator"]

_NORTH, _SOUTH, _EAST, _WEST, _SAMPLE = 0, 1, 2, 3, 4


@njit(cache=True)
def _step(params: Any, s: int, a: int, u: float) -> tuple[int, int, float, bool]:
    dims, rock_at, right = params[0], params[1], params[5]
    n, k = dims[0], dims[1]
    exit_state = (n * n) << k
    if s >= exit_state:
        return exit_state, 2, 0.0, True
    cell = s >> k
    m = s & ((1 << k) - 1)
    x, y = cell % n, cell // n
    if a == _EAST:
        if x == n - 1:
            return exit_state, 2, 10.0, True
        return s + (1 << k), 2, 0.0, False
    if a == _NORTH:
        return (s + (n << k) if y < n - 1 else s), 2, 0.0, False
    if a == _SOUTH:
        return (s - (n << k) if y > 0 else s), 2, 0.0, False
    if a == _WEST:
        return (s - (1 << k) if x > 0 else s), 2, 0.0, False
    if a == _SAMPLE:
        rock = rock_at[cell]
        if rock >= 0 and (m >> rock) & 1:
            return s & ~(1 << rock), 2, 10.0, False
        return s, 2, -10.0, False
    i = a - 5
    good = (m >> i) & 1
    correct = u < right[cell * k + i]
    z = 0 if (good == 1) == correct else 1
    return s, z, 0.0, False


@njit(cache=True)
def _initial(params: Any, u: float) -> Any:
    dims = params[0]
    n, k, sx, sy = dims[0], dims[1], dims[2], dims[3]
    m = min(int(u * (1 << k)), (1 << k) - 1)
    return ((sx + n * sy) << k) + m


@njit(cache=True)
def _default(params: Any, s: int, u: float) -> Any:
    """The exit policy: move east (a lower bound of ``10 gamma^(n - 1 - x)``)."""
    return _EAST


@njit(cache=True)
def _upper(params: Any, s: int) -> Any:
    r"""Upper bound: each good rock and the exit reached at their own Manhattan distance.

    :math:`\sum_i 10\gamma^{d_i} + 10\gamma^{n-1-x}` (optimistic: every reward at its
    earliest possible step).
    """
    dims, rocks = params[0], params[2]
    n, k = dims[0], dims[1]
    gamma = params[6][0]
    if s >= (n * n) << k:
        return 0.0
    cell = s >> k
    m = s & ((1 << k) - 1)
    x, y = cell % n, cell // n
    total = 10.0 * gamma ** (n - 1 - x)
    for i in range(k):
        if (m >> i) & 1:
            d = abs(x - rocks[2 * i]) + abs(y - rocks[2 * i + 1])
            total += 10.0 * gamma**d
    return total


@njit(cache=True)
def _obs_prob(params: Any, s: int, a: int, y: int, z: int) -> Any:
    dims, right = params[0], params[5]
    k = dims[1]
    if a < 5 or s >= (dims[0] * dims[0]) << k:
        return 1.0 if z == 2 else 0.0
    if z == 2:
        return 0.0
    i = a - 5
    good = (s >> i) & 1
    p = right[(s >> k) * k + i]
    return p if (z == 0) == (good == 1) else 1.0 - p


def rocksample_simulator(
    n: int,
    k: int,
    *,
    rocks: Any = None,
    start: tuple[int, int] | None = None,
    half_efficiency: float = 20.0,
    gamma: float = 0.95,
    rng: Any = 0,
) -> Any:
    """The compiled simulator of :func:`mdpkit.worlds.rocksample` (``generative=True``).

    Same dynamics, rewards and state numbering as the explicit model, but only ``n^2 k``
    numbers are stored (the check accuracies), so any ``n, k <= 30`` fits.
    """
    from mdpkit.online.generative import ROCKSAMPLE, CompiledSimulator, pack

    n = integer(n, "n", minimum=1)
    k = integer(k, "k", minimum=0, maximum=30)
    d0 = positive(half_efficiency, "half_efficiency")
    g = positive(gamma, "gamma")
    if g > 1:
        raise ValidationError(f"gamma must be in (0, 1], got {gamma!r}")
    from mdpkit.worlds.rocksample import rock_layout

    pos, (sx, sy) = rock_layout(n, k, rocks, start, rng)
    rock_at = np.full(n * n, -1, dtype=np.int64)
    right = np.empty((n * n, k))
    for i, (rx, ry) in enumerate(pos):
        rock_at[rx + n * ry] = i
        for cell in range(n * n):
            x, y = cell % n, cell // n
            right[cell, i] = (1.0 + 2.0 ** (-math.hypot(x - rx, y - ry) / d0)) / 2.0
    table = np.array(pos, dtype=np.int64).reshape(-1)
    params = pack(
        (np.array([n, k, sx, sy], dtype=np.int64), rock_at, table),
        (right.reshape(-1), np.array([g])),
    )
    exit_state = (n * n) << k
    return CompiledSimulator(
        name=f"rocksample[{n},{k}]",
        kind=ROCKSAMPLE,
        n_actions=5 + k,
        n_observations=3,
        discount=g,
        params=params,
        step=_step,
        initial=_initial,
        default_action=_default,
        upper=_upper,
        observation_probability=_obs_prob,
        reward_range=(-10.0, 10.0),
        action_labels=("North", "South", "East", "West", "Sample")
        + tuple(f"Check{i}" for i in range(k)),
        goal=lambda s: s == exit_state,
    )
