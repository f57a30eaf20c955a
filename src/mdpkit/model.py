"""Validated, immutable model containers: :class:`MDP` and :class:`POMDP`.

Every input form is turned into one canonical form here, once:
``P`` becomes a float64 CSR matrix of shape ``(S*A, S)`` whose row ``x*A + a``
is the distribution of the next state after action ``a`` in state ``x``;
``r`` becomes a read-only float64 array of shape ``(S, A)``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
import scipy.sparse as sp

from mdpkit._typing import FloatArray, IntArray
from mdpkit._validate import (
    _shown,
    array,
    as_generator,
    discount,
    index,
    index_array,
    is_real_dtype,
    register_model,
    reward_array,
)
from mdpkit.errors import ValidationError

__all__ = [
    "GRID_CHARS",
    "MDP",
    "POMDP",
    "ROW_SUM_TOL",
    "Factor",
    "Grid",
    "canonical_block",
    "csr_from_arrays",
]

#: The characters of a grid layout: free cell, obstacle, goal, puddle.
GRID_CHARS = frozenset(".#G~")
#: Absolute tolerance on every row sum of ``P`` (and of ``O``): ``|sum - 1| <= ROW_SUM_TOL``.
ROW_SUM_TOL = 1e-9


def _readonly(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


def _labels(labels: Any, n: int, field_name: str, default_prefix: str = "") -> tuple[str, ...]:
    if labels is None:
        return tuple(f"{default_prefix}{i}" for i in range(n))
    out = tuple(str(s) for s in labels)
    if len(out) != n:
        raise ValidationError(f"{field_name} has {len(out)} entries, expected {n}")
    return out


def _index_str(k: int, shape: tuple[int, ...]) -> str:
    return "[" + ", ".join(str(int(i)) for i in np.unravel_index(k, shape)) + "]"


def _check_finite_nonneg(values: np.ndarray, name: str, locate: Callable[[int], str]) -> None:
    bad = ~np.isfinite(values)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValidationError(f"{name}{locate(i)} is {values[i]}, expected a finite number")
    neg = values < 0
    if neg.any():
        i = int(np.flatnonzero(neg)[0])
        raise ValidationError(f"{name}{locate(i)} is {values[i]:.6g}, expected >= 0")


def _real_dtype(dtype: np.dtype, name: str) -> None:
    """Refuse every dtype but integers and floats: no silent loss of an imaginary part."""
    if not is_real_dtype(dtype):
        raise ValidationError(f"{name} must be a numeric array of real numbers, got dtype {dtype}")


def _index_array(value: Any, name: str) -> IntArray:
    """A 1-D integer index array, int32 kept as it is, other integers as int64.

    Float, bool and object arrays are refused. Keeping int32 spares a model read from a
    file two index copies (the model stores int32 indices while they fit).
    """
    arr = np.asarray(value)
    if arr.dtype == bool or not np.issubdtype(arr.dtype, np.integer):
        raise ValidationError(f"{name} must be an integer array, got dtype {arr.dtype}")
    if arr.ndim != 1:
        raise ValidationError(f"{name} must be 1-D, got shape {arr.shape}")
    if arr.dtype == np.int32:
        return arr
    return arr.astype(np.int64, copy=False)


def _check_compressed(
    indptr: IntArray, indices: IntArray, n_data: int, n_major: int, n_minor: int, name: str
) -> None:
    """Check compressed (CSR/CSC) structure before any compiled code indexes with it.

    ``indptr`` has ``n_major + 1`` entries from 0 to ``nnz``, never decreasing, and every
    index lies in ``0..n_minor-1``. Cost ``O(n_major + nnz)``.
    """
    if indptr.size != n_major + 1:
        raise ValidationError(
            f"{name}.indptr has {indptr.size} entries, expected {n_major + 1} for shape-major "
            f"size {n_major}"
        )
    if indptr[0] != 0:
        raise ValidationError(f"{name}.indptr[0] is {int(indptr[0])}, expected 0")
    drops = np.flatnonzero(np.diff(indptr) < 0)
    if drops.size:
        k = int(drops[0])
        raise ValidationError(
            f"{name}.indptr decreases at [{k + 1}]: {int(indptr[k])} then {int(indptr[k + 1])}"
        )
    if indptr[-1] != indices.size or indices.size != n_data:
        raise ValidationError(
            f"{name}.indptr ends at {int(indptr[-1])}, but indices has {indices.size} entries "
            f"and data {n_data}; all three must agree"
        )
    _check_index_range(indices, n_minor, f"{name}.indices")


def _check_index_range(indices: IntArray, n: int, name: str) -> None:
    bad = np.flatnonzero((indices < 0) | (indices >= n))
    if bad.size:
        k = int(bad[0])
        raise ValidationError(f"{name}[{k}] is {int(indices[k])}, expected 0..{n - 1}")


def _sparse_csr(P: Any) -> sp.csr_array:
    """A float64 CSR copy of a scipy sparse ``P``, every index checked first.

    CSR, CSC and COO inputs are read directly (never handed to scipy's compiled code before
    their indices are known to lie within the shape); other formats are converted to COO by
    scipy first. Cost ``O(rows + nnz(P))``.
    """
    try:
        shape = tuple(int(n) for n in P.shape)
    except (TypeError, ValueError, AttributeError):
        raise ValidationError(f"sparse P has an unreadable shape {P.shape!r}") from None
    if len(shape) != 2:
        raise ValidationError(f"sparse P must be 2-D (S*A, S), got shape {shape}")
    n_rows, n_cols = shape
    fmt = P.format
    if fmt not in ("csr", "csc", "coo"):
        try:
            P = P.tocoo()
        except (ValueError, TypeError, IndexError, MemoryError) as exc:
            raise ValidationError(f"sparse P ({fmt}) cannot be read: {exc}") from None
        fmt = "coo"
    data = np.asarray(P.data)
    _real_dtype(data.dtype, "P")
    if data.ndim != 1:
        raise ValidationError(f"P.data must be 1-D, got shape {data.shape}")
    values = data.astype(np.float64)
    if fmt == "coo":
        coords = getattr(P, "coords", None) or (P.row, P.col)
        row = _index_array(coords[0], "P.row")
        col = _index_array(coords[1], "P.col")
        if row.size != data.size or col.size != data.size:
            raise ValidationError(
                f"P.row, P.col and P.data have {row.size}, {col.size} and {data.size} entries; "
                "they must agree"
            )
        _check_index_range(row, n_rows, "P.row")
        _check_index_range(col, n_cols, "P.col")
        return sp.csr_array(sp.coo_array((values, (row, col)), shape=shape))
    if fmt == "csr":
        return csr_from_arrays(values, P.indices, P.indptr, shape)
    indptr = _index_array(P.indptr, "P.indptr")
    indices = _index_array(P.indices, "P.indices")
    _check_compressed(indptr, indices, data.size, n_cols, n_rows, "P")
    return sp.csr_array(sp.csc_array((values, indices.copy(), indptr.copy()), shape=shape))


def csr_from_arrays(data: Any, indices: Any, indptr: Any, shape: Any) -> sp.csr_array:
    """A float64 CSR matrix from its three arrays, its structure checked before it is built.

    The one check of CSR structure that every way into a model goes through (the
    :class:`MDP` constructor, :func:`mdpkit.io.load`): ``shape`` is two non-negative integers,
    ``indices`` and ``indptr`` are 1-D integer arrays (float, bool and object arrays are
    refused), ``indptr`` has ``rows + 1`` entries, starts at 0, never decreases and ends at
    ``len(indices) == len(data)``, every index lies in ``0..columns-1``, and ``data`` is real.
    Cost ``O(rows + nnz)``.

    Parameters
    ----------
    data : array_like (nnz,)
    indices : array_like of int (nnz,)
    indptr : array_like of int (rows + 1,)
    shape : (int, int)

    Returns
    -------
    scipy.sparse.csr_array
        A new matrix (the inputs are copied).

    Raises
    ------
    ValidationError
        Naming the array and the first bad entry, e.g. ``P.indices[3] is 7, expected 0..3``.

    Examples
    --------
    >>> csr_from_arrays([1.0], [5], [0, 1], (1, 2))
    Traceback (most recent call last):
    ...
    mdpkit.errors.ValidationError: P.indices[0] is 5, expected 0..1
    """
    if (
        not isinstance(shape, tuple)
        or len(shape) != 2
        or not all(
            isinstance(n, (int, np.integer)) and not isinstance(n, (bool, np.bool_)) and n >= 0
            for n in shape
        )
    ):
        raise ValidationError(f"P shape must be two integers >= 0, got {shape!r}")
    values = np.asarray(data)
    _real_dtype(values.dtype, "P")
    if values.ndim != 1:
        raise ValidationError(f"P.data must be 1-D, got shape {values.shape}")
    idx = _index_array(indices, "P.indices")
    ptr = _index_array(indptr, "P.indptr")
    n_rows, n_cols = int(shape[0]), int(shape[1])
    _check_compressed(ptr, idx, values.size, n_rows, n_cols, "P")
    return sp.csr_array((values.astype(np.float64), idx.copy(), ptr.copy()), shape=(n_rows, n_cols))


def _adopted_csr(P: Any) -> sp.csr_array:
    """``P`` itself, a float64 CSR matrix handed over by its maker (see :meth:`MDP._adopt`).

    Its structure is checked as :func:`csr_from_arrays` checks it, without a copy.
    """
    if not isinstance(P, sp.csr_array) or P.data.dtype != np.float64 or P.data.ndim != 1:
        raise ValidationError(
            f"a handed-over P must be a float64 scipy.sparse.csr_array, got {type(P).__name__}"
        )
    n_rows, n_cols = (int(n) for n in P.shape)
    indices = _index_array(P.indices, "P.indices")
    indptr = _index_array(P.indptr, "P.indptr")
    _check_compressed(indptr, indices, P.data.size, n_rows, n_cols, "P")
    return P


def _canonical_P(P: Any, *, copy: bool = True) -> tuple[sp.csr_array, int, int]:
    """``(P as CSR (S*A, S), S, A)`` from a dense ``(S, A, S)`` or sparse ``(S*A, S)`` input.

    A sparse input's structure (``indptr`` length, monotonicity and end, every index within
    the shape, integer index dtypes) is checked before scipy touches it, so no accepted model
    reads outside its arrays. ``copy=False`` takes a float64 CSR ``P`` as it is and puts it
    in canonical form in place (:meth:`MDP._adopt`). Cost ``O(S*A + nnz(P) log nnz(P))``.
    """
    if sp.issparse(P) or not copy:
        csr = _sparse_csr(P) if copy else _adopted_csr(P)
        n_rows, S = csr.shape
        if S == 0:
            raise ValidationError("P has no states (shape (S*A, 0))")
        if n_rows % S:
            raise ValidationError(
                f"sparse P has shape {csr.shape}: rows must be S*A for S = {S} columns"
            )
        A = n_rows // S
        if A == 0:
            raise ValidationError(f"sparse P has shape {csr.shape}: no actions")
        csr.sum_duplicates()
        csr.sort_indices()

        def locate(k: int) -> str:
            row = int(np.searchsorted(csr.indptr, k, side="right") - 1)
            return f"[{row // A}, {row % A}, {int(csr.indices[k])}]"

        _check_finite_nonneg(csr.data, "P", locate)
        csr.eliminate_zeros()
        return csr, S, A
    arr = array(P, "P")
    _real_dtype(arr.dtype, "P")
    arr = arr.astype(np.float64)
    if arr.ndim != 3 or arr.shape[0] != arr.shape[2]:
        raise ValidationError(f"dense P must have shape (S, A, S), got {arr.shape}")
    S, A, _ = arr.shape
    if S == 0 or A == 0:
        raise ValidationError(f"P has shape {arr.shape}: needs at least one state and one action")
    flat = arr.reshape(-1)
    _check_finite_nonneg(flat, "P", lambda k: _index_str(k, arr.shape))
    csr = sp.csr_array(arr.reshape(S * A, S))
    csr.sort_indices()
    return csr, S, A


def _check_rows(csr: sp.csr_array, S: int, A: int, name: str = "P", start: int = 0) -> None:
    sums = np.asarray(csr.sum(axis=1), dtype=np.float64).reshape(-1)
    bad = np.abs(sums - 1.0) > ROW_SUM_TOL
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise ValidationError(
            f"{name}[{start + k // A}, {k % A}, :] sums to {sums[k]:.10g}, expected 1 "
            f"(tolerance {ROW_SUM_TOL:g})"
        )


def canonical_block(
    P: Any, r: Any, start: int, n_states: int, n_actions: int, *, copy: bool = True
) -> tuple[sp.csr_array, FloatArray]:
    """Validate the rows of states ``start .. start+n-1`` of a model too big for one process.

    ``P`` is a sparse ``(n*A, S)`` block of the ``(S*A, S)`` matrix (global columns) and ``r``
    its ``(n, A)`` rewards; the same invariants as :class:`MDP` are checked, with messages
    naming global state indices. Returns the canonical float64 CSR (duplicates summed,
    indices sorted, zeros dropped; int32 indices while they fit: 12 bytes per entry) and a
    read-only ``r``; ``copy=False`` canonicalises a
    float64 CSR ``P`` in place (for rows the caller built and hands over); with ``copy=True``
    the block's structure is checked as in :class:`MDP` before scipy reads it.
    """
    A = n_actions
    if not sp.issparse(P) or P.ndim != 2 or P.shape[1] != n_states or P.shape[0] % A:
        shape = getattr(P, "shape", None)
        raise ValidationError(
            f"P block must be a sparse (n*A, S) matrix with S = {n_states}, A = {A}, "
            f"got {type(P).__name__} of shape {shape}"
        )
    n = P.shape[0] // A
    csr = _sparse_csr(P) if copy else sp.csr_array(P, dtype=np.float64, copy=False)
    csr.sum_duplicates()
    csr.sort_indices()

    def locate(k: int) -> str:
        row = int(np.searchsorted(csr.indptr, k, side="right") - 1)
        return f"[{start + row // A}, {row % A}, {int(csr.indices[k])}]"

    _check_finite_nonneg(csr.data, "P", locate)
    csr.eliminate_zeros()
    _check_rows(csr, n_states, A, start=start)
    reward = _canonical_r(r, n, A)
    csr = _compact(csr)
    for arr in (csr.data, csr.indices, csr.indptr):
        _readonly(arr)
    return csr, _readonly(reward)


def _compact(csr: sp.csr_array) -> sp.csr_array:
    """``csr`` with int32 ``indices``/``indptr`` while they fit (12 bytes per entry, not 16).

    Every sweep reads the indices once, so this is a quarter less memory traffic.
    """
    if max(csr.shape[1], csr.nnz) < 2**31 and csr.indices.dtype != np.int32:
        return sp.csr_array(
            (csr.data, csr.indices.astype(np.int32), csr.indptr.astype(np.int32)),
            shape=csr.shape,
        )
    return csr


@dataclass(frozen=True)
class Grid:
    """Geometry of a grid world, kept for plots and text renderings.

    Attributes
    ----------
    layout : tuple of str
        The ASCII map, top row first (``.`` free, ``#`` obstacle, ``G`` goal, ``~`` puddle).
    cells : (S, 2) int array
        ``(row, column)`` of each state of one stage, in state order.
    n_stages : int
        Number of task stages; state ``i*S + x`` is cell ``x`` in stage ``i``.
    stage_titles : tuple of str
        One title per stage (empty for a plain grid).
    stage_goals : tuple of int
        The cell (stage-0 state index) each stage heads for; plots shade it instead of ``G``.
    """

    layout: tuple[str, ...]
    cells: IntArray
    n_stages: int = 1
    stage_titles: tuple[str, ...] = ()
    stage_goals: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        """Check the geometry once, when it is made (or loaded), not when a plot needs it."""
        layout = self.layout
        if not isinstance(layout, (tuple, list)) or not layout:
            raise ValidationError(
                f"grid layout must be a non-empty list of rows, got {_shown(layout)}"
            )
        if not all(isinstance(row, str) for row in layout):
            raise ValidationError("grid layout rows must be strings")
        width = len(layout[0])
        if width == 0 or any(len(row) != width for row in layout):
            raise ValidationError("grid layout rows must be non-empty and of equal length")
        bad = set("".join(layout)) - GRID_CHARS
        if bad:
            raise ValidationError(
                f"grid layout holds {sorted(bad)[0]!r}, expected only {sorted(GRID_CHARS)}"
            )
        cells = np.asarray(self.cells)
        if cells.dtype == bool or not np.issubdtype(cells.dtype, np.integer):
            raise ValidationError(f"grid cells must be an integer array, got dtype {cells.dtype}")
        if cells.ndim != 2 or cells.shape[1] != 2 or cells.shape[0] == 0:
            raise ValidationError(f"grid cells must have shape (S, 2), got {cells.shape}")
        rows, cols = cells[:, 0], cells[:, 1]
        outside = np.flatnonzero((rows < 0) | (rows >= len(layout)) | (cols < 0) | (cols >= width))
        if outside.size:
            x = int(outside[0])
            raise ValidationError(
                f"grid cells[{x}] is {cells[x].tolist()}, outside the {len(layout)}x{width} layout"
            )
        flat = np.frombuffer("".join(layout).encode("ascii"), dtype=np.uint8)
        walls = np.flatnonzero(flat[rows * width + cols] == ord("#"))
        if walls.size:
            x = int(walls[0])
            raise ValidationError(f"grid cells[{x}] = {cells[x].tolist()} is an obstacle '#'")
        if np.unique(rows * width + cols).size != cells.shape[0]:
            raise ValidationError("grid cells repeat a cell")
        canonical = np.array(cells, dtype=np.int64)
        canonical.flags.writeable = False
        n = self.n_stages
        if isinstance(n, (bool, np.bool_)) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValidationError(f"grid n_stages must be an integer >= 1, got {n!r}")
        titles = tuple(self.stage_titles)
        if not all(isinstance(t, str) for t in titles) or len(titles) not in (0, n):
            raise ValidationError(f"grid stage_titles must be {n} strings (or none)")
        goals = tuple(self.stage_goals)
        if len(goals) not in (0, n):
            raise ValidationError(f"grid stage_goals has {len(goals)} entries, expected {n}")
        for k, g in enumerate(goals):
            ok = isinstance(g, (int, np.integer)) and not isinstance(g, (bool, np.bool_))
            if not ok or not 0 <= g < cells.shape[0]:
                raise ValidationError(
                    f"grid stage_goals[{k}] is {g!r}, expected a state 0..{cells.shape[0] - 1}"
                )
        object.__setattr__(self, "layout", tuple(layout))
        object.__setattr__(self, "cells", canonical)
        object.__setattr__(self, "n_stages", int(n))
        object.__setattr__(self, "stage_titles", titles)
        object.__setattr__(self, "stage_goals", tuple(int(g) for g in goals))

    @property
    def n_rows(self) -> int:
        """Number of rows of the layout."""
        return len(self.layout)

    @property
    def n_cols(self) -> int:
        """Number of columns of the layout (all rows have the same length)."""
        return len(self.layout[0])

    @property
    def n_cells(self) -> int:
        """States per stage."""
        return int(self.cells.shape[0])

    def cells_of(self, char: str) -> list[tuple[int, int]]:
        """``(row, column)`` of every map cell holding ``char``."""
        return [(i, j) for i, row in enumerate(self.layout) for j, c in enumerate(row) if c == char]

    def state_at(self, row: int, col: int) -> int | None:
        """The stage-0 state index of a cell, or ``None`` for an obstacle."""
        hit = np.flatnonzero((self.cells[:, 0] == row) & (self.cells[:, 1] == col))
        return int(hit[0]) if hit.size else None

    def with_stages(
        self, n_stages: int, titles: tuple[str, ...], goals: tuple[int, ...] = ()
    ) -> Grid:
        """The same map repeated over ``n_stages`` task stages (state ``i*S + x``)."""
        return dataclasses.replace(
            self, n_stages=n_stages, stage_titles=tuple(titles), stage_goals=tuple(goals)
        )

    def goal_cells(self, stage: int = 0) -> list[tuple[int, int]]:
        """``(row, column)`` cells to shade as the goal of ``stage``."""
        if self.stage_goals:
            x = self.stage_goals[stage]
            return [(int(self.cells[x, 0]), int(self.cells[x, 1]))]
        return self.cells_of("G")


@dataclass(frozen=True, init=False, eq=False)
class MDP:
    """A finite discounted Markov decision problem ``(X, A, P, r, gamma)``.

    Parameters
    ----------
    P : array_like (S, A, S) or sparse matrix (S*A, S)
        ``P[x, a, y] = P(X(t+1) = y | X(t) = x, A(t) = a)``. Each row must sum to 1
        within :data:`ROW_SUM_TOL`; entries must be finite and non-negative.
    r : array_like (S, A) or (S,)
        Expected reward ``r(x, a)``; a state reward ``(S,)`` is broadcast to every action.
    gamma : float
        Discount in ``[0, 1]``. ``gamma = 1`` is stored, but the infinite-horizon
        methods refuse it with a clear error (see :func:`mdpkit._validate.require_discounted`).
    state_labels, action_labels : sequence of str, optional
        Human labels; defaults are ``"0", "1", ...`` and ``"a0", "a1", ...``.
    geometry : Grid, optional
        Grid geometry for plots (set by :mod:`mdpkit.worlds`).

    Examples
    --------
    >>> import numpy as np
    >>> m = MDP(np.ones((2, 1, 2)) / 2, np.array([[0.0], [1.0]]), 0.9)
    >>> m.n_states, m.n_actions, m.P.shape
    (2, 1, (2, 2))
    """

    P: sp.csr_array
    r: FloatArray
    gamma: float
    state_labels: tuple[str, ...]
    action_labels: tuple[str, ...]
    geometry: Grid | None = field(default=None)

    def __init__(
        self,
        P: Any,
        r: Any,
        gamma: float,
        *,
        state_labels: Any = None,
        action_labels: Any = None,
        geometry: Grid | None = None,
    ) -> None:
        self._init(P, r, gamma, state_labels, action_labels, geometry, copy=True)

    @classmethod
    def _adopt(
        cls,
        P: sp.csr_array,
        r: FloatArray,
        gamma: float,
        *,
        state_labels: Any = None,
        action_labels: Any = None,
    ) -> MDP:
        """An MDP that takes over ``P`` (a float64 CSR ``(S*A, S)``) and ``r`` ``(S, A)``.

        Internal: for code that builds a model's arrays itself and hands them over (the
        Cassandra reader), so that a big model is not held twice. The checks, messages and
        the canonical form are those of the constructor (duplicates summed, indices sorted,
        zeros dropped, rows summing to 1, int32 indices while they fit), applied in place:
        the caller must not keep, change or share the arrays, which become read-only (their
        dtypes already canonical, they are the model's own). The public constructor always
        copies what it is given.
        """
        new = object.__new__(cls)
        new._init(P, r, gamma, state_labels, action_labels, None, copy=False)
        return new

    def _init(
        self,
        P: Any,
        r: Any,
        gamma: Any,
        state_labels: Any,
        action_labels: Any,
        geometry: Grid | None,
        *,
        copy: bool,
    ) -> None:
        csr, S, A = _canonical_P(P, copy=copy)
        _check_rows(csr, S, A)
        csr = _compact(csr)
        reward = _canonical_r(r, S, A, copy=copy)
        g = discount(gamma)
        for arr in (csr.data, csr.indices, csr.indptr):
            _readonly(arr)
        if geometry is not None and geometry.n_cells * geometry.n_stages != S:
            raise ValidationError(
                f"geometry describes {geometry.n_cells * geometry.n_stages} states, P has {S}"
            )
        object.__setattr__(self, "P", csr)
        object.__setattr__(self, "r", _readonly(reward))
        object.__setattr__(self, "gamma", g)
        object.__setattr__(self, "state_labels", _labels(state_labels, S, "state_labels"))
        object.__setattr__(self, "action_labels", _labels(action_labels, A, "action_labels", "a"))
        object.__setattr__(self, "geometry", geometry)

    # ----------------------------------------------------------------- basics
    @property
    def n_states(self) -> int:
        """Number of states ``S`` (rows of ``r``)."""
        return int(self.r.shape[0])

    @property
    def n_actions(self) -> int:
        """Number of actions ``A`` (columns of ``r``)."""
        return int(self.r.shape[1])

    @property
    def nnz(self) -> int:
        """Number of stored non-zero transition probabilities, nnz(P)."""
        return int(self.P.nnz)

    def __repr__(self) -> str:
        """Summarize the model by its sizes, nnz(P) and discount (not its arrays)."""
        return (
            f"MDP(n_states={self.n_states}, n_actions={self.n_actions}, "
            f"nnz={self.nnz}, gamma={self.gamma})"
        )

    def dense_P(self) -> FloatArray:
        """``P`` as a dense ``(S, A, S)`` array (memory ``S*A*S`` floats: small models only)."""
        dense: FloatArray = self.P.toarray()
        return dense.reshape(self.n_states, self.n_actions, self.n_states)

    def transition(self, a: int) -> sp.csr_array:
        """The ``(S, S)`` CSR matrix ``P_a`` with entries ``P[x, a, y]``."""
        a = self._check_action(a)
        return sp.csr_array(self.P[np.arange(self.n_states) * self.n_actions + a])

    def with_reward(self, r: Any) -> MDP:
        """A copy with reward ``r`` of shape ``(S, A)``, or ``(S,)`` broadcast to every action."""
        return self._replace(r=_canonical_r(r, self.n_states, self.n_actions))

    def with_gamma(self, gamma: float) -> MDP:
        """A copy with discount ``gamma``."""
        return self._replace(gamma=discount(gamma))

    def with_geometry(self, geometry: Grid | None) -> MDP:
        """A copy carrying other plot geometry."""
        return MDP(
            self.P,
            self.r,
            self.gamma,
            state_labels=self.state_labels,
            action_labels=self.action_labels,
            geometry=geometry,
        )

    def _replace(self, **changes: Any) -> MDP:
        new = object.__new__(MDP)
        for f in ("P", "r", "gamma", "state_labels", "action_labels", "geometry"):
            object.__setattr__(new, f, changes.get(f, getattr(self, f)))
        if isinstance(new.r, np.ndarray):
            _readonly(new.r)
        return new

    def _check_action(self, a: Any) -> int:
        return index(a, "action", self.n_actions, what="action")

    # --------------------------------------------------------------- sampling
    @cached_property
    def _search_key(self) -> FloatArray:
        """Monotone sampling key: ``row + (running sum of P.data within the row)``.

        Row ``k``'s entries lie in ``(k, k+1]`` with its last entry exactly ``k+1``, so one
        ``searchsorted`` over the whole array samples any batch of rows at once.
        """
        indptr = self.P.indptr
        counts = np.diff(indptr)
        c = np.cumsum(self.P.data)
        before = np.concatenate(([0.0], c))[indptr[:-1]]
        key = c - np.repeat(before, counts)
        key[indptr[1:] - 1] = 1.0
        key += np.repeat(np.arange(counts.size, dtype=np.float64), counts)
        return _readonly(key)

    def step(self, x: Any, a: Any, rng: Any) -> tuple[Any, Any]:
        """Sample ``(y, reward)`` for one pair or for arrays of states and actions [``MDPStep``].

        ``x`` and ``a`` are scalars or integer arrays of one shape (e.g. the handout's column
        vectors ``(n, 1)``); the results have that shape. ``y ~ P[x, a, :]`` by inverse-CDF
        search in CSR row ``x*A + a``, vectorised over the batch (one ``searchsorted`` over
        ``nnz(P)`` keys: ``O(n log nnz)``); ``reward = r[x, a]`` (rewards are deterministic).
        Row sums are formed in float64, so probabilities are resolved to about
        ``1e-16 * nnz(P)`` — far below sampling noise.
        """
        gen = as_generator(rng)
        scalar = np.ndim(x) == 0 and np.ndim(a) == 0
        x_arr, a_arr = np.asarray(x), np.asarray(a)
        if x_arr.shape != a_arr.shape:
            raise ValidationError(
                f"x and a must be scalars or arrays of equal shape, got shapes "
                f"{x_arr.shape} and {a_arr.shape}"
            )
        shape = x_arr.shape
        xs = index_array(x_arr.reshape(-1), "x", self.n_states)
        acts = index_array(a_arr.reshape(-1), "a", self.n_actions)
        rows = xs.astype(np.int64) * self.n_actions + acts.astype(np.int64)
        y = _sample_rows(
            self.P.indptr, self.P.indices, self._search_key, rows, gen.random(rows.size)
        )
        rew = self.r[xs.astype(np.int64), acts.astype(np.int64)]
        if scalar:
            return int(y[0]), float(rew[0])
        return y.reshape(shape), rew.reshape(shape)


def _sample_rows(
    indptr: IntArray, indices: IntArray, key: FloatArray, rows: IntArray, u: FloatArray
) -> IntArray:
    """Vectorised inverse-CDF sampling of one column per CSR row (no Python loop)."""
    pos = np.searchsorted(key, rows + u, side="right")
    pos = np.clip(pos, indptr[rows], indptr[rows + 1] - 1)
    out: IntArray = indices[pos].astype(np.int64)
    return out


def _canonical_r(r: Any, S: int, A: int, *, copy: bool = True) -> FloatArray:
    """``r`` as a float64 ``(S, A)`` array: a copy, or ``r`` itself if ``copy=False`` allows."""
    return reward_array(r, "r", S, A, copy=copy)


def _factor(observed: Any, S: int) -> IntArray:
    """Validate an observed-factor array: ``(S,)`` integers covering ``0 .. X-1``."""
    arr = np.asarray(observed)
    if arr.dtype.kind not in "iu":
        raise ValidationError(f"observed must be an integer array, got dtype {arr.dtype}")
    if arr.shape != (S,):
        raise ValidationError(f"observed must have shape ({S},), got {arr.shape}")
    x = arr.astype(np.int64)
    if S and x.min() < 0:
        k = int(np.argmax(x < 0))
        raise ValidationError(f"observed[{k}] = {int(x[k])} is negative")
    n_x = int(x.max()) + 1 if S else 0
    used = np.bincount(x, minlength=n_x) > 0
    if not used.all():
        raise ValidationError(
            f"observed value {int(np.argmin(used))} is used by no state "
            f"(values must cover 0 .. {n_x - 1})"
        )
    return _readonly(x)


@dataclass(frozen=True, eq=False)
class Factor:
    """The index arrays of a fully observed factor: state ``s`` is ``(x[s], y[s])``.

    Attributes
    ----------
    x, y : (S,) int arrays
        The observed value of each state and its rank among the states of that value.
    n_x, n_y : int
        ``X`` values of ``x``; ``Y`` the largest number of states sharing one ``x``.
    states : (X, Y) int array
        ``states[x, y]`` is the state ``(x, y)``, or ``-1`` where ``x`` has fewer states.
    """

    x: IntArray
    y: IntArray
    n_x: int
    n_y: int
    states: IntArray

    @classmethod
    def of(cls, observed: IntArray) -> Factor:
        """Rank the states of each observed value in index order: cost ``O(S log S)``."""
        x = np.asarray(observed, dtype=np.int64)
        S = x.shape[0]
        order = np.argsort(x, kind="stable")
        counts = np.bincount(x)
        starts = np.concatenate(([0], np.cumsum(counts)[:-1]))
        y = np.empty(S, dtype=np.int64)
        y[order] = np.arange(S, dtype=np.int64) - np.repeat(starts, counts)
        n_x, n_y = int(counts.shape[0]), int(counts.max()) if S else 0
        states = np.full((n_x, n_y), -1, dtype=np.int64)
        states[x, y] = np.arange(S, dtype=np.int64)
        return cls(_readonly(x.copy()), _readonly(y), n_x, n_y, _readonly(states))


@dataclass(frozen=True, init=False, eq=False)
class POMDP:
    """A finite POMDP: an :class:`MDP` plus ``O[y, a, z] = P(Z(t+1)=z | X(t+1)=y, A(t)=a)``.

    Parameters
    ----------
    mdp : MDP
        The underlying (hidden-state) model.
    O : array_like (S, A, Z)
        Observation probabilities; every ``O[y, a, :]`` must sum to 1.
    start : array_like (S,), optional
        Initial belief; uniform when omitted.
    observation_labels : sequence of str, optional
    observed : array_like (S,) of int, optional
        A fully observed state factor (mixed observability, Ong et al. 2010): state ``s``
        is the pair ``(x, y)`` with ``x = observed[s]``, and after every step the agent sees
        ``x`` of the new state beside the observation ``z``. Values run over ``0 .. X-1``,
        each used at least once; ``y`` is the rank of ``s`` among the states of its ``x``
        (:attr:`factor`). ``None`` (default): no observed factor.
    """

    mdp: MDP
    O: FloatArray
    start: FloatArray
    observation_labels: tuple[str, ...]
    observed: IntArray | None

    def __init__(
        self,
        mdp: MDP,
        O: Any,
        *,
        start: Any = None,
        observation_labels: Any = None,
        observed: Any = None,
    ) -> None:
        if not isinstance(mdp, MDP):
            raise ValidationError(f"mdp must be an mdpkit.MDP, got {type(mdp).__name__}")
        S, A = mdp.n_states, mdp.n_actions
        arr = array(O, "O")
        _real_dtype(arr.dtype, "O")
        arr = np.array(arr, dtype=np.float64)
        if arr.ndim != 3 or arr.shape[:2] != (S, A) or arr.shape[2] == 0:
            raise ValidationError(f"O must have shape (S, A, Z) = ({S}, {A}, Z), got {arr.shape}")
        flat = arr.reshape(-1)
        _check_finite_nonneg(flat, "O", lambda k: _index_str(k, arr.shape))
        sums = arr.sum(axis=2)
        bad = np.abs(sums - 1.0) > ROW_SUM_TOL
        if bad.any():
            y, a = (int(v) for v in np.argwhere(bad)[0])
            raise ValidationError(
                f"O[{y}, {a}, :] sums to {sums[y, a]:.10g}, expected 1 (tolerance {ROW_SUM_TOL:g})"
            )
        if start is None:
            b0 = np.full(S, 1.0 / S)
        else:
            b0 = np.asarray(start)
            _real_dtype(b0.dtype, "start")
            b0 = np.array(b0, dtype=np.float64)
            if b0.shape != (S,):
                raise ValidationError(f"start must have shape ({S},), got {b0.shape}")
            _check_finite_nonneg(b0, "start", lambda k: f"[{k}]")
            if abs(b0.sum() - 1.0) > ROW_SUM_TOL:
                raise ValidationError(
                    f"start sums to {b0.sum():.10g}, expected 1 (tolerance {ROW_SUM_TOL:g})"
                )
        object.__setattr__(self, "mdp", mdp)
        object.__setattr__(self, "O", _readonly(arr))
        object.__setattr__(self, "start", _readonly(b0))
        object.__setattr__(self, "observed", None if observed is None else _factor(observed, S))
        object.__setattr__(
            self,
            "observation_labels",
            _labels(observation_labels, arr.shape[2], "observation_labels", "o"),
        )

    @property
    def n_states(self) -> int:
        """Number of hidden states ``S`` of the underlying MDP."""
        return self.mdp.n_states

    @property
    def n_actions(self) -> int:
        """Number of actions ``A`` of the underlying MDP."""
        return self.mdp.n_actions

    @property
    def n_observations(self) -> int:
        """Number of observations ``Z`` (last axis of ``O``, shape ``(S, A, Z)``)."""
        return int(self.O.shape[2])

    @property
    def gamma(self) -> float:
        """Discount factor of the underlying MDP."""
        return self.mdp.gamma

    @cached_property
    def factor(self) -> Factor | None:
        """The observed factor as index arrays (:class:`Factor`), or ``None`` without one."""
        return None if self.observed is None else Factor.of(self.observed)

    def __repr__(self) -> str:
        """Summarize the model by its sizes and discount (not its arrays)."""
        return (
            f"POMDP(n_states={self.n_states}, n_actions={self.n_actions}, "
            f"n_observations={self.n_observations}, gamma={self.gamma})"
        )


register_model(MDP)
register_model(POMDP)
