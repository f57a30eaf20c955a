"""Policy evaluation: exact sparse linear solve and iterative sweeps (assignment 2.1)."""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from mdpkit._typing import FloatArray
from mdpkit.errors import ConvergenceWarning, ValidationError
from mdpkit.model import MDP
from mdpkit._validate import require_discounted
from mdpkit.planning.kernels import policy_model, q_values

__all__ = ["evaluate_policy", "q_from_v", "solve_linear"]


def solve_linear(P_pi: sp.csr_array, r_pi: FloatArray, gamma: float) -> FloatArray:
    """Solve ``(I - gamma P_pi) v = r_pi`` with a sparse LU factorisation (SuperLU).

    Cost: one sparse factorisation; for grid-like chains about ``O(S^1.5)``.
    """
    S = P_pi.shape[0]
    M = sp.csc_array(sp.identity(S, format="csc") - gamma * P_pi)
    return np.asarray(spla.spsolve(M, r_pi), dtype=np.float64).reshape(S)


def evaluate_policy(
    mdp: MDP,
    policy: Any,
    method: str = "exact",
    *,
    tol: float = 1e-8,
    max_iter: int = 100_000,
    V0: FloatArray | None = None,
) -> FloatArray:
    r"""Value :math:`V^\pi` of a deterministic ``(S,)`` or stochastic ``(S, A)`` policy (eq. 3).

    ``method="exact"`` solves :math:`(I - \gamma P_\pi) v = r_\pi` by sparse LU.
    ``method="iterative"`` repeats :math:`V \leftarrow r_\pi + \gamma P_\pi V` (cost
    ``O(nnz(P_pi))`` per sweep) until :math:`\frac{\gamma}{1-\gamma}\|V_{k+1}-V_k\|_\infty < tol`,
    which guarantees :math:`\|V_{k+1} - V^\pi\|_\infty \le tol`.

    >>> from mdpkit import worlds
    >>> m = worlds.lab("deterministic")
    >>> round(float(evaluate_policy(m, [4] * 16)[15]), 9)  # NoOp forever at the goal: 1/(1-0.95)
    20.0
    """
    require_discounted(mdp, "evaluate_policy")
    if not tol > 0:
        raise ValidationError(f"tol must be > 0, got {tol!r}")
    P_pi, r_pi = policy_model(mdp, policy)
    if method == "exact":
        return solve_linear(P_pi, r_pi, mdp.gamma)
    if method != "iterative":
        raise ValidationError(f"method must be 'exact' or 'iterative', got {method!r}")
    g = mdp.gamma
    factor = g / (1.0 - g) if g > 0 else 0.0
    V = np.zeros(mdp.n_states) if V0 is None else np.array(V0, dtype=np.float64)
    if V.shape != (mdp.n_states,):
        raise ValidationError(f"V0 must have shape ({mdp.n_states},), got {V.shape}")
    for _ in range(max_iter):
        V_new = r_pi + g * (P_pi @ V)
        delta = float(np.max(np.abs(V_new - V)))
        V = V_new
        if factor * delta < tol:
            return V
    warnings.warn(
        f"iterative evaluation stopped at max_iter={max_iter} with change {delta:.3g}",
        ConvergenceWarning,
        stacklevel=2,
    )
    return V


def q_from_v(mdp: MDP, V: Any) -> FloatArray:
    """:math:`Q(x, a) = r(x, a) + \\gamma \\sum_y P(x, a, y) V(y)` (eq. 4), shape ``(S, A)``."""
    arr = np.asarray(V, dtype=np.float64)
    if arr.shape != (mdp.n_states,):
        raise ValidationError(f"V must have shape ({mdp.n_states},), got {arr.shape}")
    return q_values(mdp, arr)
