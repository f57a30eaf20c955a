"""Relative value iteration for the average-reward criterion (gamma = 1 allowed)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from mdpkit._compile import work_seconds
from mdpkit._result import Progress, warn_not_converged
from mdpkit._validate import callback as check_callback
from mdpkit._validate import integer, positive, real, require_mdp
from mdpkit.model import MDP
from mdpkit.planning._backend import kernels
from mdpkit.planning._loops import (
    Step,
    check_finite,
    csr,
    readonly,
    solver_loop,
    start_values,
    threaded,
)
from mdpkit.planning.result import AverageRewardSolution

__all__ = ["relative_value_iteration"]


@threaded
def relative_value_iteration(
    mdp: MDP,
    *,
    tol: float = 1e-8,
    max_iter: int = 1_000_000,
    reference: int = 0,
    tau: float = 1.0,
    V0: Any = None,
    callback: Callable[[Progress], Any] | None = None,
) -> AverageRewardSolution:
    r"""Optimal gain and bias of the average-reward criterion by relative value iteration.

    Ignores ``mdp.gamma`` (so ``gamma = 1`` models are accepted) and iterates the
    undiscounted Bellman operator on the aperiodicity transform
    :math:`P_\tau = \tau P + (1-\tau) I`, :math:`r_\tau = \tau r` (same optimal policies,
    gain :math:`g_\tau = \tau g`, same bias):

    .. math:: w = \max_a r_\tau + P_\tau h_k, \qquad h_{k+1} = w - w(\text{reference}).

    For a unichain aperiodic model the Odoni bounds
    :math:`\min_x (w - h_k)(x) \le g_\tau \le \max_x (w - h_k)(x)` hold and close
    geometrically; it stops when their half-width (divided by ``tau``) is at most ``tol``
    (Puterman 1994, §8.5.5). Cost per sweep ``O(nnz(P) + S*A)``.

    Parameters
    ----------
    mdp : MDP
        Any model; ``gamma`` is not used.
    tol : float
        Bound on the error of the gain (> 0).
    max_iter : int
        Sweeps allowed (>= 1).
    reference : int
        State whose bias is pinned to 0.
    tau : float
        Aperiodicity parameter in ``(0, 1]``; use ``tau < 1`` (e.g. 0.5) for periodic chains.
    V0 : (S,) array, optional
        Starting relative values (default 0).
    callback : callable, optional
        ``callback(info)`` with a :class:`~mdpkit.Progress` after each sweep; ``True`` stops.

    Returns
    -------
    AverageRewardSolution
        ``.gain``, ``.gain_bounds``, bias ``.V`` and ``.policy``.

    Raises
    ------
    ValidationError
        On a bad argument, naming it.
    SolverError
        As soon as an iterate is not finite.

    References
    ----------
    Puterman, M. L. (1994). *Markov Decision Processes*, §8.5.5 and §8.5.4.

    Examples
    --------
    >>> from mdpkit import worlds
    >>> sol = relative_value_iteration(worlds.lab("deterministic").with_gamma(1.0))
    >>> round(sol.gain, 6)  # walk to the goal, then collect reward 1 per step
    1.0
    """
    method = "relative_value_iteration"
    m = require_mdp(mdp)
    tol = positive(tol, "tol")
    max_iter = integer(max_iter, "max_iter", minimum=1)
    ref = integer(reference, "reference", minimum=0, maximum=m.n_states - 1)
    tau = real(tau, "tau", low=0.0, high=1.0, low_open=True)
    check_callback(callback)
    ip, ix, dt, r = csr(m)
    A = m.n_actions
    h = start_values(m, V0)
    h -= h[ref]
    w = np.empty_like(h)
    pol = np.empty(m.n_states, dtype=np.int64)
    kernel = kernels(m.n_states).bellman_sweep_stats
    start = time.perf_counter()
    lo_hi = [-np.inf, np.inf]

    def sweep(k: int) -> Step:
        kernel(ip, ix, dt, r, 1.0, h, A, w, pol)
        if tau != 1.0:
            np.multiply(w, tau, out=w)
            np.add(w, (1.0 - tau) * h, out=w)
        d = w - h
        check_finite(int(np.count_nonzero(~np.isfinite(d))), method, k)
        lo, hi = float(d.min()) / tau, float(d.max()) / tau
        lo_hi[:] = lo, hi
        np.subtract(w, w[ref], out=h)
        bound = 0.5 * (hi - lo)
        return Step(hi - lo, bound, bound <= tol, readonly(h), readonly(pol))

    out = solver_loop(
        sweep, method=method, tol=tol, max_iter=max_iter, callback=callback, start=start
    )
    lo, hi = lo_hi
    message = out.message("Odoni bounds")
    if not out.converged:
        warn_not_converged(method, message)
    return AverageRewardSolution(
        gain=0.5 * (lo + hi),
        gain_bounds=(lo, hi),
        V=h,
        policy=pol,
        error_bound=0.5 * (hi - lo),
        iterations=out.iterations,
        seconds=work_seconds(start),
        converged=out.converged,
        method=method,
        message=message,
    )
