"""The linear program of a discounted MDP, solved by HiGHS through ``scipy.optimize.linprog``."""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

import numpy as np
import scipy.sparse as sp

from mdpkit.errors import SolverError
from mdpkit.model import MDP
from mdpkit.planning._loops import common_options, finish, span_loop, threaded
from mdpkit.planning.result import Solution

__all__ = ["linear_program"]

#: Certifying sweeps allowed after the LP (HiGHS is accurate to about 1e-9 relative).
_POLISH_SWEEPS = 1_000


@threaded
def linear_program(mdp: MDP, *, tol: float = 1e-8, max_iter: int = _POLISH_SWEEPS) -> Solution:
    r"""Optimal values by the primal linear program (Puterman 1994, §6.9), solved by HiGHS.

    .. math:: \min_V \sum_x V(x) \quad \text{s.t.}\quad
              V(x) \ge r(x,a) + \gamma \sum_y P(x,a,y) V(y) \;\; \forall x, a

    The constraint matrix is ``E - gamma P`` with ``S*A`` rows and ``nnz(P) + S*A``
    entries. HiGHS's answer is then certified by Bellman sweeps from it with the MacQueen
    bounds (:mod:`mdpkit.planning.stopping`), usually one or two, until the bound is at
    most ``tol``; the policy is greedy in the certified values, so it equals policy
    iteration's. Practical for up to about 10^5 state-action pairs.

    Parameters
    ----------
    mdp : MDP
        A discounted model (``gamma < 1``).
    tol : float
        Certified bound on ``max |V - V*|`` (> 0).
    max_iter : int
        Certifying sweeps allowed after the LP (>= 1).

    Returns
    -------
    Solution
        ``method="linear_program"``; ``iterations`` is 1 plus the certifying sweeps.

    Raises
    ------
    ValidationError
        On a bad argument, or ``gamma = 1``.
    SolverError
        If HiGHS does not report an optimal solution.

    References
    ----------
    Puterman, M. L. (1994). *Markov Decision Processes*, §6.9.

    Examples
    --------
    >>> from mdpkit import worlds
    >>> sol = linear_program(worlds.lab("stochastic"))
    >>> int(sol.policy[15]), sol.error_bound <= 1e-8
    (4, True)
    """
    method = "linear_program"
    m, tol, max_iter = common_options(mdp, tol, max_iter, None, method)
    S, A = m.n_states, m.n_actions
    from scipy.optimize import (
        linprog,
    )  # here: scipy.optimize takes longer to import than most solves

    start = time.perf_counter()
    E = sp.csr_array(
        (np.ones(S * A), np.repeat(np.arange(S), A), np.arange(S * A + 1)), shape=(S * A, S)
    )
    A_ub = sp.csr_array(m.gamma * m.P - E)
    res: Any = linprog(
        np.ones(S),
        A_ub=A_ub,
        b_ub=-np.asarray(m.r).reshape(-1),
        bounds=(None, None),
        method="highs",
    )
    if res.status != 0 or res.x is None:
        raise SolverError(f"{method}: HiGHS did not find the optimum: {res.message}")
    V, _, out = span_loop(
        m,
        np.array(res.x, dtype=np.float64),
        tol=tol,
        max_iter=max_iter,
        method=method,
        callback=None,
        start=start,
    )
    sweeps = out.iterations
    out = replace(out, iterations=1 + sweeps, max_iter=1 + max_iter)
    return finish(m, V, out, rule="HiGHS, then MacQueen bounds", sweeps=sweeps)
