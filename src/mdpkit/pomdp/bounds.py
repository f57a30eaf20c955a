"""Bounds on the optimal POMDP value: QMDP and FIB upper bounds, blind-policy lower bounds.

All three are sets of ``A`` linear functions of the belief, so each gives a value
``max_a b . v_a`` at any belief ``b``.
"""

from __future__ import annotations

import math
import time

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve

from mdpkit._result import warn_not_converged
from mdpkit._typing import FloatArray
from mdpkit._validate import integer, positive, require_discounted, require_pomdp
from mdpkit.model import POMDP
from mdpkit.planning import value_iteration
from mdpkit.pomdp._kernels import fib_sweep
from mdpkit.pomdp._sparse import sparse_arrays

__all__ = ["blind_lower_bound", "fib_iterate", "fib_upper_bound", "qmdp_upper_bound"]


def qmdp_upper_bound(pomdp: POMDP, *, tol: float = 1e-9) -> FloatArray:
    r"""The QMDP upper bound: the fully observed ``Q*`` as ``A`` vectors, shape ``(A, S)``.

    .. math:: V^*(b) \le \max_a \sum_x b(x)\, Q^*_{MDP}(x, a)

    ``Q*`` comes from :func:`mdpkit.value_iteration` with error at most ``tol``, and ``tol``
    is added so that the bound holds despite that error. Cost: one value iteration,
    ``O(nnz(P) + S*A)`` per sweep (Littman, Cassandra & Kaelbling 1995).
    """
    require_discounted(require_pomdp(pomdp).mdp, "qmdp_upper_bound")
    sol = value_iteration(pomdp.mdp, tol=tol)
    return np.ascontiguousarray(sol.Q.T + tol)


def fib_upper_bound(pomdp: POMDP, *, tol: float = 1e-9, max_iter: int = 10_000) -> FloatArray:
    r"""The fast informed bound (FIB, Hauskrecht 2000) as ``A`` vectors, shape ``(A, S)``.

    .. math::

        Q(x, a) \leftarrow r(x, a)
            + \gamma \sum_z \max_{a'} \sum_y P(x, a, y)\, O(y, a, z)\, Q(y, a')

    iterated from the QMDP bound. The operator is monotone and maps QMDP below itself, so
    every iterate (not only the limit) is an upper bound on :math:`V^*`, at least as tight
    as QMDP.

    Parameters
    ----------
    pomdp : POMDP
        Needs ``gamma < 1``.
    tol : float
        Stop when an iteration changes ``Q`` by less than this.
    max_iter : int
        Stop after this many iterations, with a :class:`~mdpkit.errors.ConvergenceWarning`
        (the result is still an upper bound).

    Returns
    -------
    (A, S) float array

    Raises
    ------
    ValidationError
        On a bad argument or ``gamma = 1``.

    Notes
    -----
    Cost ``O(A Z nnz(P) A)`` per iteration with the sparse per-action matrices; memory
    ``O(nnz(P) + S A Z)``.

    Examples
    --------
    >>> import mdpkit
    >>> p = mdpkit.worlds.lab_pomdp()
    >>> bool((fib_upper_bound(p) <= qmdp_upper_bound(p) + 1e-12).all())
    True
    """
    require_pomdp(pomdp)
    tol = positive(tol, "tol")
    max_iter = integer(max_iter, "max_iter")
    Q, done = fib_iterate(pomdp, tol=tol, max_iter=max_iter, deadline=math.inf)
    if not done:
        warn_not_converged("fib_upper_bound", f"stopped at max_iter={max_iter} (change >= tol)")
    return Q


def fib_iterate(
    pomdp: POMDP, *, tol: float, max_iter: int, deadline: float
) -> tuple[FloatArray, bool]:
    """FIB iterations from QMDP until ``tol``, ``max_iter`` or ``time.perf_counter() > deadline``.

    Returns the bound ``(A, S)`` (an upper bound whenever it stops) and whether it met
    ``tol``. Used by :func:`fib_upper_bound` and, on a time budget, by the solver.
    """
    Q = qmdp_upper_bound(pomdp, tol=tol)
    m = sparse_arrays(pomdp)
    Q = np.ascontiguousarray(Q)
    for _ in range(max_iter):
        Q, delta = fib_sweep(Q, m.indptr, m.indices, m.data, m.O, m.R, m.gamma)
        if delta < tol:
            return Q, True
        if time.perf_counter() > deadline:
            break
    return Q, False


def blind_lower_bound(pomdp: POMDP) -> FloatArray:
    r"""Blind-policy lower bound: the value of repeating one action forever, shape ``(A, S)``.

    .. math:: \alpha_a = (I - \gamma P_a)^{-1} r_a, \qquad V^*(b) \ge \max_a b \cdot \alpha_a

    Each vector is the exact value of an executable plan, and one backup of the set
    never lowers it, so it is a valid start for point-based value iteration
    (Hauskrecht 1997).

    Parameters
    ----------
    pomdp : POMDP
        Needs ``gamma < 1``.

    Returns
    -------
    (A, S) float array

    Notes
    -----
    Cost: ``A`` sparse LU solves of ``I - gamma P_a`` (``O(nnz)`` fill for the
    near-deterministic models of the benchmarks).

    Examples
    --------
    >>> import mdpkit
    >>> p = mdpkit.worlds.lab_pomdp()
    >>> bool((blind_lower_bound(p) <= fib_upper_bound(p) + 1e-9).all())
    True
    """
    require_pomdp(pomdp)
    require_discounted(pomdp.mdp, "blind_lower_bound")
    m = sparse_arrays(pomdp)
    S = m.R.shape[1]
    eye = sp.identity(S, format="csc")
    out = [
        spsolve(sp.csc_array(eye - m.gamma * T_a), r_a) for T_a, r_a in zip(m.T, m.R, strict=True)
    ]
    return np.stack([np.asarray(v, dtype=np.float64).reshape(S) for v in out])
