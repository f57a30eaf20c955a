"""Tag (Pineau, Gordon & Thrun 2003): chase and tag an opponent that moves away.

The map has 29 cells: two full rows of 10 and a 3-by-3 block above columns 5 to 7::

    y=4            26 27 28
    y=3            23 24 25
    y=2            20 21 22
    y=1   10 11 12 13 14 15 16 17 18 19
    y=0    0  1  2  3  4  5  6  7  8  9
          x=0                        9
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp

from mdpkit.model import MDP, POMDP

__all__ = ["TAG_ACTIONS", "TAG_CELLS", "tag"]

#: ``(x, y)`` of each cell, in cell-index order.
TAG_CELLS: tuple[tuple[int, int], ...] = tuple(
    [(x, 0) for x in range(10)]
    + [(x, 1) for x in range(10)]
    + [(x, y) for y in (2, 3, 4) for x in (5, 6, 7)]
)
#: Action labels in index order (north is ``y + 1``).
TAG_ACTIONS: tuple[str, ...] = ("North", "South", "East", "West", "Tag")
_MOVES = ((0, 1), (0, -1), (1, 0), (-1, 0))


def _step(cell: int, move: tuple[int, int]) -> int:
    """The cell reached by ``move`` from ``cell`` (the same cell when a wall is in the way)."""
    x, y = TAG_CELLS[cell]
    target = (x + move[0], y + move[1])
    return TAG_CELLS.index(target) if target in TAG_CELLS else cell


def _opponent(robot: int, opp: int) -> dict[int, float]:
    """Where the opponent goes from ``opp`` when the robot is at ``robot``.

    With probability 0.2 it stays; with 0.4 it takes the horizontal move away from the
    robot, with 0.4 the vertical one (split equally between both directions when the
    robot is level with it on that axis). A move into a wall leaves it in place.
    """
    rx, ry = TAG_CELLS[robot]
    ox, oy = TAG_CELLS[opp]
    out: dict[int, float] = {opp: 0.2}
    horiz = [(1, 0)] if ox > rx else [(-1, 0)] if ox < rx else [(1, 0), (-1, 0)]
    vert = [(0, 1)] if oy > ry else [(0, -1)] if oy < ry else [(0, 1), (0, -1)]
    for moves in (horiz, vert):
        for mv in moves:
            nxt = _step(opp, mv)
            out[nxt] = out.get(nxt, 0.0) + 0.4 / len(moves)
    return out


def tag(gamma: float = 0.95, *, generative: bool = False) -> Any:
    """The Tag POMDP of Pineau, Gordon & Thrun (2003): 870 states, 5 actions, 30 observations.

    The robot and the opponent each occupy one of the 29 cells (:data:`TAG_CELLS`); state
    ``29 * robot + opponent`` for the 841 chasing states, and ``841 + robot`` once the
    opponent is tagged (absorbing, reward 0). The robot moves deterministically
    (``North, South, East, West``; a wall leaves it in place) at reward ``-1``. ``Tag``
    leaves it in place and earns ``+10`` when both share a cell (the opponent is then
    tagged), ``-10`` otherwise. In the same step the opponent moves away from the robot's
    position at the start of the step (see :func:`_opponent`: stay 0.2, away along
    each axis 0.4). The robot observes its own cell (observations 0-28) unless the opponent
    is in the same cell or tagged (observation 29, ``"same"``). Both start in independent
    uniform cells.

    Parameters
    ----------
    gamma : float
        Discount (0.95 in the paper).
    generative : bool
        Return the compiled simulator of the same model instead
        (:class:`~mdpkit.online.CompiledSimulator`).

    Returns
    -------
    POMDP or CompiledSimulator

    References
    ----------
    J. Pineau, G. Gordon and S. Thrun, "Point-based value iteration: an anytime algorithm
    for POMDPs", IJCAI 2003, section 5.

    Examples
    --------
    >>> p = tag()
    >>> p.n_states, p.n_actions, p.n_observations
    (870, 5, 30)
    >>> float(p.mdp.r[29 * 3 + 3, 4]), float(p.mdp.r[29 * 3 + 4, 4])   # tag: same cell or not
    (10.0, -10.0)
    """
    if generative:
        from mdpkit.worlds._tag_sim import tag_simulator

        return tag_simulator(gamma)
    C = len(TAG_CELLS)
    S, A = C * C + C, len(TAG_ACTIONS)
    rows: list[int] = []
    cols: list[int] = []
    vals: list[float] = []
    r = np.zeros((S, A))
    for robot in range(C):
        for opp in range(C):
            x = robot * C + opp
            moves = _opponent(robot, opp)
            for a in range(A):
                if a == 4 and robot == opp:
                    rows.append(x * A + a)
                    cols.append(C * C + robot)
                    vals.append(1.0)
                    r[x, a] = 10.0
                    continue
                new_robot = robot if a == 4 else _step(robot, _MOVES[a])
                r[x, a] = -10.0 if a == 4 else -1.0
                for o, p in moves.items():
                    rows.append(x * A + a)
                    cols.append(new_robot * C + o)
                    vals.append(p)
    for robot in range(C):
        x = C * C + robot
        for a in range(A):
            rows.append(x * A + a)
            cols.append(x)
            vals.append(1.0)
    P = sp.csr_array((vals, (rows, cols)), shape=(S * A, S))
    O = np.zeros((S, A, C + 1))
    for y in range(S):
        if y >= C * C or y // C == y % C:
            O[y, :, C] = 1.0
        else:
            O[y, :, y // C] = 1.0
    start = np.zeros(S)
    start[: C * C] = 1.0 / (C * C)
    labels = [f"r{rb}-o{op}" for rb in range(C) for op in range(C)] + [
        f"r{rb}-tagged" for rb in range(C)
    ]
    mdp = MDP(P, r, gamma, state_labels=labels, action_labels=TAG_ACTIONS)
    obs = [f"at{c}" for c in range(C)] + ["same"]
    cell_of = np.concatenate([np.arange(C * C) // C, np.arange(C)])
    return POMDP(mdp, O, start=start, observation_labels=obs, observed=cell_of)
