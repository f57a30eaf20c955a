"""Value iteration (eq. 5, assignment 2.2) and Gauss-Seidel value iteration."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from mdpkit._result import Progress
from mdpkit._typing import FloatArray
from mdpkit._validate import choice
from mdpkit.model import MDP
from mdpkit.planning._backend import kernels
from mdpkit.planning._loops import (
    Step,
    ThreadChooser,
    certified_sweep,
    check_finite,
    common_options,
    csr,
    finish,
    readonly,
    solver_loop,
    span_loop,
    start_values,
    threaded,
)
from mdpkit.planning.result import Solution
from mdpkit.planning.stopping import bound_corrected, error_bound, macqueen_bounds, supnorm_bound

__all__ = ["STOPPING_RULES", "gauss_seidel", "value_iteration"]

#: Gauss-Seidel certifies with a Jacobi sweep at least this often (about 6% extra work).
_CHECK_EVERY = 16

#: The stopping rules of :func:`value_iteration`.
STOPPING_RULES = ("span", "supnorm")


@threaded
def value_iteration(
    mdp: MDP,
    *,
    tol: float = 1e-8,
    max_iter: int = 1_000_000,
    V0: Any = None,
    stopping: str = "span",
    callback: Callable[[Progress], Any] | None = None,
) -> Solution:
    r"""Optimal values and policy by value iteration on Q (eq. 5).

    .. math:: V_{k+1}(x) = \max_a r(x,a) + \gamma \sum_y P(x,a,y) V_k(y)

    With ``stopping="span"`` (default) it stops when the MacQueen-Porteus bounds
    :math:`\frac{\gamma}{1-\gamma}[\min d, \max d]` on :math:`V^* - V_{k+1}`, with
    :math:`d = V_{k+1} - V_k`, are narrower than ``2 * tol``, and returns the midpoint
    estimate :math:`V_{k+1} + \frac{\gamma}{1-\gamma}\frac{\min d + \max d}{2}` (Puterman
    1994, §6.6.3). With ``stopping="supnorm"`` it runs the handout's loop: stop when
    :math:`\frac{\gamma}{1-\gamma}\|d\|_\infty < tol` and return :math:`V_{k+1}` itself
    (Puterman 1994, Thm 6.3.1). Either way ``error_bound`` certifies
    :math:`\|V - V^*\|_\infty`. Each sweep is one parallel numba pass over the CSR arrays
    with the row maximum on the fly: cost ``O(nnz(P) + S*A)``, memory ``O(S)``.

    Parameters
    ----------
    mdp : MDP
        A discounted model (``gamma < 1``).
    tol : float
        Bound on ``max |V - V*|`` of the returned ``V`` (> 0).
    max_iter : int
        At most this many sweeps (>= 1); if reached, ``converged=False`` and one
        :class:`~mdpkit.errors.ConvergenceWarning` is issued.
    V0 : (S,) array, optional
        Starting values (default 0), finite.
    stopping : {'span', 'supnorm'}
        The stopping rule (see above).
    callback : callable, optional
        Called as ``callback(info)`` with a :class:`~mdpkit.Progress` after each sweep
        (``info.value`` is ``V``, ``info.residual`` the sup-norm change
        :math:`\|d\|_\infty`, ``info.error_bound`` the current bound); returning ``True``
        stops the run.

    Returns
    -------
    Solution
        ``method="value_iteration"``.

    Raises
    ------
    ValidationError
        On a bad argument (naming it), or ``gamma = 1``.
    SolverError
        As soon as an iterate is not finite (overflowing rewards).

    References
    ----------
    Puterman, M. L. (1994). *Markov Decision Processes*, §6.3 and §6.6.

    Examples
    --------
    >>> from mdpkit import worlds
    >>> sol = value_iteration(worlds.lab("deterministic"))
    >>> int(sol.policy[15]), sol.error_bound <= 1e-8, sol.iterations < 100
    (4, True, True)
    >>> value_iteration(worlds.lab("deterministic"), stopping="supnorm").iterations
    418
    """
    method = "value_iteration"
    m, tol, max_iter = common_options(mdp, tol, max_iter, callback, method)
    rule = choice(stopping, "stopping", STOPPING_RULES)
    V = start_values(m, V0)
    start = time.perf_counter()
    if rule == "span":
        V, _, out = span_loop(
            m, V, tol=tol, max_iter=max_iter, method=method, callback=callback, start=start
        )
        return finish(m, V, out, rule="MacQueen bounds")
    ip, ix, dt, r = csr(m)
    g, A = m.gamma, m.n_actions
    it = [V, np.empty_like(V)]  # the iterate and the buffer the next sweep writes
    pol = np.empty(m.n_states, dtype=np.int64)
    run = ThreadChooser(m.n_states)
    kernel = kernels(m.n_states).bellman_sweep_stats

    def sweep(k: int) -> Step:
        dmin, dmax, bad = run(kernel, ip, ix, dt, r, g, it[0], A, it[1], pol)
        check_finite(bad, method, k)
        it.reverse()
        bound = supnorm_bound(dmin, dmax, g)
        return Step(max(abs(dmin), abs(dmax)), bound, bound < tol, readonly(it[0]))

    out = solver_loop(
        sweep, method=method, tol=tol, max_iter=max_iter, callback=callback, start=start
    )
    return finish(m, it[0], out, rule="sup-norm rule")


@threaded
def gauss_seidel(
    mdp: MDP,
    *,
    tol: float = 1e-8,
    max_iter: int = 1_000_000,
    V0: Any = None,
    callback: Callable[[Progress], Any] | None = None,
) -> Solution:
    r"""Gauss-Seidel value iteration: in-place Bellman sweeps, self-loops solved.

    .. math:: V(x) \leftarrow \max_a \frac{r(x,a) + \gamma \sum_{y \ne x} P(x,a,y) V(y)}
              {1 - \gamma P(x,a,x)}, \quad x = 0, 1, \dots, S-1

    States later in the sweep already see the new values of earlier ones, which speeds up
    propagation along the state order, and each update is the fixed point of the state's
    own equation given the others (Puterman 1994, §6.3.3). Sweeps alternate between
    increasing and decreasing state order, so values travel both ways. The sweep is
    sequential (one thread). Once the span of the in-place changes suggests convergence, one Jacobi
    sweep (and one every 16 sweeps in any case) certifies the result with the MacQueen
    bounds (:mod:`mdpkit.planning.stopping`) and the bound-corrected values are returned.
    Cost per sweep ``O(nnz(P) + S*A)``.

    Parameters
    ----------
    mdp : MDP
        A discounted model (``gamma < 1``).
    tol : float
        Certified bound on ``max |V - V*|`` (> 0).
    max_iter : int
        At most this many sweeps (>= 1).
    V0 : (S,) array, optional
        Starting values (default 0).
    callback : callable, optional
        ``callback(info)`` with a :class:`~mdpkit.Progress` after each sweep; ``True`` stops.

    Returns
    -------
    Solution
        ``method="gauss_seidel"``; ``iterations`` counts in-place and certifying sweeps.

    Raises
    ------
    ValidationError
        On a bad argument, or ``gamma = 1``.
    SolverError
        As soon as an iterate is not finite.

    References
    ----------
    Puterman, M. L. (1994). *Markov Decision Processes*, §6.3.3.

    Examples
    --------
    >>> from mdpkit import worlds
    >>> sol = gauss_seidel(worlds.lab("stochastic"))
    >>> int(sol.policy[15]), sol.error_bound <= 1e-8
    (4, True)
    """
    method = "gauss_seidel"
    m, tol, max_iter = common_options(mdp, tol, max_iter, callback, method)
    V = start_values(m, V0)
    ip, ix, dt, r = csr(m)
    g, A = m.gamma, m.n_actions
    pol = np.empty(m.n_states, dtype=np.int64)
    W = np.empty_like(V)
    K = kernels(m.n_states)
    loops = np.empty(r.shape[0])
    K.self_loops(ip, ix, A, dt, loops)
    run = ThreadChooser(m.n_states)
    start = time.perf_counter()
    st = _GaussSeidelState(V)

    def sweep(k: int) -> Step:
        done = False
        if st.check or k == max_iter:
            dmin, dmax, lo, hi, st.bound = certified_sweep(
                (ip, ix, dt, r), g, A, st.V, W, pol, method, k, run
            )
            if st.bound <= tol:
                st.V = bound_corrected(W, lo, hi)
                done = True
            st.next_check, st.gap, st.check = k + st.gap, 2 * st.gap, False
        else:
            dmin, dmax, bad = K.gauss_seidel_sweep(
                ip, ix, dt, r, g, st.V, A, pol, k % 2 == 0, loops
            )
            check_finite(bad, method, k)
            guess = error_bound(*macqueen_bounds(dmin, dmax, g))
            st.check = (guess <= tol and k >= st.next_check) or k % _CHECK_EVERY == 0
        return Step(max(abs(dmin), abs(dmax)), st.bound, done, readonly(st.V))

    out = solver_loop(
        sweep, method=method, tol=tol, max_iter=max_iter, callback=callback, start=start
    )
    return finish(m, st.V, out, rule="MacQueen bounds")


@dataclass
class _GaussSeidelState:
    """The iterate of :func:`gauss_seidel` and when its next certifying sweep comes."""

    V: FloatArray
    bound: float = np.inf
    gap: int = 1
    next_check: int = 0
    check: bool = False
