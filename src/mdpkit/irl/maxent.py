r"""Maximum-entropy IRL from state/action demonstrations (Ziebart et al. 2008, 2010).

The model. A reward linear in features, :math:`r_\theta(x, a) = \phi(x, a)^\top \theta`, and the
discounted *soft* Bellman equation with inverse temperature :math:`\eta`,

.. math::
    Q_\theta(x, a) = r_\theta(x, a) + \gamma \sum_y P(x, a, y) V_\theta(y), \qquad
    V_\theta(x) = \frac1\eta \log \sum_a e^{\eta Q_\theta(x, a)},

whose solution defines the maximum-causal-entropy policy
:math:`\pi_\theta(a \mid x) = e^{\eta (Q_\theta(x, a) - V_\theta(x))}` (Ziebart, Bagnell &
Dey 2010, discounted infinite-horizon form). For state/action pairs
:math:`\mathcal D = \{(x_i, a_i)\}` (rather than whole trajectories) the estimate maximises the
average log-likelihood of the pairs under that policy, with a Gaussian prior,

.. math::
    L(\theta) = \frac1n \sum_i \eta\,\bigl(Q_\theta(x_i, a_i) - V_\theta(x_i)\bigr)
    - \frac{\ell_2}2 \|\theta\|^2 .

The gradient. Differentiating the fixed point (:math:`dV = \Pi\,dQ`, :math:`dQ = \Phi\,d\theta
+ \gamma P\,dV`, with :math:`\Pi` the soft policy) gives

.. math::
    \nabla L = \frac\eta n \Bigl[\Phi^\top N + \Phi_\pi^\top (I - \gamma P_\pi)^{-\top}
    (\gamma P^\top N - N_X)\Bigr] - \ell_2 \theta ,

with :math:`N` the pair counts, :math:`N_X` the state counts and :math:`\Phi_\pi = \Pi\Phi`.
This is MaxEnt IRL's "empirical minus expected feature counts": the discounted feature
visitation of (one demonstrated step, then the soft policy) minus that of the soft policy from
the demonstrated states. One sparse LU of :math:`(I - \gamma P_\pi)` per gradient.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.optimize import OptimizeResult, minimize

from mdpkit._result import Progress, freeze, notify, warn_not_converged
from mdpkit._typing import FloatArray
from mdpkit._validate import callback as check_callback
from mdpkit._validate import (
    finite_array,
    integer,
    nonnegative,
    positive,
    require_discounted,
    require_mdp,
)
from mdpkit.errors import ValidationError
from mdpkit.irl.demonstrations import demo_counts
from mdpkit.model import MDP

__all__ = ["MaxEntIRLResult", "maxent_irl", "maxent_irl_result", "soft_bellman"]

#: Tolerance and step limit of the inner soft Bellman solves.
_SOFT_TOL = 1e-11
_SOFT_MAX_ITER = 100


@dataclass(frozen=True)
class MaxEntIRLResult:
    r"""The maximum-entropy IRL estimate and its fit.

    It follows the result protocol (:class:`mdpkit.Result`); every array is read-only.

    Attributes
    ----------
    r : (S, A) float array
        The recovered reward :math:`r_\theta(x, a) = \phi(x, a)^\top \theta` (constant over
        actions for state features).
    theta : (K,) float array
        The feature weights.
    policy : (S, A) float array
        The soft-optimal policy :math:`\pi_\theta` under the recovered reward.
    V : (S,) float array
        The soft values :math:`V_\theta`.
    log_likelihood : float
        The average log-likelihood :math:`\frac1n \sum_i \log \pi_\theta(a_i \mid x_i)`
        (without the prior term).
    iterations : int
        L-BFGS iterations.
    evaluations : int
        Objective and gradient evaluations (one soft Bellman solve each).
    converged : bool
        Whether L-BFGS met its tolerance and every inner soft Bellman solve met its own.
    message : str
        The optimiser's message, and how many inner solves stopped at their step limit.
    seconds : float
        Wall-clock time.
    method : str
        ``"maxent_irl"``.
    """

    r: FloatArray
    theta: FloatArray
    policy: FloatArray
    V: FloatArray
    log_likelihood: float
    iterations: int
    evaluations: int
    converged: bool
    message: str
    seconds: float
    method: str = "maxent_irl"

    def __post_init__(self) -> None:
        """Check the fields (or make the arrays read-only) once, at construction."""
        freeze(self)


def _soft_backup(
    mdp: MDP, R: FloatArray, V: FloatArray, eta: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """One soft Bellman backup: ``(Q, V_new, log_pi)``."""
    Q = R + mdp.gamma * (mdp.P @ V).reshape(mdp.n_states, mdp.n_actions)
    m = Q.max(axis=1)
    V_new = m + np.log(np.exp(eta * (Q - m[:, None])).sum(axis=1)) / eta
    return Q, V_new, eta * (Q - V_new[:, None])


def _chain(mdp: MDP, pi: FloatArray) -> sp.csc_array:
    """``I - gamma P_pi`` (CSC) for a valid ``(S, A)`` policy, without re-validating it."""
    S, A = mdp.n_states, mdp.n_actions
    Pi = sp.csr_array(
        (pi.reshape(-1), np.arange(S * A), np.arange(0, S * A + 1, A)), shape=(S, S * A)
    )
    return sp.csc_array(sp.identity(S, format="csc") - mdp.gamma * (Pi @ mdp.P))


def _solve_soft(
    mdp: MDP,
    R: FloatArray,
    eta: float,
    V0: FloatArray | None,
    *,
    tol: float,
    max_iter: int,
    callback: Callable[[Progress], Any] | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray, bool]:
    """Soft policy iteration; ``(V, Q, log_pi, converged)`` with ``log_pi = eta (Q - V)``."""
    S = mdp.n_states
    V = np.zeros(S) if V0 is None else np.array(V0, dtype=np.float64)
    converged = False
    begin = time.perf_counter()
    for k in range(1, max_iter + 1):
        Q, V_new, log_pi = _soft_backup(mdp, R, V, eta)
        residual = float(np.max(np.abs(V_new - V)))
        if residual < tol:
            converged = True
            break
        info = Progress(
            method="soft_bellman",
            iteration=k,
            total=max_iter,
            residual=residual,
            seconds=time.perf_counter() - begin,
            value=V_new,
        )
        if notify(callback, info):
            break
        pi = np.exp(log_pi)
        reward = np.sum(pi * (R - log_pi / eta), axis=1)
        V = spla.splu(_chain(mdp, pi)).solve(reward)
    Q, V, log_pi = _soft_backup(mdp, R, V_new, eta)
    return V, Q, log_pi, converged


def soft_bellman(
    mdp: MDP,
    r: Any,
    eta: float,
    *,
    V0: Any = None,
    tol: float = 1e-10,
    max_iter: int = 200,
    callback: Callable[[Progress], Any] | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    r"""Solve the soft Bellman equation for a reward ``(S, A)``; return ``(V, Q, policy)``.

    :math:`V(x) = \frac1\eta \log \sum_a \exp(\eta Q(x, a))`, :math:`Q = r + \gamma P V`,
    by soft policy iteration: evaluate the current soft policy :math:`\pi` exactly,
    :math:`(I - \gamma P_\pi) V = \sum_a \pi (r - \frac1\eta \log \pi)` (sparse LU), then
    set :math:`\pi \propto e^{\eta Q}`. This is Newton's method on the smooth Bellman
    equation: a handful of steps, each one factorisation plus ``O(nnz(P) + S A)``. Stops when
    the sup-norm soft Bellman residual is below ``tol``; otherwise (``max_iter`` steps, or
    the callback returned ``True``) warns once (:class:`~mdpkit.errors.ConvergenceWarning`).
    ``policy`` is :math:`e^{\eta (Q - V)}`.

    Parameters
    ----------
    mdp : MDP
        Gives ``P`` and ``gamma < 1``; its reward is not used.
    r : (S, A) or (S,) float array
        The reward; a state reward is repeated over the actions.
    eta : float
        Inverse temperature :math:`\eta > 0`.
    V0 : (S,) float array, keyword-only
        Initial values (default 0).
    tol : float, keyword-only
        Tolerance on the sup-norm change of ``V`` in one backup.
    max_iter : int, keyword-only
        At most this many policy-iteration steps.
    callback : callable, keyword-only
        ``callback(info)`` with a :class:`mdpkit.Progress` after each step that did not meet
        ``tol`` (``info.residual`` is the change of ``V``); ``True`` stops the solve.

    Returns
    -------
    V : (S,) float array
    Q : (S, A) float array
    policy : (S, A) float array

    Raises
    ------
    ValidationError
        On a bad argument, or ``gamma = 1``.

    Examples
    --------
    >>> from mdpkit import worlds
    >>> m = worlds.lab("deterministic")
    >>> V, Q, pi = soft_bellman(m, m.r, 10.0)
    >>> bool(abs(pi.sum(axis=1) - 1).max() < 1e-12), int(pi[15].argmax())
    (True, 4)
    """
    require_mdp(mdp)
    require_discounted(mdp, "soft_bellman")
    e = positive(eta, "eta")
    R = finite_array(r, "r")
    S, A = mdp.n_states, mdp.n_actions
    if R.shape == (S,):
        R = np.repeat(R[:, None], A, axis=1)
    if R.shape != (S, A):
        raise ValidationError(
            f"r must have shape (S, A) = ({S}, {A}) or (S,) = ({S},), got {R.shape}"
        )
    start = None if V0 is None else finite_array(V0, "V0", (S,))
    steps = integer(max_iter, "max_iter")
    V, Q, log_pi, converged = _solve_soft(
        mdp,
        R,
        e,
        start,
        tol=positive(tol, "tol"),
        max_iter=steps,
        callback=check_callback(callback),
    )
    if not converged:
        warn_not_converged(
            "soft_bellman",
            f"stopped after at most max_iter={steps} steps "
            f"before the change of V fell below tol={tol:g}",
        )
    pi = np.exp(log_pi)
    return V, Q, pi / pi.sum(axis=1, keepdims=True)


def _features(mdp: MDP, features: Any) -> FloatArray:
    """Features as ``(S*A, K)``: state features ``(S, K)`` are repeated over the actions."""
    S, A = mdp.n_states, mdp.n_actions
    if features is None:
        return np.repeat(np.eye(S), A, axis=0)
    phi = finite_array(features, "features")
    if phi.ndim == 2 and phi.shape[0] == S and phi.shape[1] > 0:
        out = np.repeat(phi, A, axis=0)
    elif phi.ndim == 3 and phi.shape[:2] == (S, A) and phi.shape[2] > 0:
        out = phi.reshape(S * A, -1)
    else:
        raise ValidationError(
            f"features must have shape (S, K) = ({S}, K) or (S, A, K) = ({S}, {A}, K) with "
            f"K >= 1, got {phi.shape}"
        )
    return out


def _objective(
    mdp: MDP,
    theta: FloatArray,
    *,
    Phi: FloatArray,
    N: FloatArray,
    eta: float,
    l2: float,
    V0: FloatArray | None,
) -> tuple[float, FloatArray, FloatArray, bool]:
    """``(-L(theta), -grad L(theta), V_theta, soft solve converged)``.

    For features ``Phi`` (S*A, K) and counts ``N`` (S, A). The gradient is the adjoint formula
    of the module docstring: one transposed sparse solve.
    """
    S, A = mdp.n_states, mdp.n_actions
    n = float(N.sum())
    R = (Phi @ theta).reshape(S, A)
    V, _, log_pi, ok = _solve_soft(mdp, R, eta, V0, tol=_SOFT_TOL, max_iter=_SOFT_MAX_ITER)
    pi = np.exp(log_pi)
    N_flat = N.reshape(-1)
    ll = float(N_flat @ log_pi.reshape(-1)) / n
    back = mdp.gamma * (mdp.P.T @ N_flat)
    w = spla.splu(_chain(mdp, pi)).solve(back - N.sum(axis=1), trans="T")
    Phi_pi = (pi.reshape(S, A, 1) * Phi.reshape(S, A, -1)).sum(axis=1)
    grad = eta / n * (Phi.T @ N_flat + Phi_pi.T @ w) - l2 * theta
    return -(ll - 0.5 * l2 * float(theta @ theta)), -grad, V, ok


def maxent_irl_result(
    mdp: MDP,
    demos: Any,
    eta: float,
    *,
    features: Any = None,
    l2: float = 1e-3,
    tol: float = 1e-6,
    max_iter: int = 500,
    callback: Callable[[Progress], Any] | None = None,
) -> MaxEntIRLResult:
    r"""Maximum-entropy IRL: the reward whose soft-optimal policy best explains ``demos``.

    Maximises :math:`L(\theta)` of :mod:`mdpkit.irl.maxent` (the likelihood of the demonstrated
    pairs under the maximum-causal-entropy policy, plus a Gaussian prior) with L-BFGS-B
    (:func:`scipy.optimize.minimize`), using the exact gradient obtained by differentiating the
    soft Bellman fixed point. Cost per evaluation: one :func:`soft_bellman` solve (a few sparse
    LUs of :math:`I - \gamma P_\pi`) plus one transposed solve and ``O(nnz(P) K + S A K)``.

    Parameters
    ----------
    mdp : MDP
        Gives ``P`` and ``gamma``; its reward is not used.
    demos : (states, actions)
        Equal-length integer arrays, e.g. from :func:`sample_demonstrations`; at least one pair.
    eta : float
        Inverse temperature :math:`\eta > 0` of the soft Bellman equation (the demonstrator's
        confidence, as in :func:`ml_irl`).
    features : (S, K) or (S, A, K) array, keyword-only
        State (or state-action) features; one-hot state features ``eye(S)`` by default, so that
        ``theta`` is the state reward itself.
    l2 : float, keyword-only
        Weight of the Gaussian prior; it also fixes the constant that a state reward is only
        determined up to.
    tol : float, keyword-only
        L-BFGS-B's gradient tolerance.
    max_iter : int, keyword-only
        At most this many L-BFGS iterations; if reached, ``converged=False`` and a
        :class:`~mdpkit.errors.ConvergenceWarning` is issued. The same happens when an
        inner soft Bellman solve stops at its own step limit (100 steps) unconverged.
    callback : callable, keyword-only
        ``callback(info)`` with a :class:`mdpkit.Progress` after each L-BFGS iteration
        (``info.theta`` is the current ``theta``, ``info.objective`` the objective
        :math:`-L(\theta)`); returning ``True`` stops the fit (``converged=False``).

    Returns
    -------
    MaxEntIRLResult

    Raises
    ------
    ValidationError
        On a bad argument, ``gamma = 1`` or no demonstrations.

    References
    ----------
    B. Ziebart, A. Maas, J. A. Bagnell, A. Dey, "Maximum entropy inverse reinforcement
    learning", AAAI 2008. B. Ziebart, J. A. Bagnell, A. Dey, "Modeling interaction via the
    principle of maximum causal entropy", ICML 2010.
    """
    start = time.perf_counter()
    require_mdp(mdp)
    require_discounted(mdp, "maxent_irl")
    e = positive(eta, "eta")
    weight = nonnegative(l2, "l2")
    gtol = positive(tol, "tol")
    steps = integer(max_iter, "max_iter")
    check_callback(callback)
    N = demo_counts(mdp, demos)
    if N.sum() == 0:
        raise ValidationError("demos is empty: maxent_irl needs at least one state/action pair")
    Phi = _features(mdp, features)
    state: dict[str, Any] = {"V": None, "evals": 0, "unconverged": 0, "iterations": 0}

    def fun(theta: FloatArray) -> tuple[float, FloatArray]:
        value, grad, state["V"], ok = _objective(
            mdp, theta, Phi=Phi, N=N, eta=e, l2=weight, V0=state["V"]
        )
        state["evals"] += 1
        state["unconverged"] += not ok
        return value, grad

    def progress(intermediate_result: OptimizeResult) -> None:
        state["iterations"] += 1
        info = Progress(
            method="maxent_irl",
            iteration=state["iterations"],
            total=steps,
            objective=float(intermediate_result.fun),
            seconds=time.perf_counter() - start,
            theta=np.asarray(intermediate_result.x),
        )
        if notify(callback, info):
            raise StopIteration

    opt = minimize(
        fun,
        np.zeros(Phi.shape[1]),
        jac=True,
        method="L-BFGS-B",
        options={"gtol": gtol, "maxiter": steps},
        callback=None if callback is None else progress,
    )
    theta = np.asarray(opt.x, dtype=np.float64)
    R = (Phi @ theta).reshape(mdp.n_states, mdp.n_actions)
    V, _, log_pi, ok = _solve_soft(mdp, R, e, state["V"], tol=_SOFT_TOL, max_iter=_SOFT_MAX_ITER)
    state["unconverged"] += not ok
    pi = np.exp(log_pi)
    pi /= pi.sum(axis=1, keepdims=True)
    message = str(opt.message)
    if state["unconverged"]:
        message += (
            f"; the inner soft Bellman solve stopped at its step limit "
            f"({_SOFT_MAX_ITER}) in {state['unconverged']} of "
            f"{state['evals'] + 1} solves"
        )
    converged = bool(opt.success) and not state["unconverged"]
    if not converged:
        warn_not_converged("maxent_irl", f"L-BFGS-B stopped: {message}")
    return MaxEntIRLResult(
        r=R,
        theta=theta,
        policy=pi,
        V=V,
        log_likelihood=float(np.sum(N * log_pi)) / float(N.sum()),
        iterations=int(opt.nit),
        evaluations=int(state["evals"]),
        converged=converged,
        message=message,
        seconds=time.perf_counter() - start,
    )


def maxent_irl(
    mdp: MDP,
    demos: Any,
    eta: float,
    *,
    features: Any = None,
    l2: float = 1e-3,
    tol: float = 1e-6,
    max_iter: int = 500,
    callback: Callable[[Progress], Any] | None = None,
) -> FloatArray:
    r"""Return the maximum-entropy IRL reward ``(S, A)`` (see :func:`maxent_irl_result`).

    Examples
    --------
    >>> from mdpkit import worlds, sample_demonstrations, policy_iteration
    >>> m = worlds.lab("deterministic")
    >>> r = maxent_irl(m, sample_demonstrations(m, 800, 10.0, rng=0), 10.0)
    >>> r.shape, int(r[:, 0].argmax())
    ((16, 5), 15)
    """
    return maxent_irl_result(
        mdp,
        demos,
        eta,
        features=features,
        l2=l2,
        tol=tol,
        max_iter=max_iter,
        callback=callback,
    ).r
