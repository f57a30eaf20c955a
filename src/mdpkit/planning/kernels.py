"""Shared Bellman kernels on the sparse ``(S*A, S)`` transition matrix.

Every planner is built from these few functions; each costs ``O(nnz(P) + S*A)``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp

from mdpkit._typing import BoolArray, FloatArray, IntArray
from mdpkit._validate import as_policy
from mdpkit.model import MDP
from mdpkit.planning._backend import kernels

__all__ = [
    "TIE_TOL",
    "as_policy",
    "bellman_residual",
    "greedy",
    "optimal_actions",
    "policy_optimal",
    "policy_matrix",
    "policy_model",
    "q_values",
    "row_max",
]

#: The one tie tolerance: actions whose Q is within ``TIE_TOL`` of the row maximum are tied.
TIE_TOL = 1e-9


def q_values(mdp: MDP, V: FloatArray) -> FloatArray:
    r"""Return :math:`Q(x, a) = r(x, a) + \gamma \sum_y P(x, a, y) V(y)` (eq. 4), shape ``(S, A)``.

    One pass over the CSR arrays (a numba kernel, parallel over rows, or its numpy twin
    below the compile threshold): cost ``O(nnz(P) + S*A)``.
    """
    P = mdp.P
    Q = np.empty((mdp.n_states, mdp.n_actions))
    r = np.ascontiguousarray(mdp.r, dtype=np.float64).reshape(-1)
    values = np.ascontiguousarray(V, dtype=np.float64)
    kernels(mdp.n_states).q_rows(
        P.indptr, P.indices, P.data, r, float(mdp.gamma), values, Q.reshape(-1)
    )
    return Q


def row_max(Q: FloatArray) -> FloatArray:
    """``max_a Q(x, a)`` as ``(S,)``: a running ``np.maximum`` over the A columns.

    Faster than ``Q.max(axis=1)`` for the short rows of an ``(S, A)`` array (one pass per
    action instead of a reduction per state).
    """
    out = Q[:, 0].copy()
    for a in range(1, Q.shape[1]):
        np.maximum(out, Q[:, a], out=out)
    return out


def optimal_actions(Q: FloatArray, tol: float = TIE_TOL) -> BoolArray:
    r"""The tie rule: ``(S, A)`` mask of the actions with :math:`Q(x, a) \ge \max_b Q(x, b) - tol`.

    Every place that decides whether actions are tied, or whether a policy is optimal, calls
    this one function. Cost ``O(S*A)``.
    """
    return np.asarray(Q >= row_max(Q)[:, None] - tol)


def greedy(Q: FloatArray, tol: float = 0.0) -> IntArray:
    """Greedy actions of ``Q`` ``(S, A)``: the lowest action among :func:`optimal_actions`.

    ``tol`` absorbs round-off so that actions tied in exact arithmetic break toward the
    lowest index deterministically.
    """
    actions: IntArray = np.argmax(optimal_actions(Q, tol), axis=1).astype(np.int64)
    return actions


def policy_optimal(Q_star: FloatArray, policy: Any, tol: float = TIE_TOL) -> BoolArray:
    """Per state, whether ``policy`` (``(S,)`` actions) takes an action optimal in ``Q_star``.

    ``policy[x]`` counts as optimal when it is among ``optimal_actions(Q_star, tol)[x]``, so a
    policy that differs from another only between tied actions is optimal everywhere.
    """
    pol = np.asarray(policy, dtype=np.int64)
    return np.asarray(optimal_actions(Q_star, tol)[np.arange(pol.shape[0]), pol])


def bellman_residual(mdp: MDP, V: FloatArray) -> float:
    r"""Sup-norm Bellman residual :math:`\max_x |\max_a Q_V(x, a) - V(x)|`."""
    return float(np.max(np.abs(row_max(q_values(mdp, V)) - V)))


def policy_matrix(mdp: MDP, policy: Any) -> sp.csr_array:
    """The ``(S, S*A)`` selector ``Pi`` with ``Pi[x, x*A + a] = pi(a | x)``; ``P_pi = Pi @ P``."""
    S, A = mdp.n_states, mdp.n_actions
    pol = as_policy(mdp, policy)
    if pol.ndim == 1:
        cols = np.arange(S) * A + pol
        return sp.csr_array((np.ones(S), cols, np.arange(S + 1)), shape=(S, S * A))
    rows = np.repeat(np.arange(S), A)
    cols = np.arange(S * A)
    data = pol.reshape(-1)
    keep = data > 0
    return sp.csr_array((data[keep], (rows[keep], cols[keep])), shape=(S, S * A))


def policy_model(mdp: MDP, policy: Any) -> tuple[sp.csr_array, FloatArray]:
    """Return ``(P_pi, r_pi)``: the ``(S, S)`` CSR chain and ``(S,)`` reward under ``policy``.

    ``P_pi(x, y) = sum_a pi(a|x) P(x, a, y)``, ``r_pi(x) = sum_a pi(a|x) r(x, a)``.
    Cost ``O(nnz(P))``; no dense ``S x S`` matrix is formed.
    """
    Pi = policy_matrix(mdp, policy)
    P_pi = sp.csr_array(Pi @ mdp.P)
    r_pi = Pi @ mdp.r.reshape(-1)
    return P_pi, np.asarray(r_pi, dtype=np.float64)
