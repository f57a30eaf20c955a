"""Grid worlds from ASCII maps, with the lab's noise model.

States are the non-``#`` cells numbered column by column, top to bottom, left to
right (the handout's figures); the lab label of a state is its index plus one.
Actions are ``N, S, E, W, NoOp``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import scipy.sparse as sp

from mdpkit._typing import FloatArray, IntArray
from mdpkit._validate import integer, probability, real
from mdpkit.errors import ValidationError
from mdpkit.model import GRID_CHARS, MDP, Grid

__all__ = [
    "ACTIONS",
    "BYTES_PER_STATE",
    "DEFAULT_MAX_BYTES",
    "MOVES",
    "check_noise",
    "grid",
    "transition_entries",
]

ACTIONS: tuple[str, ...] = ("N", "S", "E", "W", "NoOp")
#: (row, column) displacement of each action.
MOVES: tuple[tuple[int, int], ...] = ((-1, 0), (1, 0), (0, 1), (0, -1), (0, 0))


def _parse_layout(layout: Any) -> tuple[str, ...]:
    """The rows of ``layout``, checked: equal-length strings of ``.#G~`` with a free cell."""
    if isinstance(layout, str):
        rows = tuple(layout.split())
    elif isinstance(layout, (list, tuple)) and all(isinstance(r, str) for r in layout):
        rows = tuple(layout)
    else:
        raise ValidationError(
            "layout must be a list of strings (one per row) or one whitespace-separated "
            f"string, got {type(layout).__name__}"
            + ("" if not isinstance(layout, (list, tuple)) else " holding non-strings")
        )
    if not rows or not rows[0]:
        raise ValidationError("layout is empty: give one string per row, e.g. ['....', '...G']")
    width = len(rows[0])
    for i, row in enumerate(rows):
        if len(row) != width:
            raise ValidationError(f"layout row {i} has {len(row)} cells, row 0 has {width}")
        bad = set(row) - GRID_CHARS
        if bad:
            j = min(row.index(c) for c in bad)
            raise ValidationError(
                f"layout[{i}][{j}] is {row[j]!r}, expected one of '.', '#', 'G', '~'"
            )
    if all(c == "#" for row in rows for c in row):
        raise ValidationError("layout has no free cell")
    return rows


#: Peak bytes per free cell while a grid world is built (measured: about 2 KB per state for
#: 250,000 to 1,000,000 states; the finished model keeps about a third of it).
BYTES_PER_STATE = 2048
#: Default memory limit of :func:`grid`: 4 GiB, about 2 million free cells.
DEFAULT_MAX_BYTES = 4 * 1024**3


def check_noise(success: Any, fail: Any, slip: Any) -> tuple[float, float, float]:
    """``(success, fail, slip)`` as floats, or an error unless they are probabilities summing to 1.

    The tolerance on the sum is 1e-9.
    """
    s = probability(success, "success")
    f = probability(fail, "fail")
    sl = probability(slip, "slip")
    total = s + f + sl
    if abs(total - 1.0) > 1e-9:
        raise ValidationError(f"success + fail + slip = {total:.10g}, expected 1 (tolerance 1e-09)")
    return s, f, sl


def transition_entries(
    index: IntArray, cells: IntArray, success: float, fail: float, slip: float
) -> tuple[IntArray, IntArray, FloatArray]:
    """The noise model of :func:`grid` as COO entries ``(row, column, probability)``.

    ``index`` maps map cells to state numbers (``-1`` for an obstacle); it may be a window of
    the map holding every column next to ``cells``, so that a cell outside the window is
    outside the map. ``cells`` are the ``(n, 2)`` window coordinates of the states whose rows
    are wanted; row ``i*A + a`` of the result is action ``a`` in ``cells[i]``, columns are the
    state numbers from ``index``. Cost ``O(n)``, vectorised.
    """
    n_rows, n_cols = index.shape
    n, A = cells.shape[0], len(MOVES)
    x = index[cells[:, 0], cells[:, 1]]
    targets = np.empty((4, n), dtype=np.int64)
    for m, (di, dj) in enumerate(MOVES[:4]):
        i, j = cells[:, 0] + di, cells[:, 1] + dj
        inside = (i >= 0) & (i < n_rows) & (j >= 0) & (j < n_cols)
        y = np.full(n, -1, dtype=np.int64)
        y[inside] = index[i[inside], j[inside]]
        targets[m] = np.where(y >= 0, y, x)
    moved = targets != x
    count = moved.sum(axis=0)
    share = np.where(count > 0, slip / np.maximum(count, 1), 0.0)
    base = np.arange(n, dtype=np.int64) * A
    row_parts, col_parts, val_parts = [], [], []
    for a in range(4):
        k = base + a
        row_parts += [k, k]
        col_parts += [targets[a], x]
        val_parts += [np.full(n, success), np.full(n, fail)]
        for m in range(4):
            keep = moved[m]
            row_parts.append(k[keep])
            col_parts.append(targets[m][keep])
            val_parts.append(share[keep])
        alone = count == 0
        row_parts.append(k[alone])
        col_parts.append(x[alone])
        val_parts.append(np.full(int(alone.sum()), slip))
    row_parts.append(base + 4)
    col_parts.append(x)
    val_parts.append(np.ones(n))
    return np.concatenate(row_parts), np.concatenate(col_parts), np.concatenate(val_parts)


