"""The result protocol, the progress record and the non-convergence warning, defined once.

Every solver's and learner's result is a frozen dataclass carrying the fields of
:class:`Result` (``method``, ``converged``, ``message``, ``iterations``, ``seconds``) and
calls :func:`freeze` in ``__post_init__`` so that its arrays are read-only. Every iterative
method accepts ``callback(info)`` with one :class:`Progress` record per iteration (or block
of samples) and stops early when the callback returns ``True``. A method that stops at its
iteration or time budget before meeting its tolerance sets ``converged=False`` and calls
:func:`warn_not_converged` once.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from mdpkit.errors import ConvergenceWarning

__all__ = ["Progress", "Result", "freeze", "notify", "warn_not_converged"]


@runtime_checkable
class Result(Protocol):
    """What every solver or learner result has in common."""

    method: str
    converged: bool
    message: str
    iterations: int
    seconds: float


@dataclass(frozen=True)
class Progress:
    """One progress record, passed as ``callback(info)`` by every iterative method.

    Attributes
    ----------
    method : str
        The method reporting, e.g. ``"value_iteration"``.
    iteration : int
        Sweeps, improvement steps, backups or samples done so far.
    total : int
        The budget for ``iteration`` (``max_iter``, ``n_steps``), or 0 where there is none.
    residual : float
        The quantity the stopping rule compares with its tolerance (a Bellman residual,
        a span, a bound gap), or NaN where the method has none.
    error_bound : float
        The current certified bound on the error, or NaN where none is known.
    seconds : float
        Wall-clock time since the method started.
    value : ndarray or None
        The current iterate (``V`` of a planner, ``V`` or ``Q`` of a learner), read-only; copy
        it to keep it.
    policy : (S,) int array or None
        The current policy where the method keeps one (policy iteration), read-only.
    """

    method: str
    iteration: int
    total: int = 0
    residual: float = math.nan
    error_bound: float = math.nan
    seconds: float = 0.0
    value: np.ndarray | None = None
    policy: np.ndarray | None = None


def notify(callback: Callable[[Progress], Any] | None, info: Progress) -> bool:
    """Call ``callback(info)`` if there is a callback; True when it asks the method to stop."""
    if callback is None:
        return False
    return callback(info) is True


def freeze(result: Any) -> None:
    """Make every numpy array held by the dataclass ``result`` read-only (in place)."""
    for f in dataclasses.fields(result):
        value = getattr(result, f.name)
        if isinstance(value, np.ndarray):
            value.flags.writeable = False


def warn_not_converged(method: str, message: str, *, stacklevel: int = 3) -> None:
    """Issue the one :class:`~mdpkit.errors.ConvergenceWarning` of a run that stopped early."""
    warnings.warn(f"{method}: {message}", ConvergenceWarning, stacklevel=stacklevel)
