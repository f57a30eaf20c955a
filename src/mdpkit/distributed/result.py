"""Distributed results: each rank's block of the solution, gathered on one rank or written."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mdpkit._result import freeze
from mdpkit._typing import FloatArray, IntArray
from mdpkit._util import atomic_write, atomic_write_text
from mdpkit.distributed._mpi import mpi
from mdpkit.distributed.guard import collective
from mdpkit.errors import ParseError, ValidationError
from mdpkit.planning.result import Solution

__all__ = ["BlockSolution", "gather_solution", "read_solution", "write_solution"]

SUMMARY = "solution.json"


@dataclass(frozen=True)
class BlockSolution:
    """One rank's part of a distributed solution; the scalars are global (equal on all ranks).

    Attributes
    ----------
    V : (n,) float array
        Values of states ``start .. stop - 1``.
    Q : (n, A) float array
        ``Q = r + gamma P V`` on those states.
    policy : (n,) int array
        Greedy actions of ``Q`` (ties within ``2 * tol`` to the lowest action).
    start, stop, n_states : int
        This rank's block and ``S``.
    iterations, sweeps : int
        Bellman sweeps (value iteration) or improvement steps (modified policy iteration);
        passes over ``P`` of either kind.
    seconds : float
        Wall-clock time of the solve (the slowest rank).
    residual : float
        Global sup-norm Bellman residual ``max_x |max_a Q(x, a) - V(x)|``.
    error_bound : float
        Certified ``max |V - V*|`` over all states (MacQueen bounds).
    converged : bool
    method, message : str
    exchange : str
        ``"halo"`` or ``"allgather"``.
    bytes_per_sweep : int
        Bytes all ranks together send per sweep.
    n_ranks : int
    """

    V: FloatArray
    Q: FloatArray
    policy: IntArray
    start: int
    stop: int
    n_states: int
    iterations: int
    sweeps: int
    seconds: float
    residual: float
    error_bound: float
    converged: bool
    method: str
    message: str
    exchange: str
    bytes_per_sweep: int
    n_ranks: int

    def __post_init__(self) -> None:
        """Make the arrays read-only."""
        freeze(self)


def _whole(parts: BlockSolution, V: FloatArray, Q: FloatArray, policy: IntArray) -> Solution:
    return Solution(
        V=V,
        Q=Q,
        policy=policy,
        iterations=parts.iterations,
        seconds=parts.seconds,
        residual=parts.residual,
        converged=parts.converged,
        method=parts.method,
        error_bound=parts.error_bound,
        message=parts.message,
        sweeps=parts.sweeps,
    )


def gather_solution(result: BlockSolution, comm: Any, root: int = 0) -> Solution | None:
    """Assemble the whole :class:`~mdpkit.Solution` on ``root`` (``None`` elsewhere).

    Collective: three ``Gatherv`` calls (``V``, ``Q``, ``policy``); ``root`` then holds
    ``S * (A + 2)`` numbers, so for models that do not fit one process use
    :func:`write_solution` instead.
    """
    MPI = mpi()
    A = result.Q.shape[1]
    counts = np.array(comm.allgather(result.stop - result.start), dtype=np.int64)
    displs = np.concatenate(([0], np.cumsum(counts)[:-1]))
    mine = root == comm.rank
    S = result.n_states
    V = np.empty(S) if mine else None
    Q = np.empty((S, A)) if mine else None
    pol = np.empty(S, dtype=np.int64) if mine else None
    comm.Gatherv(np.ascontiguousarray(result.V), [V, counts, displs, MPI.DOUBLE], root=root)
    comm.Gatherv(np.ascontiguousarray(result.Q), [Q, counts * A, displs * A, MPI.DOUBLE], root=root)
    comm.Gatherv(np.ascontiguousarray(result.policy), [pol, counts, displs, MPI.INT64_T], root=root)
    if not mine:
        return None
    assert V is not None and Q is not None and pol is not None
    return _whole(result, V, Q, pol)


def _part_name(rank: int) -> str:
    return f"part-{rank:05d}.npz"


def _summary(result: BlockSolution, comm: Any) -> dict[str, Any]:
    return {
        "format": "mdpkit-distributed-solution",
        "n_states": result.n_states,
        "n_ranks": result.n_ranks,
        "bounds": comm.allgather([result.start, result.stop]),
        "files": [_part_name(p) for p in range(comm.size)],
        "method": result.method,
        "iterations": result.iterations,
        "sweeps": result.sweeps,
        "seconds": result.seconds,
        "residual": result.residual,
        "error_bound": result.error_bound,
        "converged": result.converged,
        "message": result.message,
        "exchange": result.exchange,
        "bytes_per_sweep": result.bytes_per_sweep,
    }


def write_solution(result: BlockSolution, folder: str | os.PathLike[str], comm: Any) -> Path:
    """Every rank writes its block to ``folder/part-RRRRR.npz``; rank 0 then ``solution.json``.

    Collective. The folder must exist. Each file is written atomically and the summary
    last, after every rank has written its part, so a folder with ``solution.json`` is
    complete. Read it back with :func:`read_solution`.

    Raises
    ------
    ValidationError
        On every rank when ``folder`` is missing on some rank, or a write fails there.
    """
    path = Path(folder)

    def write_part() -> None:
        if not path.is_dir():
            raise ValidationError(f"output folder {str(path)!r} does not exist")
        arrays: dict[str, Any] = {
            "start": np.array(result.start),
            "stop": np.array(result.stop),
            "V": result.V,
            "Q": result.Q,
            "policy": result.policy,
        }
        atomic_write(path / _part_name(comm.rank), lambda fh: np.savez(fh, **arrays))

    collective(comm, write_part)
    summary = _summary(result, comm)

    def write_summary() -> None:
        if comm.rank == 0:
            atomic_write_text(path / SUMMARY, json.dumps(summary) + "\n")

    collective(comm, write_summary)
    return path


def read_solution(folder: str | os.PathLike[str]) -> Solution:
    """Assemble the :class:`~mdpkit.Solution` written by :func:`write_solution` (one process).

    Raises
    ------
    ParseError
        When ``solution.json`` or a part is missing or does not match the summary.
    """
    path = Path(folder)
    file = path / SUMMARY
    if not file.is_file():
        raise ParseError(f"{path}: no {SUMMARY} (not a distributed solution, or unfinished)")
    meta = json.loads(file.read_text(encoding="utf-8"))
    Vs, Qs, pols = [], [], []
    for name, (lo, hi) in zip(meta["files"], meta["bounds"], strict=True):
        part = path / name
        if not part.is_file():
            raise ParseError(f"{part}: missing part of a distributed solution")
        with np.load(part, allow_pickle=False) as z:
            if (int(z["start"]), int(z["stop"])) != (lo, hi):
                raise ParseError(f"{part}: holds states {int(z['start'])}..{int(z['stop'])}")
            Vs.append(z["V"])
            Qs.append(z["Q"])
            pols.append(z["policy"])
    return Solution(
        V=np.concatenate(Vs),
        Q=np.concatenate(Qs),
        policy=np.concatenate(pols).astype(np.int64),
        iterations=int(meta["iterations"]),
        seconds=float(meta["seconds"]),
        residual=float(meta["residual"]),
        converged=bool(meta["converged"]),
        method=str(meta["method"]),
        error_bound=float(meta["error_bound"]),
        message=str(meta["message"]),
        sweeps=int(meta["sweeps"]),
    )
