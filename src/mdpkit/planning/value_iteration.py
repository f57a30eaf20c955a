"""Value iteration on Q (eq. 5), assignment 2.2."""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np

from mdpkit._result import Progress, notify
from mdpkit._typing import FloatArray
from mdpkit.errors import ConvergenceWarning, ValidationError
from mdpkit.model import MDP
from mdpkit._validate import require_discounted
from mdpkit.planning.kernels import q_values, row_max
from mdpkit.planning.result import Solution

__all__ = ["value_iteration"]


def value_iteration(
    mdp: MDP,
    *,
    tol: float = 1e-8,
    max_iter: int = 1_000_000,
    V0: FloatArray | None = None,
    callback: Callable[[Progress], Any] | None = None,
) -> Solution:
    r"""Optimal values and policy by value iteration on Q (eq. 5).

    .. math:: Q^{(k+1)}(x,a) = r(x,a) + \gamma \sum_y P(x,a,y) \max_b Q^{(k)}(y,b)

    Stops when :math:`\frac{\gamma}{1-\gamma}\|V_{k+1} - V_k\|_\infty < tol`, which guarantees
    :math:`\|V_{k+1} - V^*\|_\infty \le tol` (Puterman 1994, Thm 6.3.1) — a bound on the
    values themselves, not only on the change between iterates. Each sweep is one sparse
    mat-vec plus a row maximum: cost ``O(nnz(P) + S*A)``, memory ``O(S*A)``.

    Parameters
    ----------
    mdp : MDP
    tol : float
        Bound on the sup-norm error of the returned ``V``.
    max_iter : int
        At most this many sweeps; if reached, ``converged=False`` and a
        :class:`~mdpkit.errors.ConvergenceWarning` is issued.
    V0 : (S,) array, optional
        Starting values (default 0).
    callback : callable, optional
        Called as ``callback(info)`` with a :class:`~mdpkit.Progress` after each sweep
        (``info.value`` is ``V``, ``info.residual`` the sup-norm change); returning ``True``
        stops the run.

    Returns
    -------
    Solution
        ``policy`` is greedy in the final ``Q``, ties (within ``2 * tol``, the resolution
        of ``Q``) broken toward the lowest action index.

    Examples
    --------
    >>> from mdpkit import worlds
    >>> sol = value_iteration(worlds.lab("deterministic"))
    >>> int(sol.policy[15]), sol.residual < 1e-8
    (4, True)
    """
    require_discounted(mdp, "value_iteration")
    if not tol > 0:
        raise ValidationError(f"tol must be > 0, got {tol!r}")
    if max_iter < 1:
        raise ValidationError(f"max_iter must be >= 1, got {max_iter}")
    g = mdp.gamma
    factor = g / (1.0 - g)
    V = np.zeros(mdp.n_states) if V0 is None else np.array(V0, dtype=np.float64)
    if V.shape != (mdp.n_states,):
        raise ValidationError(f"V0 must have shape ({mdp.n_states},), got {V.shape}")
    start = time.perf_counter()
    converged = False
    k = 0
    while k < max_iter:
        V_new = row_max(q_values(mdp, V))
        delta = float(np.max(np.abs(V_new - V)))
        V = V_new
        k += 1
        info = Progress(
            "value_iteration", k, max_iter, delta, factor * delta, time.perf_counter() - start, V
        )
        stop = notify(callback, info)
        if factor * delta < tol:
            converged = True
            break
        if stop:
            break
    Q = q_values(mdp, V)
    seconds = time.perf_counter() - start
    if not converged:
        warnings.warn(
            f"value_iteration stopped at max_iter={max_iter}; error bound {factor * delta:.3g} "
            f"> tol={tol:g}",
            ConvergenceWarning,
            stacklevel=2,
        )
    return Solution.from_values(
        V, Q, tol=tol, iterations=k, seconds=seconds, converged=converged, method="value_iteration"
    )
