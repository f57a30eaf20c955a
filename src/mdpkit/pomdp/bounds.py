"""Bounds on the optimal POMDP value: QMDP and FIB upper bounds, blind-policy lower bounds.

All three are sets of ``A`` linear functions of the belief, so each gives a value
``max_a b . v_a`` at any belief ``b``.
"""

from __future__ import annotations

import math
import time
import warnings

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve

from mdpkit._result import warn_not_converged
from mdpkit._typing import FloatArray
from mdpkit._validate import integer, positive, require_discounted, require_pomdp
from mdpkit.errors import ConvergenceWarning
from mdpkit.model import POMDP
from mdpkit.planning import evaluate_policy, q_from_v, value_iteration
from mdpkit.planning.evaluation import LU_MAX_STATES
from mdpkit.pomdp._factored import factored_arrays, fib_sweep_f
from mdpkit.pomdp._kernels import fib_sweep
from mdpkit.pomdp._sparse import sparse_arrays

__all__ = [
    "blind_iterate",
    "blind_lower_bound",
    "fib_iterate",
    "fib_upper_bound",
    "qmdp_iterate",
    "qmdp_upper_bound",
]

#: Sweeps of the QMDP value iteration before its bound is certified by policy evaluation.
QMDP_SWEEPS = 10_000
#: Policy-iteration steps that tighten an unconverged QMDP bound on models of at most
#: ``LU_MAX_STATES`` states (exact evaluation by sparse LU).
QMDP_PI_STEPS = 20
#: Relative slack added to the QMDP vectors for the rounding of the value iteration.
SLACK = 1e-12


class _Clock:
    """A deadline for a loop of similar steps: a step starts only if the last one would fit.

    ``spent()`` (also usable as a callback, whatever its arguments) is True once
    ``time.perf_counter() + last step >= deadline``, where the last step is the time since
    the previous call. So a stage overruns its deadline by at most its first step.
    """

    def __init__(self, deadline: float) -> None:
        self.deadline = deadline
        self.last = time.perf_counter()
        self.step = 0.0

    def spent(self, *_: object) -> bool:
        now = time.perf_counter()
        self.step, self.last = now - self.last, now
        return now + self.step >= self.deadline


def qmdp_upper_bound(pomdp: POMDP, *, tol: float = 1e-9) -> FloatArray:
    r"""The QMDP upper bound: the fully observed ``Q*`` as ``A`` vectors, shape ``(A, S)``.

    .. math:: V^*(b) \le \max_a \sum_x b(x)\, Q^*_{MDP}(x, a)

    ``Q`` comes from :func:`mdpkit.value_iteration` (target error ``tol``), and its
    certified ``error_bound`` :math:`\epsilon` (with :math:`|Q - Q^*| \le \gamma \epsilon`)
    is added, so that the bound holds even where the iteration stopped unconverged.
    Cost: one value iteration, ``O(nnz(P) + S*A)`` per sweep (Littman, Cassandra &
    Kaelbling 1995).
    """
    require_discounted(require_pomdp(pomdp).mdp, "qmdp_upper_bound")
    Q, _ = qmdp_iterate(pomdp, tol=tol, deadline=math.inf)
    return Q


def qmdp_iterate(pomdp: POMDP, *, tol: float, deadline: float) -> tuple[FloatArray, bool]:
    """QMDP vectors ``(A, S)`` plus their certified error, and whether ``tol`` was met.

    The value iteration stops at ``tol`` or once ``time.perf_counter() >= deadline``
    (checked after every sweep); either way the vectors are an upper bound. A relative
    slack of ``1e-12`` covers the rounding of the sweeps.
    """
    mdp = pomdp.mdp
    g = mdp.gamma
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        sol = value_iteration(
            mdp,
            tol=tol,
            max_iter=QMDP_SWEEPS,
            callback=_Clock(deadline).spent,
        )
    Q = sol.Q.T + sol.error_bound
    done = bool(sol.converged)
    pol = sol.policy
    steps = 0
    while not done and mdp.n_states <= LU_MAX_STATES and steps < QMDP_PI_STEPS:
        if time.perf_counter() >= deadline:
            break
        # for any V, |V* - V| <= |T V - V| / (1 - gamma): certify the exact value of pol
        V = evaluate_policy(mdp, pol, method="exact")
        QV = q_from_v(mdp, V)
        res = float(np.abs(QV.max(axis=1) - V).max())
        Q = np.minimum(Q, QV.T + g * res / (1.0 - g))
        done = g * res / (1.0 - g) <= tol
        new = QV.argmax(axis=1)
        if np.array_equal(new, pol):
            break
        pol = new
        steps += 1
    Q += SLACK * (1.0 + np.abs(Q))
    return np.ascontiguousarray(Q), done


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
    pomdp: POMDP,
    *,
    tol: float,
    max_iter: int,
    deadline: float,
    start: FloatArray | None = None,
    observed: bool = False,
) -> tuple[FloatArray, bool]:
    """FIB iterations from ``start`` (default QMDP) until ``tol``, ``max_iter`` or the deadline.

    ``start`` must be an upper bound ``(A, S)``; every iterate is then one too. Returns the
    bound and whether it met ``tol``; ``time.perf_counter() >= deadline`` is checked after
    every sweep. With ``observed`` the observation is ``(x', z)`` of the model's factor
    (:func:`~mdpkit.pomdp._factored.fib_sweep_f`), the FIB of the mixed-observability
    problem. Used by :func:`fib_upper_bound` and, on a time budget, by the solver.
    """
    Q = qmdp_upper_bound(pomdp, tol=tol) if start is None else start
    Q = np.ascontiguousarray(Q)
    clock = _Clock(deadline)
    if observed:
        f = factored_arrays(pomdp)
    for _ in range(max_iter):
        if clock.spent():
            break
        if observed:
            Q, delta = fib_sweep_f(Q, f.indptr, f.indices, f.data, f.O, f.R, f.gamma, f.fx)
        else:
            m = sparse_arrays(pomdp)
            Q, delta = fib_sweep(Q, m.indptr, m.indices, m.data, m.O, m.R, m.gamma)
        if delta < tol:
            return Q, True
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
    vecs, _ = blind_iterate(pomdp, deadline=math.inf)
    return vecs


def blind_iterate(pomdp: POMDP, *, deadline: float) -> tuple[FloatArray, bool]:
    """The blind vectors ``(A, S)``, one LU solve per action until the deadline.

    Actions not solved by ``deadline`` get the constant vector ``min r / (1 - gamma)``, a
    lower bound on the value of every plan. Returns the vectors and whether all were solved.
    """
    m = sparse_arrays(pomdp)
    A, S = m.R.shape
    out = np.full((A, S), float(m.R.min()) / (1.0 - m.gamma))
    eye = sp.identity(S, format="csc")
    clock = _Clock(deadline)
    for a, (T_a, r_a) in enumerate(zip(m.T, m.R, strict=True)):
        if clock.spent():
            return out, False
        v = spsolve(sp.csc_array(eye - m.gamma * T_a), r_a)
        out[a] = np.asarray(v, dtype=np.float64).reshape(S)
    return out, True
