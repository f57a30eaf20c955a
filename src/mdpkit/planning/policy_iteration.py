"""Policy iteration (assignment 2.3) and modified policy iteration."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from mdpkit._result import Progress
from mdpkit._typing import FloatArray, IntArray
from mdpkit._validate import as_policy, choice, integer, nonnegative
from mdpkit.errors import ValidationError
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
from mdpkit.planning.evaluation import evaluate_deterministic
from mdpkit.planning.kernels import greedy, q_values, row_max
from mdpkit.planning.result import Solution
from mdpkit.planning.stopping import bound_corrected, evaluation_done

__all__ = ["modified_policy_iteration", "policy_iteration"]

#: Certifying sweeps allowed after the policy is stable (each one shrinks the bound).
_POLISH_SWEEPS = 200


#: Span contraction per evaluation sweep above which ``evaluation="auto"`` switches to
#: Gauss-Seidel sweeps (measured: about 0.5 on random sparse models, 0.99 on grids).
SLOW_MIXING = 0.9


def mixes_slowly(spans: list[float]) -> bool:
    r"""Whether Jacobi evaluation spans contract slower than :data:`SLOW_MIXING` per sweep.

    The rate is :math:`(s_n / s_1)^{1/(n-1)}` over the ``n >= 5`` spans of one block.
    """
    if len(spans) < 5 or spans[0] <= 0.0:
        return False
    return bool((spans[-1] / spans[0]) ** (1.0 / (len(spans) - 1)) > SLOW_MIXING)


def _start_policy(mdp: MDP, policy0: Any) -> IntArray:
    """``policy0`` checked deterministic, or the policy greedy in the immediate reward."""
    if policy0 is None:
        return greedy(np.asarray(mdp.r), 0.0)
    given = as_policy(mdp, policy0, "policy0")
    if given.ndim != 1:
        raise ValidationError(f"policy0 must be deterministic, shape (S,) = ({mdp.n_states},)")
    return given.astype(np.int64)


@threaded
def policy_iteration(
    mdp: MDP,
    *,
    policy0: Any = None,
    tol: float = 1e-8,
    max_iter: int = 10_000,
    callback: Callable[[Progress], Any] | None = None,
) -> Solution:
    r"""Optimal values and policy by policy iteration (Howard; Puterman 1994, §6.4).

    Repeats: evaluate :math:`v_\pi = (I - \gamma P_\pi)^{-1} r_\pi`, then improve
    :math:`\pi(x) \leftarrow \arg\max_a Q_{v_\pi}(x, a)`, keeping the current action unless
    another beats it by more than ``tol`` (this prevents cycling between tied actions).
    Evaluation is a sparse LU solve up to ``LU_MAX_STATES`` states (it returns within about
    a second there) and a Gauss-Seidel-preconditioned BiCGSTAB solve above, warm-started from the
    previous values. Once the policy is stable the result is certified from one Bellman
    sweep: the Bellman-residual bound :math:`\|TV - V\|_\infty / (1-\gamma)` on the exact
    ``V``, or, if that exceeds ``tol``, the MacQueen bounds of further sweeps.
    Cost per step: one sparse solve plus ``O(nnz(P) + S*A)``.

    Parameters
    ----------
    mdp : MDP
        A discounted model (``gamma < 1``).
    policy0 : (S,) int array, optional
        Starting policy (default: greedy in the immediate reward ``r``).
    tol : float
        Improvement threshold, tie tolerance and bound on ``max |V - V*|`` (> 0).
    max_iter : int
        At most this many improvement steps (>= 1).
    callback : callable, optional
        ``callback(info)`` with a :class:`~mdpkit.Progress` after each evaluation
        (``info.value`` is :math:`v_\pi`, ``info.policy`` is :math:`\pi`, ``info.residual``
        the Bellman residual :math:`\|T v_\pi - v_\pi\|_\infty` and ``info.error_bound``
        that divided by :math:`1 - \gamma`); ``True`` stops.

    Returns
    -------
    Solution
        ``method="policy_iteration"``; ``policy`` is greedy in the final ``Q``, ties
        within ``2 * tol`` broken toward the lowest action index.

    Raises
    ------
    ValidationError
        On a bad argument (naming it), or ``gamma = 1``.
    SolverError
        If an evaluation is not finite.

    References
    ----------
    Puterman, M. L. (1994). *Markov Decision Processes*, §6.4.

    Examples
    --------
    >>> from mdpkit import worlds
    >>> sol = policy_iteration(worlds.lab("stochastic"))
    >>> int(sol.policy[15]), sol.iterations < 10, sol.error_bound <= 1e-8
    (4, True, True)
    """
    method = "policy_iteration"
    m, tol, max_iter = common_options(mdp, tol, max_iter, callback, method)
    S = m.n_states
    st = _PolicyState(_start_policy(m, policy0), np.zeros(S), np.empty((S, m.n_actions)))
    start = time.perf_counter()

    def step(k: int) -> Step:
        if k > 1:  # improve: switch where another action beats the current one by > tol
            st.pol = np.where(st.better, greedy(st.Q, 0.0), st.pol)
        st.V, n_mv = evaluate_deterministic(m, st.pol, V0=None if k == 1 else st.V, tol=tol)
        st.sweeps += n_mv
        check_finite(int(np.count_nonzero(~np.isfinite(st.V))), method, k)
        st.Q = q_values(m, st.V)
        st.best = row_max(st.Q)
        st.better = st.best > st.Q[np.arange(S), st.pol] + tol
        residual = float(np.max(np.abs(st.best - st.V)))
        return Step(
            residual,
            residual / (1.0 - m.gamma),
            not st.better.any(),
            readonly(st.V),
            readonly(st.pol),
        )

    out = solver_loop(
        step, method=method, tol=tol, max_iter=max_iter, callback=callback, start=start
    )
    V, sweeps = st.V, st.sweeps
    bound = float(np.max(np.abs(st.best - V))) / (1.0 - m.gamma)
    out = replace(out, error_bound=bound)
    if out.converged and bound > tol:
        V, _, polish = span_loop(
            m,
            V.copy(),
            tol=tol,
            max_iter=_POLISH_SWEEPS,
            method=method,
            callback=None,
            start=start,
        )
        sweeps += polish.iterations
        status = "converged" if polish.converged else "polish"
        out = replace(out, error_bound=polish.error_bound, status=status, max_iter=_POLISH_SWEEPS)
    return finish(m, V, out, rule="stable policy", sweeps=sweeps)


@dataclass
class _PolicyState:
    """The policy, its values and its ``Q`` as :func:`policy_iteration` goes."""

    pol: IntArray
    V: FloatArray
    Q: FloatArray
    best: FloatArray = field(default_factory=lambda: np.empty(0))
    better: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=bool))
    sweeps: int = 0


@threaded
def modified_policy_iteration(
    mdp: MDP,
    *,
    n_eval: int = 50,
    eval_ratio: float = 0.1,
    evaluation: str = "auto",
    tol: float = 1e-8,
    max_iter: int = 100_000,
    V0: Any = None,
    callback: Callable[[Progress], Any] | None = None,
) -> Solution:
    r"""Solve by modified (optimistic) policy iteration (Puterman & Shin 1978; §6.5).

    Each step is one Bellman sweep :math:`V \leftarrow T V` (which also gives the greedy
    policy :math:`\pi` and the MacQueen bounds of :mod:`mdpkit.planning.stopping`),
    followed by up to ``n_eval`` evaluation sweeps toward :math:`V^\pi`. With
    ``evaluation="jacobi"`` they are :math:`V \leftarrow r_\pi + \gamma P_\pi V` (parallel
    over states); with ``"gauss_seidel"`` they update in place, alternating the state
    order, and solve each state's self-loop, :math:`V(x) \leftarrow (r_\pi(x) + \gamma
    \sum_{y \ne x} P_\pi(x, y) V(y)) / (1 - \gamma P_\pi(x, x))` (in
    :data:`~mdpkit.planning._numba.GS_BLOCKS` blocks, one per thread). Each evaluation block
    first gathers the policy's rows into a compact ``(S, S)`` matrix, so its sweeps stream
    through ``nnz(P) / A`` contiguous entries. Jacobi sweeps keep
    the error of a fast-mixing chain nearly constant, which the MacQueen bounds remove;
    Gauss-Seidel sweeps converge in far fewer sweeps where mixing is slow (grids). With
    ``"auto"`` (default) the run starts with Jacobi sweeps and switches to Gauss-Seidel
    for good once an evaluation block shows a span contraction slower than
    ``SLOW_MIXING = 0.9`` per sweep.
    The evaluation stops early by :func:`~mdpkit.planning.stopping.evaluation_done`: once
    the span of an evaluation sweep's change falls to ``eval_ratio`` times the span of the
    Bellman sweep's change, or certifies ``tol`` on its own. The run stops when the bounds
    of an improvement sweep certify ``tol`` and returns the bound-corrected values. An
    evaluation sweep reads only the chosen action's row, so it costs ``O(nnz(P) / A)``:
    about ``A`` times cheaper than a Bellman sweep, which pays where value iteration mixes
    slowly (large ``gamma``, local structure); the adaptive stop keeps it from evaluating
    a policy that the next sweep will change anyway where mixing is fast.

    Parameters
    ----------
    mdp : MDP
        A discounted model (``gamma < 1``).
    n_eval : int
        At most this many evaluation sweeps per improvement (>= 0; 0 is value iteration).
    eval_ratio : float
        Adaptive stop of the evaluation sweeps (>= 0; 0 runs all ``n_eval`` of them unless
        they certify ``tol``).
    evaluation : {'auto', 'jacobi', 'gauss_seidel'}
        The evaluation sweep (``'jacobi'`` is Puterman's textbook MPI, and what
        :func:`mdpkit.distributed.modified_policy_iteration` runs).
    tol : float
        Certified bound on ``max |V - V*|`` (> 0).
    max_iter : int
        At most this many improvement steps (>= 1).
    V0 : (S,) array, optional
        Starting values (default 0).
    callback : callable, optional
        ``callback(info)`` with a :class:`~mdpkit.Progress` after each improvement sweep;
        ``True`` stops.

    Returns
    -------
    Solution
        ``method="modified_policy_iteration"``; ``sweeps`` counts both kinds of sweep.

    Raises
    ------
    ValidationError
        On a bad argument, or ``gamma = 1``.
    SolverError
        As soon as an iterate is not finite.

    References
    ----------
    Puterman, M. L. and Shin, M. C. (1978). Modified policy iteration algorithms for
    discounted Markov decision problems. *Management Science* 24(11).

    Examples
    --------
    >>> from mdpkit import worlds
    >>> sol = modified_policy_iteration(worlds.lab("stochastic"))
    >>> int(sol.policy[15]), sol.error_bound <= 1e-8
    (4, True)
    """
    method = "modified_policy_iteration"
    m, tol, max_iter = common_options(mdp, tol, max_iter, callback, method)
    n_eval = integer(n_eval, "n_eval", minimum=0)
    eval_ratio = nonnegative(eval_ratio, "eval_ratio")
    evaluation = choice(evaluation, "evaluation", ("auto", "jacobi", "gauss_seidel"))
    V = start_values(m, V0)
    ip, ix, dt, r = csr(m)
    g, A, S = m.gamma, m.n_actions, m.n_states
    run = ThreadChooser(S)
    K = kernels(S)
    rows = np.zeros(S, dtype=np.int64)  # row x of the compact P_pi is its policy row
    in_place = evaluation == "gauss_seidel"
    st = _MPIState(
        V=V,
        W=np.empty_like(V),
        pol=np.empty(S, dtype=np.int64),
        in_place=in_place,
        compact=K.policy_buffers(ip, ix, A, in_place) if n_eval else None,  # the policy's rows
        X=np.empty(2 * S if evaluation != "jacobi" and n_eval else 0),  # V and its old copy
    )

    def evaluate() -> None:
        """Up to ``n_eval`` sweeps toward the values of the current greedy policy."""
        spans = []
        if n_eval:
            assert st.compact is not None
            run(K.policy_rows, ip, ix, dt, r, A, st.pol, st.in_place, g, st.compact)
            pp, px, pd, pr, pl = st.compact
            if st.in_place:
                st.X[:S] = st.V
        for j in range(n_eval):
            if st.in_place:
                emin, emax, bad = run(
                    K.block_gauss_seidel_sweep, pp, px, pd, pr, g, st.X, pl, j % 2 == 1
                )
            else:
                emin, emax, bad = run(K.policy_sweep_stats, pp, px, pd, pr, g, st.V, 1, rows, st.W)
                st.V, st.W = st.W, st.V
            st.sweeps += 1
            check_finite(bad, method, st.k)
            spans.append(emax - emin)
            if evaluation_done(emax - emin, st.dmax - st.dmin, g, tol, eval_ratio):
                break
        if st.in_place and n_eval:
            st.V[:] = st.X[:S]
        if evaluation == "auto" and not st.in_place and mixes_slowly(spans):
            st.in_place = True
            st.compact = K.policy_buffers(ip, ix, A, True)

    def step(k: int) -> Step:
        if k > 1:
            evaluate()
        st.k = k
        st.sweeps += 1
        st.dmin, st.dmax, st.lo, st.hi, bound = certified_sweep(
            (ip, ix, dt, r), g, A, st.V, st.W, st.pol, method, k, run
        )
        st.V, st.W = st.W, st.V
        residual = max(abs(st.dmin), abs(st.dmax))
        return Step(residual, bound, bound <= tol, readonly(st.V), readonly(st.pol))

    start = time.perf_counter()
    out = solver_loop(
        step, method=method, tol=tol, max_iter=max_iter, callback=callback, start=start
    )
    V = bound_corrected(st.V, st.lo, st.hi)
    return finish(m, V, out, rule="MacQueen bounds", sweeps=st.sweeps)


@dataclass
class _MPIState:
    """The iterate, the greedy policy and the evaluation buffers of modified PI."""

    V: FloatArray
    W: FloatArray
    pol: IntArray
    in_place: bool
    compact: Any
    X: FloatArray
    k: int = 0
    sweeps: int = 0
    dmin: float = 0.0
    dmax: float = 0.0
    lo: float = 0.0
    hi: float = 0.0
