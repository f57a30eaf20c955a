"""Lazy access to mpi4py, with an install hint when it is missing."""

from __future__ import annotations

from typing import Any

__all__ = ["INSTALL_HINT", "mpi", "world"]

INSTALL_HINT = (
    "mdpkit.distributed needs mpi4py and an MPI library: pip install 'mdpkit[mpi]' "
    "(mpi4py + mpich), or mpi4py built against your cluster's MPI"
)


def mpi() -> Any:
    """The ``mpi4py.MPI`` module, imported on first use.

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
