"""Linear-programming IRL from a complete policy (Ng & Russell 2000; handout problem 13)."""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.optimize import linprog

from mdpkit._result import freeze
from mdpkit._typing import FloatArray, IntArray
from mdpkit._validate import (
    as_policy,
    integer,
    nonnegative,
    positive,
    real,
    require_discounted,
    require_mdp,
)
from mdpkit.errors import SolverError, ValidationError
from mdpkit.model import MDP
from mdpkit.planning.kernels import policy_model

__all__ = [
    "DEFAULT_L1",
    "LPIRLResult",
    "MAX_CONSTRAINT_ENTRIES",
    "ZeroRewardWarning",
    "lp_irl",
    "lp_irl_result",
]

#: Default l1 weight: small enough that the LP still maximises the margins, large enough to
#: pick the sparse solution among the many that give equal margin sums (see ``docs/irl.md``).
DEFAULT_L1 = 0.05

#: The LP's constraint matrix is dense, ``S*(A-1)`` rows by ``S`` columns; refuse to build one
#: with more float64 entries than this (200 million entries = 1.6 GB) unless asked.
MAX_CONSTRAINT_ENTRIES = 200_000_000

#: Differences ``P_pi(x, y) - P(x, a, y)`` at most this large in magnitude count as zero.
_ZERO = 1e-13


class ZeroRewardWarning(UserWarning):
    """LP IRL returned a constant reward (``r = 0``): every policy is optimal for it.

    It happens when the l1 weight exceeds what a unit of reward earns in the margin sum
    ``F``; lower ``l1``.
    """


@dataclass(frozen=True)
class LPIRLResult:
    r"""The solution of the LP IRL problem (13) and what the solver reported.

    It follows the result protocol (:class:`mdpkit.Result`); every array is read-only.

    Attributes
    ----------
    r : (S,) float array
        The recovered state reward, ``r_min <= r <= r_max``; ``mdp.with_reward(r)``
        broadcasts it to every action.
    objective : float
        The optimal value :math:`F(r) - \lambda \|r\|_1` as reported by the solver.
    F : float
        The margin sum :math:`F(r) = 1^\top \sum_a (P_\pi - P_a)(I - \gamma P_\pi)^{-1} r`.
    margins : (S, A) float array
        ``margins[x, a]`` is row ``x`` of :math:`(P_\pi - P_a)(I - \gamma P_\pi)^{-1} r`,
        i.e. :math:`(Q_r(x, \pi(x)) - Q_r(x, a)) / \gamma`; all are ``>= 0`` up to the
        solver's feasibility tolerance (zero for ``a = pi(x)``).
    V : (S,) float array
        :math:`V_r^\pi = (I - \gamma P_\pi)^{-1} r`, the value of the policy under ``r``.
    l1, r_max, r_min : float
        The l1 weight :math:`\lambda` and the bounds on ``r`` that were used.
    n_constraints : int
        Rows of the constraint matrix actually passed to the solver (identically zero rows,
        such as ``a = pi(x)``, are dropped).
    status : int
        ``scipy.optimize.linprog``'s status (0: optimal).
    message : str
        The solver's message.
    iterations : int
        Simplex or interior-point iterations reported by HiGHS.
    seconds : float
        Wall-clock time: building the constraints plus solving.
    method : str
        ``"lp_irl"``.
    converged : bool
        Always ``True``: a solver failure raises :class:`~mdpkit.errors.SolverError`.
    """

    r: FloatArray
    objective: float
    F: float
    margins: FloatArray
    V: FloatArray
    l1: float
    r_max: float
    r_min: float
    n_constraints: int
    status: int
    message: str
    iterations: int
    seconds: float
    method: str = "lp_irl"
    converged: bool = True

    def __post_init__(self) -> None:
        """Check the fields (or make the arrays read-only) once, at construction."""
        freeze(self)


