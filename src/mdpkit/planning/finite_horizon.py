"""Backward induction for a finite horizon (gamma <= 1 allowed)."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from mdpkit._compile import work_seconds
from mdpkit._validate import finite_array, integer, require_mdp
from mdpkit.model import MDP
from mdpkit.planning._backend import kernels
from mdpkit.planning._loops import check_finite, csr, threaded
from mdpkit.planning.result import FiniteHorizonSolution

__all__ = ["finite_horizon"]


@threaded
def finite_horizon(mdp: MDP, horizon: int, terminal: Any = None) -> FiniteHorizonSolution:
    r"""Optimal time-dependent values and policy over ``horizon`` steps by backward induction.

    .. math:: V_T = v_{term}, \qquad
              V_t(x) = \max_a r(x,a) + \gamma \sum_y P(x,a,y) V_{t+1}(y), \quad t = T-1..0

    ``policy[t]`` is the lowest maximising action at time ``t``. Exact (no stopping rule);
    ``gamma = 1`` is allowed. Cost ``O(T (nnz(P) + S*A))`` time, ``O(T S)`` memory.

    Parameters
    ----------
    mdp : MDP
        Any model; its ``gamma`` discounts each step.
    horizon : int
        Number of decisions ``T >= 1``.
    terminal : (S,) array, optional
        Terminal values ``V_T`` (default 0).

    Returns
    -------
    FiniteHorizonSolution
        ``.V`` of shape ``(T + 1, S)`` and ``.policy`` of shape ``(T, S)``.

    Raises
    ------
    ValidationError
        On a bad argument, naming it.
    SolverError
        If a value overflows.

    References
    ----------
    Puterman, M. L. (1994). *Markov Decision Processes*, §4.5.

    Examples
    --------
    >>> from mdpkit import worlds
    >>> sol = finite_horizon(worlds.lab("deterministic").with_gamma(1.0), 3)
    >>> sol.V.shape, sol.policy.shape, float(sol.V[0, 15])
    ((4, 16), (3, 16), 3.0)
    """
    m = require_mdp(mdp)
    T = integer(horizon, "horizon", minimum=1, maximum=10**9)
    S = m.n_states
    V = np.empty((T + 1, S))
    V[T] = 0.0 if terminal is None else finite_array(terminal, "terminal", (S,))
    pol = np.empty((T, S), dtype=np.int64)
    ip, ix, dt, r = csr(m)
    sweep = kernels(S).bellman_sweep
    start = time.perf_counter()
    for t in range(T - 1, -1, -1):
        sweep(ip, ix, dt, r, m.gamma, V[t + 1], m.n_actions, V[t], pol[t])
        check_finite(int(np.count_nonzero(~np.isfinite(V[t]))), "finite_horizon", T - t)
    return FiniteHorizonSolution(V=V, policy=pol, iterations=T, seconds=work_seconds(start))