def grid(
    layout: Sequence[str] | str,
    success: float = 0.65,
    fail: float = 0.15,
    slip: float = 0.20,
    *,
    gamma: float = 0.95,
    goal_reward: float = 1.0,
    puddle_reward: float = -1.0,
    max_bytes: int = DEFAULT_MAX_BYTES,
) -> MDP:
    """Build the grid-world MDP of an ASCII map (LAB.md, "Grid worlds").

    A move ``N/S/E/W`` goes to the intended cell with probability ``success`` (staying
    put if that is the border or an obstacle), does nothing with probability ``fail``,
    and with probability ``slip`` lands in a free 4-neighbour of the current cell chosen
    uniformly (staying put if there is none). ``NoOp`` always stays.
    Rewards: ``r[g, NoOp] = goal_reward`` at each goal ``G`` and ``r[p, :] += puddle_reward``
    at each puddle ``~``; everything else is 0.

    The model is built directly in sparse form, vectorised over the cells: at most
    ``5 * S * 6`` stored entries, time and memory ``O(S)``.

    Parameters
    ----------
    layout : list of str, or one whitespace-separated str
        One string per row, top row first.
    success, fail, slip : float
        The noise model; non-negative and summing to 1. ``grid(m, 1, 0, 0)`` is deterministic.
    gamma : float
        Discount of the model.
    goal_reward, puddle_reward : float
        Rewards of stopping on a goal and of every action on a puddle.
    max_bytes : int
        Memory limit: a layout whose model would need more (about :data:`BYTES_PER_STATE`
        bytes per free cell) is refused before anything is built. Default 4 GiB.

    Returns
    -------
    MDP
        With a :class:`~mdpkit.model.Grid` geometry for plots.

    Raises
    ------
    ValidationError
        For a layout that is not a list of equal-length strings of ``.#G~``, noise numbers
        that are not probabilities summing to 1, or a model larger than ``max_bytes``.

    Examples
    --------
    >>> m = grid(["..", ".G"], 1.0, 0.0, 0.0)
    >>> m.n_states, m.state_labels
    (4, ('1', '2', '3', '4'))
    """
    rows = _parse_layout(layout)
    success, fail, slip = check_noise(success, fail, slip)
    goal_reward = real(goal_reward, "goal_reward")
    puddle_reward = real(puddle_reward, "puddle_reward")
    max_bytes = integer(max_bytes, "max_bytes", minimum=0)
    n_free = sum(len(row) - row.count("#") for row in rows)
    if n_free * BYTES_PER_STATE > max_bytes:
        raise ValidationError(
            f"layout has {n_free} free cells: its model needs about "
            f"{n_free * BYTES_PER_STATE / 1024**2:.0f} MiB, more than max_bytes = "
            f"{max_bytes / 1024**2:.0f} MiB (raise max_bytes to build it)"
        )
    chars = np.array([list(row) for row in rows])
    n_rows, n_cols = chars.shape
    free_t = chars.T != "#"  # column by column, top to bottom: the state order
    cols_idx, rows_idx = np.nonzero(free_t)
    cells = np.column_stack((rows_idx, cols_idx)).astype(np.int64)
    S, A = len(cells), len(ACTIONS)
    index = np.full((n_rows, n_cols), -1, dtype=np.int64)
    index[cells[:, 0], cells[:, 1]] = np.arange(S)
    row_ids, cols, vals = transition_entries(index, cells, success, fail, slip)
    P = sp.csr_array((vals, (row_ids, cols)), shape=(S * A, S))
    r = np.zeros((S, A))
    cell_chars = chars[cells[:, 0], cells[:, 1]]
    r[cell_chars == "~", :] += puddle_reward
    r[cell_chars == "G", 4] += goal_reward
    geometry = Grid(layout=rows, cells=cells)
    cells.flags.writeable = False
    return MDP(
        P,
        r,
        gamma,
        state_labels=[str(x + 1) for x in range(S)],
        action_labels=ACTIONS,
        geometry=geometry,
    )
