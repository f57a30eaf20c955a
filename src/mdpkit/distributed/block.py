"""One rank's rows of a model too big for one process, and the ways to build them.

A :class:`Block` holds the rows of states ``start .. stop - 1``: ``P`` of shape
``(n*A, S)`` (global column indices, the rows ``x*A + a`` of the full ``(S*A, S)`` matrix) and
``r`` of shape ``(n, A)``. No rank ever holds another rank's rows. Blocks come from a
generator callback (:func:`from_rows`), a sharded model folder (:func:`from_shards`), a grid
description (:func:`mdpkit.distributed.from_grid`) or, for tests and small runs, an in-memory
model (:func:`from_mdp`). Every constructor is collective: all ranks call it, each validates
its own rows, and a failure on any rank raises the same error on every rank.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp

from mdpkit._typing import FloatArray, IntArray
from mdpkit._validate import discount, integer, require_mdp
from mdpkit.distributed._mpi import world
from mdpkit.distributed.guard import collective
from mdpkit.distributed.partition import block_offsets
from mdpkit.errors import ValidationError
from mdpkit.model import MDP, canonical_block

__all__ = ["Block", "from_mdp", "from_rows", "from_shards"]

RowsCallback = Callable[[int, int], tuple[Any, Any]]


@dataclass(frozen=True, eq=False)
class Block:
    """The rows of one rank.

    Attributes
    ----------
    comm : mpi4py communicator
        The ranks sharing the model.
    offsets : (size + 1,) int array
        Rank ``p`` owns states ``offsets[p] .. offsets[p+1] - 1``.
    P : CSR (n*A, S)
        This rank's transition rows, global column indices.
    r : (n, A) float array
        This rank's rewards.
    gamma : float
        Discount.
    action_labels : tuple of str
        One label per action.
    """

    comm: Any
    offsets: IntArray
    P: sp.csr_array
    r: FloatArray
    gamma: float
    action_labels: tuple[str, ...]

    @property
    def start(self) -> int:
        """First state of this rank."""
        return int(self.offsets[self.comm.rank])

    @property
    def stop(self) -> int:
        """One past the last state of this rank."""
        return int(self.offsets[self.comm.rank + 1])

    @property
    def n_local(self) -> int:
        """States held by this rank, ``n``."""
        return self.stop - self.start

    @property
    def n_states(self) -> int:
        """``S``, all ranks together."""
        return int(self.offsets[-1])

    @property
    def n_actions(self) -> int:
        """``A``."""
        return int(self.r.shape[1])


def _dense_or_sparse(P: Any, n: int, S: int, A: int) -> Any:
    if sp.issparse(P):
        return P
    arr = np.asarray(P)
    if arr.ndim == 3 and arr.shape == (n, A, S):
        return sp.csr_array(arr.reshape(n * A, S))
    return P


def _labels(action_labels: Sequence[str] | None, A: int) -> tuple[str, ...]:
    if action_labels is None:
        return tuple(f"a{a}" for a in range(A))
    out = tuple(str(s) for s in action_labels)
    if len(out) != A:
        raise ValidationError(f"action_labels has {len(out)} entries, expected {A}")
    return out


def from_rows(
    rows: RowsCallback,
    n_states: int,
    n_actions: int,
    gamma: float,
    *,
    comm: Any = None,
    counts: Sequence[int] | None = None,
    action_labels: Sequence[str] | None = None,
) -> Block:
    """Build each rank's block by calling ``rows(start, stop)`` for its own states only.

    Parameters
    ----------
    rows : callable
        ``rows(start, stop) -> (P_block, r_block)``: ``P_block`` sparse ``((stop-start)*A, S)``
        (row ``(x - start)*A + a`` is ``P[x, a, :]``) or dense ``(stop-start, A, S)``;
        ``r_block`` of shape ``(stop-start, A)`` or ``(stop-start,)``.
    n_states, n_actions : int
        ``S`` and ``A`` of the whole model.
    gamma : float
        Discount.
    comm : mpi4py communicator, optional
        Default ``MPI.COMM_WORLD``.
    counts : sequence of int, optional
        States per rank (default: as even as possible, see
        :func:`~mdpkit.distributed.partition.block_offsets`).
    action_labels : sequence of str, optional

    Returns
    -------
    Block

    Raises
    ------
    MDPKitError
        On every rank when ``rows`` fails or returns rows breaking the model invariants on
        any rank; the message names the rank and the global state, e.g.
        ``rank 1: P[5, 0, :] sums to 0.9, expected 1 (tolerance 1e-09)``.

    Examples
    --------
    >>> import numpy as np, scipy.sparse as sp
    >>> def rows(start, stop):  # a ring: action 0 stays, action 1 moves right
    ...     x = np.arange(start, stop)
    ...     cols = np.stack([x, (x + 1) % 6], axis=1).ravel()
    ...     P = sp.csr_array((np.ones(cols.size), cols, np.arange(cols.size + 1)), (cols.size, 6))
    ...     return P, (x == 5)[:, None] * np.array([1.0, 0.0])
    >>> block = from_rows(rows, 6, 2, 0.9)
    >>> block.P.shape == (2 * block.n_local, 6)
    True
    """
    return _from_rows(rows, n_states, n_actions, gamma, comm, counts, action_labels, True)


def _from_rows(
    rows: RowsCallback,
    n_states: int,
    n_actions: int,
    gamma: float,
    comm: Any,
    counts: Sequence[int] | None,
    action_labels: Sequence[str] | None,
    copy: bool,
) -> Block:
    """:func:`from_rows`; ``copy=False`` when the rows are the builder's own (no second copy)."""
    comm = world(comm)

    def arguments() -> tuple[int, int, float, tuple[str, ...], IntArray]:
        S = integer(n_states, "n_states")
        A = integer(n_actions, "n_actions")
        if not callable(rows):
            raise ValidationError(f"rows must be callable as rows(start, stop), got {rows!r}")
        return (
            S,
            A,
            discount(gamma),
            _labels(action_labels, A),
            block_offsets(S, comm.size, counts),
        )

    S, A, g, labels, offsets = collective(comm, arguments)
    start, stop = int(offsets[comm.rank]), int(offsets[comm.rank + 1])

    def build() -> tuple[sp.csr_array, FloatArray]:
        out = rows(start, stop)
        if not isinstance(out, tuple) or len(out) != 2:
            raise ValidationError(
                f"rows({start}, {stop}) must return (P_block, r_block), got {type(out).__name__}"
            )
        P = _dense_or_sparse(out[0], stop - start, S, A)
        return canonical_block(P, out[1], start, S, A, copy=copy)

    P, r = collective(comm, build)
    return Block(comm, offsets, P, r, g, labels)


