"""Failure handling across ranks: agreed errors at phase boundaries, Abort inside a solve.

Two rules keep a failing rank from leaving the others blocked in a collective forever:

* :func:`collective` runs one phase (building or reading a block, checking a folder) on every
  rank, then exchanges one error slot per rank (one ``allgather``); if any rank failed, every
  rank raises the same :class:`~mdpkit.errors.MDPKitError`, naming the first failing rank.
* :func:`abort_on_error` wraps the iterations, where ranks meet in a collective every sweep:
  an exception there is printed as one line on stderr and ``COMM_WORLD.Abort(1)`` stops every
  rank (on a single rank the exception simply propagates).
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, TypeVar

from mdpkit.distributed._mpi import mpi
from mdpkit.errors import MDPKitError

__all__ = ["abort_on_error", "collective", "describe", "is_agreed"]

T = TypeVar("T")
_AGREED = "_mdpkit_raised_on_every_rank"


#: Seconds between writing the error line and ``Abort`` (lets mpiexec forward it).
ABORT_GRACE_SECONDS = 0.5


def is_agreed(exc: BaseException) -> bool:
    """Whether ``exc`` was raised by :func:`collective`, hence on every rank at once."""
    return bool(getattr(exc, _AGREED, False))


def describe(exc: BaseException) -> str:
    """One line for an exception: the message of an :class:`MDPKitError`, else ``Type: message``."""
    text = str(exc) if isinstance(exc, MDPKitError) else f"{type(exc).__name__}: {exc}"
    return " ".join(text.split()) or type(exc).__name__


def collective(comm: Any, fn: Callable[[], T]) -> T:
    """Run ``fn()`` on every rank; raise the same error on every rank if any rank failed.

    Parameters
    ----------
    comm : mpi4py communicator
    fn : callable
        The phase to run; it must not itself call collectives that a failing rank would skip.

    Returns
    -------
    object
        ``fn()``'s value on this rank.

    Raises
    ------
    MDPKitError
        On every rank when ``fn`` raised on some rank: the class of the first failing rank's
        error if it is an :class:`MDPKitError` (else :class:`MDPKitError`), its message
        prefixed by ``rank R:`` unless every rank failed with the same message. Costs one
        ``allgather``.
    """
    value: T | None = None
    slot: tuple[type[MDPKitError], str] | None = None
    try:
        value = fn()
    except Exception as exc:
        cls = type(exc) if isinstance(exc, MDPKitError) else MDPKitError
        slot = (cls, describe(exc))
    slots = comm.allgather(slot)
    everywhere = all(s is not None and s[1] == slots[0][1] for s in slots)
    for rank, failed in enumerate(slots):
        if failed is not None:
            cls, text = failed
            err = cls(text if everywhere else f"rank {rank}: {text}")
            setattr(err, _AGREED, True)
            raise err
    return value  # type: ignore[return-value]


@contextmanager
def abort_on_error(comm: Any, prog: str = "mdpkit") -> Iterator[None]:
    """Turn an exception on one rank into one stderr line and ``COMM_WORLD.Abort(1)``.

    With a single rank nothing can be left waiting, and an error raised by
    :func:`collective` is raised on every rank, so those propagate unchanged.
    """
    try:
        yield
    except BaseException as exc:
        if comm.size == 1 or is_agreed(exc):
            raise
        sys.stderr.flush()
        line = f"{prog}: error: rank {comm.rank} of {comm.size}: {describe(exc)}\n"
        os.write(2, line.encode("utf-8", "replace"))
        # Abort kills every rank at once; give mpiexec's output forwarder a moment to pass
        # the line on first (without it the line was lost in about one run of three).
        time.sleep(ABORT_GRACE_SECONDS)
        mpi().COMM_WORLD.Abort(1)
