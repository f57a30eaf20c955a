"""Grid worlds built block by block: each rank builds the rows of its own states only.

The map (one byte per cell) is known to every rank; the transition rows, ``~360`` bytes per
state, are built only for the states of the rank's block, with the same noise model as
:func:`mdpkit.worlds.grid` (:func:`mdpkit.worlds.grid.transition_entries`). States are
numbered column by column as there, so a block is a run of columns and its halo is the
column on each side.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp

from mdpkit._typing import FloatArray
from mdpkit._validate import real
from mdpkit.distributed._mpi import world
from mdpkit.distributed.block import Block, _from_rows
from mdpkit.distributed.guard import collective
from mdpkit.errors import ParseError
from mdpkit.worlds.grid import ACTIONS, _parse_layout, check_noise, transition_entries

__all__ = ["GRID_KEYS", "from_grid", "read_grid_description"]

#: States built at a time, bounding the temporaries of the COO entries (~250 MB).
_CHUNK = 1 << 18

#: Keys of a grid description file besides ``layout``, with their defaults (as in ``grid``).
GRID_KEYS: dict[str, float] = {
    "success": 0.65,
    "fail": 0.15,
    "slip": 0.20,
    "gamma": 0.95,
    "goal_reward": 1.0,
    "puddle_reward": -1.0,
}


def from_grid(
    layout: Sequence[str] | str,
    success: float = 0.65,
    fail: float = 0.15,
    slip: float = 0.20,
    *,
    gamma: float = 0.95,
    goal_reward: float = 1.0,
    puddle_reward: float = -1.0,
    comm: Any = None,
    counts: Sequence[int] | None = None,
) -> Block:
    """Each rank's block of ``mdpkit.worlds.grid(layout, ...)``, built without the whole model.

    Parameters are those of :func:`mdpkit.worlds.grid`, plus ``comm`` and ``counts`` as in
    :func:`from_rows`. Cost per rank: ``O(cells)`` for the map's free-cell counts plus
    ``O(n)`` vectorised work for its ``n`` states, built :data:`_CHUNK` states at a time.

    Returns
    -------
    Block
        Rows equal to the rows of ``grid(layout, ...)`` for this rank's states.

    Raises
    ------
    ValidationError
        For a bad layout or noise model (on every rank).

    Examples
    --------
    >>> from mdpkit import worlds
    >>> block = from_grid(worlds.LAYOUTS["stochastic"])
    >>> float(abs(block.P - worlds.lab("stochastic").P[block.start * 5 : block.stop * 5]).max())
    0.0
    """
    comm = world(comm)

    def arguments() -> tuple[tuple[str, ...], float, float]:
        check_noise(success, fail, slip)
        return (
            _parse_layout(layout),
            real(goal_reward, "goal_reward"),
            real(puddle_reward, "puddle_reward"),
        )

    rows, goal, puddle = collective(comm, arguments)
    chars = np.array([list(row) for row in rows])
    free = chars != "#"
    n_rows, n_cols = free.shape
    col_first = np.concatenate(([0], np.cumsum(free.sum(axis=0))))
    S, A = int(col_first[-1]), len(ACTIONS)

    def chunk_rows(start: int, stop: int) -> tuple[sp.csr_array, FloatArray]:
        c0 = int(np.searchsorted(col_first, start, side="right")) - 1
        c1 = int(np.searchsorted(col_first, stop, side="left"))
        w0, w1 = max(c0 - 1, 0), min(c1 + 1, n_cols)
        win = free[:, w0:w1]
        index = -np.ones(win.shape, dtype=np.int64)
        jj, ii = np.nonzero(win.T)  # column-major order of the free cells
        index[ii, jj] = col_first[w0] + np.arange(ii.size)
        mine = (index[ii, jj] >= start) & (index[ii, jj] < stop)
        cells = np.stack([ii[mine], jj[mine]], axis=1)
        row_ids, cols, vals = transition_entries(index, cells, success, fail, slip)
        n = stop - start
        P = sp.csr_array((vals, (row_ids, cols)), shape=(n * A, S))
        here = chars[:, w0:w1][cells[:, 0], cells[:, 1]]
        r = np.zeros((n, A))
        r[here == "~", :] += puddle
        r[here == "G", A - 1] += goal
        return P, r

    def block_rows(start: int, stop: int) -> tuple[sp.csr_array, FloatArray]:
        parts = [chunk_rows(a, min(a + _CHUNK, stop)) for a in range(start, stop, _CHUNK)]
        if len(parts) == 1:
            return parts[0]
        P = sp.csr_array(sp.vstack([p for p, _ in parts], format="csr"))
        return P, np.concatenate([r for _, r in parts])

    return _from_rows(block_rows, S, A, gamma, comm, counts, ACTIONS, False)


def read_grid_description(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a grid description: a JSON object with ``layout`` and the keys of :data:`GRID_KEYS`.

    ``layout`` is a list of strings (one per row, as for :func:`mdpkit.worlds.grid`); the
    other keys are optional. Returns the keyword arguments of :func:`from_grid`.

    Raises
    ------
    ParseError
        ``path: ...`` for unreadable JSON, a missing ``layout`` or an unknown key.

    Examples
    --------
    >>> import json, tempfile, pathlib
    >>> with tempfile.TemporaryDirectory() as d:
    ...     f = pathlib.Path(d) / "w.json"
    ...     _ = f.write_text(json.dumps({"layout": ["..", ".G"], "gamma": 0.9}))
    ...     read_grid_description(f)["gamma"]
    0.9
    """
    name = os.fspath(path)
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ParseError(f"{name}: not a readable grid description ({exc})") from None
    if not isinstance(data, dict) or "layout" not in data:
        raise ParseError(f"{name}: a grid description is a JSON object with a 'layout' list")
    unknown = sorted(set(data) - set(GRID_KEYS) - {"layout"})
    if unknown:
        raise ParseError(
            f"{name}: unknown key {unknown[0]!r}; valid keys: layout, {', '.join(GRID_KEYS)}"
        )
    layout = data["layout"]
    if not isinstance(layout, list) or not all(isinstance(row, str) for row in layout):
        raise ParseError(f"{name}: 'layout' must be a list of strings, one per row")
    out: dict[str, Any] = {"layout": layout}
    for key in GRID_KEYS:
        if key in data:
            out[key] = data[key]
    return out
