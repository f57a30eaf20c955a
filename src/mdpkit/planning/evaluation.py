"""Policy evaluation: sparse LU, preconditioned Krylov, and iterative sweeps (assignment 2.1)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.sparse as sp

from mdpkit._result import warn_not_converged
from mdpkit._typing import FloatArray, IntArray
from mdpkit._validate import (
    choice,
    finite_array,
    integer,
    positive,
    require_discounted,
    require_mdp,
)
from mdpkit.errors import SolverError
from mdpkit.model import MDP
from mdpkit.planning._backend import kernels, single_thread
from mdpkit.planning._loops import start_values
from mdpkit.planning.kernels import policy_model, q_values

if TYPE_CHECKING:
    import scipy.sparse.linalg as spla

__all__ = [
    "LU_MAX_STATES",
    "evaluate_deterministic",
    "evaluate_policy",
    "q_from_v",
    "solve_krylov",
    "solve_linear",
]

#: Largest chain solved by sparse LU. Fill-in makes LU cost depend on structure: at 2,000
#: states a random 5-successor chain factors in about 0.5 s (4,000 states: 4 s), so above
#: this size every evaluation is iterative (a Krylov solve), keeping each call interruptible.
LU_MAX_STATES = 2_000

#: Restart length of GMRES (memory ``O(restart * S)``).
_RESTART = 20


def solve_linear(P_pi: sp.csr_array, r_pi: FloatArray, gamma: float) -> FloatArray:
    """Solve ``(I - gamma P_pi) v = r_pi`` with a sparse LU factorisation (SuperLU).

    Cost: one sparse factorisation; for grid-like chains about ``O(S^1.5)``.
    """
    import scipy.sparse.linalg as spla  # here: it takes longer to import than a small solve

    S = P_pi.shape[0]
    M = sp.csc_array(sp.identity(S, format="csc") - gamma * P_pi)
    return np.asarray(spla.spsolve(M, r_pi), dtype=np.float64).reshape(S)


def _gauss_seidel_preconditioner(
    P_pi: sp.csr_array, gamma: float
) -> tuple[spla.LinearOperator, list[int]]:
    """One symmetric block Gauss-Seidel pass from zero on ``(I - gamma P_pi) z = x``.

    Both sweeps start from fixed values (zero, then the forward sweep's), so the map
    ``x -> z`` is linear: a valid preconditioner. Returns it and its call counter.
    """
    import scipy.sparse.linalg as spla

    S = P_pi.shape[0]
    K = kernels(S)
    rows = np.zeros(S, dtype=np.int64)
    out = K.policy_buffers(P_pi.indptr, P_pi.indices, 1, True)
    K.policy_rows(P_pi.indptr, P_pi.indices, P_pi.data, np.zeros(S), 1, rows, True, gamma, out)
    ptr, ix, dt, _, inv = out
    X = np.empty(2 * S)
    calls = [0]

    def apply(x: FloatArray) -> FloatArray:
        calls[0] += 1
        rhs = np.ascontiguousarray(x, dtype=np.float64).reshape(-1)
        X[:S] = 0.0
        with single_thread(S):  # between scipy's BLAS calls: two spinning pools, 4x slower
            K.block_gauss_seidel_sweep(ptr, ix, dt, rhs, gamma, X, inv, False)
            K.block_gauss_seidel_sweep(ptr, ix, dt, rhs, gamma, X, inv, True)
        return X[:S].copy()

    return spla.LinearOperator((S, S), matvec=apply, dtype=np.float64), calls


def solve_krylov(
    P_pi: sp.csr_array, r_pi: FloatArray, gamma: float, V0: FloatArray | None, atol: float
) -> tuple[FloatArray, int]:
    r"""Solve ``(I - gamma P_pi) v = r_pi`` by preconditioned BiCGSTAB from ``V0``.

    The preconditioner is one symmetric block Gauss-Seidel pass with self-loops solved
    (:func:`_gauss_seidel_preconditioner`); on a grid it cuts the iterations about 20-fold
    against the Jacobi preconditioner. Should BiCGSTAB break down or stall, restarted GMRES
    continues from its iterate. Stops when the residual's 2-norm (which bounds its
    sup-norm) is at most ``atol``, so that :math:`\|v - v_\pi\|_\infty \le atol / (1 -
    \gamma)`. Returns ``(v, passes)``, counting mat-vecs and Gauss-Seidel sweeps, each
    ``O(nnz(P_pi))``; memory ``O(restart * S)``.
    """
    import scipy.sparse.linalg as spla

    S = P_pi.shape[0]
    M = sp.csr_array(sp.identity(S, format="csr") - gamma * P_pi)
    precond, calls = _gauss_seidel_preconditioner(sp.csr_array(P_pi), gamma)
    count = [0]

    def step(_: Any) -> None:
        count[0] += 1

    x0 = None if V0 is None else np.asarray(V0, dtype=np.float64)
    v, info = spla.bicgstab(
        M, r_pi, x0=x0, rtol=1e-14, atol=atol, maxiter=max(50, S), M=precond, callback=step
    )
    v = np.asarray(v, dtype=np.float64)
    if info != 0 or not np.linalg.norm(M @ v - r_pi) <= atol:
        v, _info = spla.gmres(
            M,
            r_pi,
            x0=v if np.isfinite(v).all() else x0,
            rtol=1e-14,
            atol=atol,
            restart=_RESTART,
            maxiter=max(50, S // _RESTART),
            M=precond,
            callback=step,
            callback_type="pr_norm",
        )
    return np.asarray(v, dtype=np.float64), count[0] + 2 * calls[0]


def evaluate_deterministic(
    mdp: MDP, policy: IntArray, *, V0: FloatArray | None, tol: float
) -> tuple[FloatArray, int]:
    """``(v_pi, mat-vecs)`` for a checked policy: LU up to ``LU_MAX_STATES``, else Krylov."""
    P_pi, r_pi = policy_model(mdp, policy)
    if mdp.n_states <= LU_MAX_STATES:
        return solve_linear(P_pi, r_pi, mdp.gamma), 1
    return solve_krylov(P_pi, r_pi, mdp.gamma, V0, 0.5 * (1.0 - mdp.gamma) * tol)


def evaluate_policy(
    mdp: MDP,
    policy: Any,
    method: str = "exact",
    *,
    tol: float = 1e-8,
    max_iter: int = 100_000,
    V0: Any = None,
) -> FloatArray:
    r"""Value :math:`V^\pi` of a deterministic ``(S,)`` or stochastic ``(S, A)`` policy (eq. 3).

    ``method="exact"`` solves :math:`(I - \gamma P_\pi) v = r_\pi`: by sparse LU up to
    ``LU_MAX_STATES`` states, above by Gauss-Seidel-preconditioned BiCGSTAB to
    :math:`\|v - V^\pi\|_\infty \le tol` (each call stays interruptible).
    ``method="iterative"`` repeats :math:`V \leftarrow r_\pi + \gamma P_\pi V` (cost
    ``O(nnz(P_pi))`` per sweep) until :math:`\frac{\gamma}{1-\gamma}\|V_{k+1}-V_k\|_\infty < tol`,
    which guarantees :math:`\|V_{k+1} - V^\pi\|_\infty \le tol`.

    Parameters
    ----------
    mdp : MDP
        A discounted model.
    policy : (S,) int array or (S, A) array
        Actions, or action probabilities per state.
    method : {'exact', 'iterative'}
        Linear solve or fixed-point sweeps.
    tol : float
        Bound on ``max |V - V^pi|`` (> 0).
    max_iter : int
        Sweeps allowed for ``'iterative'`` (>= 1).
    V0 : (S,) array, optional
        Starting values of ``'iterative'`` (default 0).

    Returns
    -------
    (S,) float array

    Raises
    ------
    ValidationError
        On a bad argument, naming it.
    SolverError
        If the iterates stop being finite.

    Examples
    --------
    >>> from mdpkit import worlds
    >>> m = worlds.lab("deterministic")
    >>> round(float(evaluate_policy(m, [4] * 16)[15]), 9)  # NoOp forever at the goal: 1/(1-0.95)
    20.0
    """
    m = require_mdp(mdp)
    require_discounted(m, "evaluate_policy")
    method = choice(method, "method", ("exact", "iterative"))
    tol = positive(tol, "tol")
    max_iter = integer(max_iter, "max_iter", minimum=1)
    P_pi, r_pi = policy_model(m, policy)
    g = m.gamma
    if method == "exact":
        if m.n_states <= LU_MAX_STATES:
            return solve_linear(P_pi, r_pi, g)
        return solve_krylov(P_pi, r_pi, g, start_values(m, V0), 0.5 * (1.0 - g) * tol)[0]
    factor = g / (1.0 - g) if g > 0 else 0.0
    V = start_values(m, V0)
    delta = np.inf
    for k in range(max_iter):
        V_new: FloatArray = r_pi + g * (P_pi @ V)
        delta = float(np.max(np.abs(V_new - V)))
        V = V_new
        if not np.isfinite(delta):
            raise SolverError(
                f"evaluate_policy: the iterate became non-finite at sweep {k + 1}; "
                "check r and V0 for values that overflow"
            )
        if factor * delta < tol:
            return V
    warn_not_converged("evaluate_policy", f"stopped at max_iter={max_iter} with change {delta:.3g}")
    return V


def q_from_v(mdp: MDP, V: Any) -> FloatArray:
    r"""Return the action values :math:`Q(x, a) = r(x, a) + \gamma \sum_y P(x, a, y) V(y)` (eq. 4).

    Parameters
    ----------
    mdp : MDP
        The model.
    V : (S,) array
        State values; must be finite.

    Returns
    -------
    (S, A) float array
        One sparse mat-vec: cost ``O(nnz(P) + S*A)``.

    Raises
    ------
    ValidationError
        If ``V`` has the wrong shape or a non-finite entry.

    Examples
    --------
    >>> from mdpkit import worlds
    >>> q_from_v(worlds.lab("deterministic"), [0.0] * 16).shape
    (16, 5)
    """
    m = require_mdp(mdp)
    return q_values(m, finite_array(V, "V", (m.n_states,)))
