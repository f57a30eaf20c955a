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


@dataclass(frozen=True, kw_only=True)
class Progress:
    r"""One progress record, passed as ``callback(info)`` by every iterative method.

    Built by keyword only. Each field means one thing for every method; a method fills the
    fields it has and leaves the others at their defaults.

    Attributes
    ----------
    method : str
        The method reporting: the same string as its result's ``method`` (e.g.
        ``"value_iteration"``, ``"hsvi"``).
    iteration : int
        Iterations done so far, counted in the unit of the result's ``iterations`` (sweeps,
        improvement steps, samples, trials, backward steps): the last record of a run that
        reports every iteration has ``iteration == result.iterations``.
    total : int
        The budget of ``iteration`` in the same unit (``max_iter``, ``n_steps``, the
        horizon), or 0 where the method has none in that unit.
    residual : float
        The change the method's last step made, in value units (reward per step divided by
        ``1 - gamma``): the Bellman residual :math:`\|T U - U\|_\infty` of the values
        ``U`` the step started from (a sweep's sup-norm change; for policy iteration, of the
        evaluated :math:`v_\pi`), its span for relative value iteration, the soft Bellman
        residual for the soft value iteration; NaN where the method has no value iterate.
    error_bound : float
        A certified bound, in value units, on the error of the current answer: on
        :math:`\max |V - V^*|` for a planner, on the gap ``upper - lower`` of a POMDP
        bracket at the start belief; NaN where none is known.
    seconds : float
        Wall-clock seconds since the method started.
    value : ndarray or None
        The current value iterate of an MDP method, ``(S,)`` ``V`` or ``(S, A)`` ``Q``,
        read-only; copy it to keep it. ``None`` otherwise.
    policy : (S,) int array or None
        The current greedy (or evaluated) policy where the method keeps one, read-only.
    alphas : (K, S) float array or None
        The current alpha vectors of a POMDP method.
    theta : ndarray or None
        The current parameters of an inverse-RL fit (the reward estimate).
    objective : float
        The objective an optimiser minimises (inverse RL's negative log-likelihood), or NaN.
    """

    method: str
    iteration: int
    total: int = 0
    residual: float = math.nan
    error_bound: float = math.nan
    seconds: float = 0.0
    value: np.ndarray | None = None
    policy: np.ndarray | None = None
    alphas: np.ndarray | None = None
    theta: np.ndarray | None = None
    objective: float = math.nan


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
