"""The compiled generative Tag: the explicit :func:`~mdpkit.worlds.tag`'s dynamics as a kernel.

State ``29 * robot + opponent`` while chasing, ``841 + robot`` once tagged (the episode
ends: ``done``), as in the explicit model. Observation: the robot's cell (0-28), or 29
(``same``) when the opponent shares it or is tagged.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

from mdpkit._validate import positive
from mdpkit.errors import ValidationError

__all__ = ["tag_simulator"]

_C = 29


@njit(cache=True)
def _away(moves: Any, xy: Any, robot: int, opp: int, u: float) -> Any:
    """The opponent's move from ``opp``: stay 0.2, away along x 0.4, away along y 0.4."""
    if u < 0.2:
        return opp
    horizontal = u < 0.6
    v = (u - 0.2) / 0.4 if horizontal else (u - 0.6) / 0.4
    axis = 0 if horizontal else 1
    d = xy[2 * opp + axis] - xy[2 * robot + axis]
    if d > 0:
        sign = 1
    elif d < 0:
        sign = -1
    else:
        sign = 1 if v < 0.5 else -1
    # directions: 0 north (y+1), 1 south, 2 east (x+1), 3 west
    if axis == 0:
        return moves[4 * opp + (2 if sign > 0 else 3)]
    return moves[4 * opp + (0 if sign > 0 else 1)]


@njit(cache=True)
def _step(params: Any, s: int, a: int, u: float) -> tuple[int, int, float, bool]:
    moves, xy = params[0], params[1]
    if s >= _C * _C:
        return s, _C, 0.0, True
    robot, opp = s // _C, s % _C
    if a == 4:
        if robot == opp:
            return _C * _C + robot, _C, 10.0, True
        reward = -10.0
        new_robot = robot
    else:
        reward = -1.0
        new_robot = moves[4 * robot + a]
    new_opp = _away(moves, xy, robot, opp, u)
    z = _C if new_robot == new_opp else new_robot
    return new_robot * _C + new_opp, z, reward, False


@njit(cache=True)
def _initial(params: Any, u: float) -> Any:
    return min(int(u * _C * _C), _C * _C - 1)


@njit(cache=True)
def _default(params: Any, s: int, u: float) -> Any:
    """Chase the opponent (the state's own position: a hindsight rollout).

    ``Tag`` on its cell, else a move that shortens the distance to it (chosen with ``u``
    among the improving ones), else a random move.
    """
    moves, dist = params[0], params[2]
    if s >= _C * _C:
        return 4
    robot, opp = s // _C, s % _C
    if robot == opp:
        return 4
    best = np.empty(4, dtype=np.int64)
    nb = 0
    for a in range(4):
        if dist[_C * moves[4 * robot + a] + opp] < dist[_C * robot + opp]:
            best[nb] = a
            nb += 1
    if nb == 0:
        return min(int(u * 4), 3)
    return best[min(int(u * nb), nb - 1)]


@njit(cache=True)
def _upper(params: Any, s: int) -> Any:
    r"""Upper bound: tag after ``d`` moves, ``d`` the shortest path to the opponent.

    :math:`-\sum_{t<d}\gamma^t + 10\gamma^d` (the opponent never comes closer).
    """
    dist, gamma = params[2], params[5][0]
    if s >= _C * _C:
        return 0.0
    d = dist[s]
    return -(1.0 - gamma**d) / (1.0 - gamma) + 10.0 * gamma**d


@njit(cache=True)
def _obs_prob(params: Any, s: int, a: int, y: int, z: int) -> Any:
    if y >= _C * _C or y // _C == y % _C:
        return 1.0 if z == _C else 0.0
    return 1.0 if z == y // _C else 0.0


def tag_simulator(gamma: float = 0.95) -> Any:
    """The compiled simulator of :func:`mdpkit.worlds.tag` (``generative=True``)."""
    from mdpkit.online.generative import TAG, CompiledSimulator, pack
    from mdpkit.worlds.tag import TAG_CELLS

    g = positive(gamma, "gamma")
    if g >= 1:
        raise ValidationError(f"gamma must be in (0, 1), got {gamma!r}")
    index = {c: i for i, c in enumerate(TAG_CELLS)}
    xy = np.array(TAG_CELLS, dtype=np.int64)
    moves = np.empty((_C, 4), dtype=np.int64)
    for i, (x, y) in enumerate(TAG_CELLS):
        for a, (dx, dy) in enumerate(((0, 1), (0, -1), (1, 0), (-1, 0))):
            moves[i, a] = index.get((x + dx, y + dy), i)
    dist = np.full((_C, _C), _C, dtype=np.int64)
    for src in range(_C):
        dist[src, src] = 0
        frontier = [src]
        while frontier:
            nxt = []
            for c in frontier:
                for a in range(4):
                    m = int(moves[c, a])
                    if dist[src, m] > dist[src, c] + 1:
                        dist[src, m] = dist[src, c] + 1
                        nxt.append(m)
            frontier = nxt
    return CompiledSimulator(
        name="tag",
        kind=TAG,
        n_actions=5,
        n_observations=_C + 1,
        discount=g,
        params=pack((moves.reshape(-1), xy.reshape(-1), dist.reshape(-1)), (np.array([g]),)),
        step=_step,
        initial=_initial,
        default_action=_default,
        upper=_upper,
        observation_probability=_obs_prob,
        reward_range=(-10.0, 10.0),
        action_labels=("North", "South", "East", "West", "Tag"),
        goal=lambda s: s >= _C * _C,
    )
