"""Bounds on the optimal POMDP value: QMDP and FIB upper bounds, blind-policy lower bounds.

All three are sets of ``A`` linear functions of the belief, so each gives a value
``max_a b . v_a`` at any belief ``b``.
"""

from __future__ import annotations

import numpy as np

from mdpkit._typing import FloatArray
from mdpkit.model import POMDP
from mdpkit._validate import require_discounted
from mdpkit.planning import value_iteration
from mdpkit.pomdp._arrays import model_arrays

__all__ = ["blind_lower_bound", "fib_upper_bound", "qmdp_upper_bound"]


def qmdp_upper_bound(pomdp: POMDP, *, tol: float = 1e-9) -> FloatArray:
    r"""The QMDP upper bound: the fully observed ``Q*`` as ``A`` vectors, shape ``(A, S)``.

    .. math:: V^*(b) \le \max_a \sum_x b(x)\, Q^*_{MDP}(x, a)

    ``Q*`` comes from :func:`mdpkit.value_iteration` with error at most ``tol``, and ``tol``
    is added so that the bound holds despite that error. Cost: one value iteration,
    ``O(nnz(P) + S*A)`` per sweep (Littman, Cassandra & Kaelbling 1995).
    """
    require_discounted(pomdp.mdp, "qmdp_upper_bound")
    sol = value_iteration(pomdp.mdp, tol=tol)
    return np.ascontiguousarray(sol.Q.T + tol)


def fib_upper_bound(pomdp: POMDP, *, tol: float = 1e-9, max_iter: int = 10_000) -> FloatArray:
    r"""The fast informed bound (FIB, Hauskrecht 2000) as ``A`` vectors, shape ``(A, S)``.

    .. math::

        Q(x, a) \leftarrow r(x, a)
            + \gamma \sum_z \max_{a'} \sum_y P(x, a, y)\, O(y, a, z)\, Q(y, a')

    iterated from the QMDP bound. The operator is monotone and maps QMDP below itself, so
    every iterate (not only the limit) is an upper bound on :math:`V^*`, at least as tight
    as QMDP. Stops when an iteration changes ``Q`` by less than ``tol`` or after ``max_iter``
    iterations. Cost ``O(A^2 Z S^2)`` per iteration.
    """
    Q = qmdp_upper_bound(pomdp, tol=tol)
    arr = model_arrays(pomdp)
    M2 = arr.M.reshape(-1, arr.M.shape[-1])
    A, Z, S, _ = arr.M.shape
    for _ in range(max_iter):
        nxt = (M2 @ Q.T).reshape(A, Z, S, A).max(axis=3).sum(axis=1)
        nxt *= arr.gamma
        nxt += arr.R
        nxt = np.minimum(nxt, Q)
        delta = float(np.max(Q - nxt))
        Q = nxt
        if delta < tol:
            break
    return Q


def blind_lower_bound(pomdp: POMDP) -> FloatArray:
    r"""Blind-policy lower bound: the value of repeating one action forever, shape ``(A, S)``.

    .. math:: \alpha_a = (I - \gamma P_a)^{-1} r_a, \qquad V^*(b) \ge \max_a b \cdot \alpha_a

    Each vector is the exact value of an executable plan, and one backup of the set
    never lowers it, so it is a valid start for point-based value iteration
    (Hauskrecht 1997). Cost: ``A`` dense solves, ``O(A S^3)``.
    """
    require_discounted(pomdp.mdp, "blind_lower_bound")
    arr = model_arrays(pomdp)
    S = arr.T.shape[1]
    eye = np.eye(S)
    pairs = zip(arr.T, arr.R, strict=True)
    return np.stack([np.linalg.solve(eye - arr.gamma * T_a, r_a) for T_a, r_a in pairs])