def _constraint_rows(mdp: MDP, P_pi: sp.csr_array) -> tuple[sp.csr_array, IntArray]:
    """``D`` ``(S*A, S)`` with row ``x*A + a`` = ``P_pi(x, .) - P(x, a, .)``, and its kept rows."""
    S, A = mdp.n_states, mdp.n_actions
    D = sp.csr_array(sp.csr_array(P_pi)[np.repeat(np.arange(S), A)] - mdp.P)
    D.data[np.abs(D.data) <= _ZERO] = 0.0
    D.eliminate_zeros()
    keep = np.flatnonzero(np.diff(D.indptr) > 0)
    return D, keep


def lp_irl_result(
    mdp: MDP,
    policy: Any,
    *,
    l1: float = DEFAULT_L1,
    r_max: float = 1.0,
    r_min: float = 0.0,
    max_entries: int = MAX_CONSTRAINT_ENTRIES,
) -> LPIRLResult:
    r"""Solve the LP IRL problem (13) for a state reward; return the reward and the solver report.

    With :math:`G_a = (P_\pi - P_a)(I - \gamma P_\pi)^{-1}` this solves

    .. math::
        \max_r \; \mathbf 1^\top \sum_a G_a r - \lambda \|r\|_1
        \quad\text{s.t.}\quad G_a r \succeq 0 \;\; \forall a,
        \qquad r_{min} \preceq r \preceq r_{max},

    with :math:`r_{min} = 0` in the handout, so that :math:`\|r\|_1 = \mathbf 1^\top r` is
    linear (for ``r_min < 0`` the reward is split as :math:`r = r^+ - r^-`). The constraints say
    that :math:`\pi` is optimal for the reward :math:`r` (:math:`Q_r(x, \pi(x)) \ge Q_r(x, a)`);
    the objective is the handout's margin sum :math:`F(r)` with an l1 penalty favouring sparse
    rewards. The LP is always feasible (any constant reward has zero margins) and bounded (the
    box), so a failure is a numerical one and raises :class:`~mdpkit.errors.SolverError`. When
    ``l1`` exceeds what a unit of reward earns in ``F``, the optimum is ``r = 0`` (or another
    constant), which makes every policy optimal; a :class:`ZeroRewardWarning` says so.

    No inverse is formed: one sparse LU of :math:`I - \gamma P_\pi` (SuperLU) is solved in
    transposed form, :math:`(I - \gamma P_\pi)^\top Y = D^\top`, for the stacked differences
    :math:`D = [P_\pi - P_a]_a`, giving :math:`G = Y^\top`. That ``G`` is dense in general:
    memory ``O(S^2 A)`` floats and time ``O(S^2 A)`` for the solves, plus the LP itself (HiGHS,
    through :func:`scipy.optimize.linprog`). Models whose ``G`` would exceed ``max_entries``
    entries are refused.

    Parameters
    ----------
    mdp : MDP
        The model; only ``P`` and ``gamma`` are used (its reward is the unknown).
    policy : (S,) int array or (S, A) array
        The demonstrated policy, assumed optimal. A stochastic policy asks that every action
        it mixes be optimal.
    l1 : float, keyword-only
        The weight :math:`\lambda \ge 0` of the l1 penalty. The default ``0.05`` is discussed in
        ``docs/irl.md``.
    r_max : float, keyword-only
        Upper bound on every ``r(x)`` (the handout uses 1).
    r_min : float, keyword-only
        Lower bound on every ``r(x)``; the handout's problem (13) has 0. A negative bound
        lets the reward penalise states (see ``docs/irl.md`` on the puddle).
    max_entries : int, keyword-only
        Refuse models whose dense constraint matrix would hold more entries.

    Returns
    -------
    LPIRLResult

    References
    ----------
    A. Ng and S. Russell, "Algorithms for inverse reinforcement learning", ICML 2000, §3.

    Examples
    --------
    >>> from mdpkit import worlds, policy_iteration
    >>> m = worlds.lab("deterministic")
    >>> res = lp_irl_result(m, policy_iteration(m).policy)
    >>> res.status, bool(res.margins.min() >= -1e-9)
    (0, True)
    """
    start = time.perf_counter()
    require_mdp(mdp)
    require_discounted(mdp, "lp_irl")
    lam = nonnegative(l1, "l1")
    rmax = positive(r_max, "r_max")
    rmin = real(r_min, "r_min", high=rmax, high_open=True)
    max_entries = integer(max_entries, "max_entries")
    pol = as_policy(mdp, policy)
    S, A = mdp.n_states, mdp.n_actions
    P_pi, _ = policy_model(mdp, pol)
    D, keep = _constraint_rows(mdp, P_pi)
    if keep.size * S > max_entries:
        raise ValidationError(
            f"the LP constraint matrix would be dense {keep.size} x {S} "
            f"({keep.size * S} entries > max_entries = {max_entries}); LP IRL needs O(S^2 A) memory"
        )
    M = sp.csc_array(sp.identity(S, format="csc") - mdp.gamma * P_pi)
    lu = spla.splu(M)
    rhs = D[keep].T.toarray() if keep.size else np.zeros((S, 0))
    G = lu.solve(rhs, trans="T").T if keep.size else np.zeros((0, S))
    f = G.sum(axis=0)
    if rmin >= 0:
        c, A_ub, bounds = -(f - lam), -G, [(rmin, rmax)] * S
    else:
        c = np.concatenate([-(f - lam), f + lam])
        A_ub, bounds = np.hstack([-G, G]), [(0.0, rmax)] * S + [(0.0, -rmin)] * S
    res = linprog(
        c,
        A_ub=A_ub if keep.size else None,
        b_ub=np.zeros(keep.size) if keep.size else None,
        bounds=bounds,
        method="highs",
    )
    if res.status != 0 or res.x is None:
        raise SolverError(
            f"linprog (HiGHS) failed on the LP IRL problem: status {res.status}: {res.message}"
        )
    x = np.asarray(res.x, dtype=np.float64)
    r = np.clip(x[:S] - x[S:] if rmin < 0 else x, rmin, rmax)
    if np.ptp(r) == 0:
        warnings.warn(
            f"lp_irl returned the constant reward r = {r[0]:g}, under which every policy is "
            f"optimal: l1 = {lam:g} outweighs the margins (largest objective coefficient "
            f"{float(f.max(initial=0.0)):.4g}); lower l1",
            ZeroRewardWarning,
            stacklevel=2,
        )
    margins = np.zeros(S * A)
    margins[keep] = G @ r
    V = lu.solve(r)
    return LPIRLResult(
        r=r,
        objective=float(-res.fun),
        F=float(f @ r),
        margins=margins.reshape(S, A),
        V=np.asarray(V, dtype=np.float64),
        l1=lam,
        r_max=rmax,
        r_min=rmin,
        n_constraints=int(keep.size),
        status=int(res.status),
        message=str(res.message),
        iterations=int(getattr(res, "nit", 0) or 0),
        seconds=time.perf_counter() - start,
    )


def lp_irl(
    mdp: MDP,
    policy: Any,
    *,
    l1: float = DEFAULT_L1,
    r_max: float = 1.0,
    r_min: float = 0.0,
    max_entries: int = MAX_CONSTRAINT_ENTRIES,
) -> FloatArray:
    r"""Return a state reward ``(S,)`` under which ``policy`` is optimal, by LP IRL (problem 13).

    The reward of :func:`lp_irl_result` (see there for the LP, its cost and the parameters);
    plug it back with ``mdp.with_reward(r)``, which broadcasts it to every action.

    Under a state-only reward, actions with the same next-state distribution have the same
    ``Q``: at the goal, NoOp ties with every move into a wall (assignment 4.1 i).

    Examples
    --------
    >>> from mdpkit import worlds, policy_iteration
    >>> m = worlds.lab("deterministic")
    >>> r = lp_irl(m, policy_iteration(m).policy)
    >>> r.shape, int(r.argmax())
    ((16,), 15)
    """
    return lp_irl_result(mdp, policy, l1=l1, r_max=r_max, r_min=r_min, max_entries=max_entries).r
