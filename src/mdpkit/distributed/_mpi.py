"""Lazy access to mpi4py, with an install hint when it is missing."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

__all__ = ["INSTALL_HINT", "mpi", "share_cores", "world"]

INSTALL_HINT = (
    "mdpkit.distributed needs mpi4py and an MPI library: pip install 'mdpkit[mpi]' "
    "(mpi4py + mpich), or mpi4py built against your cluster's MPI"
)


def mpi() -> Any:
    """Return the ``mpi4py.MPI`` module, imported on first use.

    Raises
    ------
    ImportError
        With :data:`INSTALL_HINT` when mpi4py is not installed.
    """
    try:
        from mpi4py import MPI
    except ImportError as exc:
        raise ImportError(f"{INSTALL_HINT} ({exc})") from None
    return MPI


def world(comm: Any = None) -> Any:
    """``comm`` if given, else ``MPI.COMM_WORLD``."""
    return mpi().COMM_WORLD if comm is None else comm


def _max_threads() -> int:
    """Numba's thread pool size (``NUMBA_NUM_THREADS``, by default the number of cores)."""
    import numba

    return int(numba.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]


@contextmanager
def share_cores(comm: Any) -> Iterator[int]:
    """Give each rank ``cores // ranks on this node`` numba threads (at least 1) meanwhile.

    Ranks on one node that each start a full numba thread pool oversubscribe the cores, and
    a rank spinning in a collective then waits for threads that cannot run (sweeps of small
    blocks measured up to 100x slower). Yields the thread count; restores numba's setting
    afterwards.
    """
    import numba

    node = comm.Split_type(mpi().COMM_TYPE_SHARED)
    try:
        per_rank = max(1, _max_threads() // node.size)
    finally:
        node.Free()
    before = numba.get_num_threads()
    numba.set_num_threads(min(per_rank, _max_threads()))
    try:
        yield numba.get_num_threads()
    finally:
        numba.set_num_threads(before)
