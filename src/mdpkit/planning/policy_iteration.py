"""Policy iteration with exact evaluation, assignment 2.3."""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np

from mdpkit._result import Progress, notify
from mdpkit.errors import ConvergenceWarning, ValidationError
from mdpkit.model import MDP
from mdpkit._validate import require_discounted
from mdpkit.planning.evaluation import solve_linear
from mdpkit.planning.kernels import greedy, policy_model, q_values
from mdpkit._validate import as_policy
from mdpkit.planning.result import Solution

__all__ = ["policy_iteration"]


def policy_iteration(
    mdp: MDP,
    *,
    policy0: Any = None,
    tol: float = 1e-8,
    max_iter: int = 10_000,
    callback: Callable[[Progress], Any] | None = None,
) -> Solution:
    r"""Optimal values and policy by policy iteration (Howard; Puterman 1994, §6.4).

    Repeats: evaluate :math:`v_\pi = (I - \gamma P_\pi)^{-1} r_\pi` exactly (sparse LU), then
    improve :math:`\pi(x) \leftarrow \arg\max_a Q_{v_\pi}(x, a)`, keeping the current action
    unless another beats it by more than ``tol`` (this prevents cycling between tied actions).
    Terminates in finitely many steps; cost per step is one sparse factorisation plus
    ``O(nnz(P) + S*A)``.

    Parameters
    ----------
    policy0 : (S,) int array, optional
        Starting policy (default: greedy in the immediate reward ``r``).
    tol : float
        Improvement threshold and tie tolerance.

    Returns
    -------
    Solution
        ``policy`` is greedy in the final ``Q``, ties within ``2 * tol`` broken toward the
        lowest action index (the same rule as :func:`value_iteration`).

    Examples
    --------
    >>> from mdpkit import worlds
    >>> sol = policy_iteration(worlds.lab("stochastic"))
    >>> int(sol.policy[15]), sol.iterations < 10
    (4, True)
    """
    require_discounted(mdp, "policy_iteration")
    if not tol > 0:
        raise ValidationError(f"tol must be > 0, got {tol!r}")
    S = mdp.n_states
    if policy0 is None:
        pol = greedy(np.asarray(mdp.r), 0.0)
    else:
        given = as_policy(mdp, policy0, "policy0")
        if given.ndim != 1:
            raise ValidationError("policy0 must be deterministic, shape (S,)")
        pol = given.astype(np.int64)
    start = time.perf_counter()
    converged = False
    k = 0
    while k < max_iter:
        P_pi, r_pi = policy_model(mdp, pol)
        V = solve_linear(P_pi, r_pi, mdp.gamma)
        Q = q_values(mdp, V)
        k += 1
        current = Q[np.arange(S), pol]
        better = Q.max(axis=1) > current + tol
        info = Progress(
            "policy_iteration", k, max_iter, float(np.count_nonzero(better)), seconds=
            time.perf_counter() - start, value=V, policy=pol
        )
        if notify(callback, info) or not better.any():
            converged = not better.any()
            break
        pol = np.where(better, greedy(Q, 0.0), pol)
    seconds = time.perf_counter() - start
    if not converged:
        warnings.warn(
            f"policy_iteration stopped at max_iter={max_iter}", ConvergenceWarning, stacklevel=2
        )
    return Solution.from_values(
        V, Q, tol=tol, iterations=k, seconds=seconds, converged=converged, method="policy_iteration"
    )