def from_mdp(mdp: MDP, *, comm: Any = None, counts: Sequence[int] | None = None) -> Block:
    """Each rank's block of an in-memory model (every rank holds ``mdp``: small models, tests).

    Examples
    --------
    >>> from mdpkit import worlds
    >>> from_mdp(worlds.lab("stochastic")).n_states
    16
    """
    m = require_mdp(mdp)
    A = m.n_actions

    def rows(start: int, stop: int) -> tuple[sp.csr_array, FloatArray]:
        return sp.csr_array(m.P[start * A : stop * A]), m.r[start:stop]

    return from_rows(
        rows, m.n_states, A, m.gamma, comm=comm, counts=counts, action_labels=m.action_labels
    )


def from_shards(
    folder: str | os.PathLike[str], *, comm: Any = None, counts: Sequence[int] | None = None
) -> Block:
    """Each rank reads its own rows from a folder written by :func:`mdpkit.io.save_sharded`.

    Rank 0 first checks the manifest and that the folder is complete and that every shard
    belongs to its model (:func:`mdpkit.io.shard.check_shards`); only then does each rank
    read the shards overlapping its block (the number of ranks need not equal the number of
    shards) through the loader of :func:`mdpkit.io.load_sharded`, with the same checks: each
    shard's SHA-256, its CSR structure and shapes, then the model invariants of its rows.

    Raises
    ------
    ParseError
        On every rank, before any rows are read, when the manifest is missing or breaks its
        schema, or a shard is missing, truncated or from another model; on every rank,
        before any sweep, when a shard read fails its SHA-256 or its arrays fail a check.

    Examples
    --------
    >>> import tempfile, mdpkit
    >>> with tempfile.TemporaryDirectory() as d:
    ...     _ = mdpkit.io.save_sharded(mdpkit.worlds.lab("stochastic"), d, 3)
    ...     from_shards(d).P.shape[1]
    16
    """
    from mdpkit.io.shard import check_shards, read_rows

    comm = world(comm)
    manifest = collective(comm, lambda: check_shards(folder) if comm.rank == 0 else None)
    manifest = comm.bcast(manifest, root=0)
    offsets = collective(comm, lambda: block_offsets(manifest.n_states, comm.size, counts))
    start, stop = int(offsets[comm.rank]), int(offsets[comm.rank + 1])
    S, A = manifest.n_states, manifest.n_actions

    def build() -> tuple[sp.csr_array, FloatArray]:
        P, r = read_rows(manifest, start, stop)
        return canonical_block(P, r, start, S, A, copy=False)

    P, r = collective(comm, build)
    return Block(comm, offsets, P, r, manifest.gamma, manifest.action_labels)
