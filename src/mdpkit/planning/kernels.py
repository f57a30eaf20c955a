"""Shared Bellman kernels on the sparse ``(S*A, S)`` transition matrix.

Every planner is built from these few functions; each costs ``O(nnz(P) + S*A)``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp

from mdpkit._typing import FloatArray, IntArray
from mdpkit.errors import ValidationError
from mdpkit.model import MDP

__all__ = [
    "as_policy",
    "bellman_residual",
    "greedy",
    "policy_matrix",
    "policy_model",
    "q_values",
    "row_max",
]

#: Tolerance on the row sums of a stochastic policy.
POLICY_SUM_TOL = 1e-9


def q_values(mdp: MDP, V: FloatArray) -> FloatArray:
    r"""Return :math:`Q(x, a) = r(x, a) + \gamma \sum_y P(x, a, y) V(y)` (eq. 4), shape ``(S, A)``.

    One sparse mat-vec: cost ``O(nnz(P) + S*A)``.
    """
    PV = mdp.P @ V
    Q = PV.reshape(mdp.n_states, mdp.n_actions)
    Q *= mdp.gamma
    Q += mdp.r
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


def greedy(Q: FloatArray, tol: float = 0.0) -> IntArray:
    """Greedy actions of ``Q`` ``(S, A)``: the lowest action within ``tol`` of the row maximum.

    ``tol`` absorbs round-off so that actions tied in exact arithmetic break toward the
    lowest index deterministically.
    """
    best = row_max(Q)[:, None]
    return np.argmax(Q >= best - tol, axis=1).astype(np.int64)


def bellman_residual(mdp: MDP, V: FloatArray) -> float:
    """Sup-norm Bellman residual :math:`\\max_x |\\max_a Q_V(x, a) - V(x)|`."""
    return float(np.max(np.abs(row_max(q_values(mdp, V)) - V)))


def as_policy(mdp: MDP, policy: Any, name: str = "policy") -> FloatArray | IntArray:
    """Validate a policy: an int array ``(S,)`` of actions or a row-stochastic array ``(S, A)``."""
    S, A = mdp.n_states, mdp.n_actions
    arr = np.asarray(policy)
    if arr.shape == (S,):
        if arr.dtype == bool or not np.issubdtype(arr.dtype, np.number):
            raise ValidationError(f"{name} must hold integer actions, got dtype {arr.dtype}")
        if not np.issubdtype(arr.dtype, np.integer):
            if not np.all(np.isfinite(arr)) or np.any(arr != np.round(arr)):
                x = int(np.flatnonzero(~np.isfinite(arr) | (arr != np.round(arr)))[0])
                raise ValidationError(f"{name}[{x}] is {arr[x]}, expected an integer action")
        out = arr.astype(np.int64)
        bad = (out < 0) | (out >= A)
        if bad.any():
            x = int(np.flatnonzero(bad)[0])
            raise ValidationError(f"{name}[{x}] is {out[x]}, expected an action in 0..{A - 1}")
        return out
    if arr.shape == (S, A):
        if not np.issubdtype(arr.dtype, np.number):
            raise ValidationError(f"{name} must be numeric, got dtype {arr.dtype}")
        out = arr.astype(np.float64)
        bad = ~np.isfinite(out) | (out < 0)
        if bad.any():
            x, a = (int(v) for v in np.argwhere(bad)[0])
            raise ValidationError(f"{name}[{x}, {a}] is {out[x, a]}, expected a probability >= 0")
        sums = out.sum(axis=1)
        off = np.abs(sums - 1) > POLICY_SUM_TOL
        if off.any():
            x = int(np.flatnonzero(off)[0])
            raise ValidationError(
                f"{name}[{x}, :] sums to {sums[x]:.10g}, expected 1 (tolerance {POLICY_SUM_TOL:g})"
            )
        return out
    raise ValidationError(
        f"{name} must have shape (S,) = ({S},) for actions or (S, A) = ({S}, {A}) for "
        f"probabilities, got {arr.shape}"
    )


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
