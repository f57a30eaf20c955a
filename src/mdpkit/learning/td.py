"""Policy evaluation from samples: TD(0) (eq. 7) and TD(lambda) (eq. 10), assignments 3.1, 3.3."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from mdpkit._typing import FloatArray
from mdpkit.learning import _driver as D
from mdpkit.learning.result import Estimate, History
from mdpkit.learning.schedules import StepSize, rescaled_linear
from mdpkit.model import MDP

__all__ = ["td0", "td_lambda"]

_COUNTERS = ("global", "state")


def td0(
    mdp: MDP,
    policy: Any,
    *,
    n_steps: int,
    rng: np.random.Generator | int,
    step_size: StepSize | None = None,
    episode_length: int | None = D.EPISODE_LENGTH,
    start: Any = None,
    V0: Any = None,
    reference: Any = None,
    checkpoints: Any = D.CHECKPOINTS,
    callback: Callable[[int], None] | None = None,
) -> Estimate:
    r"""Estimate :math:`V^\pi` by TD(0) (eq. 7, Sutton 1988).

    .. math:: V(x_t) \leftarrow V(x_t) + \alpha_t \left(r_t + \gamma V(x_{t+1}) - V(x_t)\right)

    One walker follows ``policy``; every ``episode_length`` transitions it restarts from a
    state drawn from ``start`` (default: uniform over all states), so every state is
    sampled. Cost ``O(log k)`` per sample (``k`` successors per pair), memory
    ``O(S*A + nnz(P))``; the loop runs compiled (numba).

    With the defaults, 2 million samples give ``max |V - V^pi| < 0.1`` on the four lab
    worlds for the optimal and the uniform policy, ``< 0.25`` for an arbitrary one.

    Parameters
    ----------
    mdp : MDP
    policy : (S,) int or (S, A) float array
        The policy evaluated, deterministic or stochastic.
    n_steps : int
        Number of samples, one update each.
    rng : numpy.random.Generator or int
        All randomness: three uniforms per sample (restart state, action, next state)
        are drawn from it in blocks; the same seed gives the same result.
    step_size : StepSize, optional
        Default ``rescaled_linear(mdp.gamma, by="state")``: :math:`\alpha = 1 /
        (1 + (1-\gamma)(n-1))` with ``n`` the visits to :math:`x_t`. ``by`` may be
        ``"state"`` or ``"global"``.
    episode_length : int or None
        Transitions per episode (default 10); ``None`` follows one trajectory forever.
    start : (S,) array, optional
        Restart distribution (default uniform over all states).
    V0 : (S,) array, optional
        Initial estimate (default 0).
    reference : (S,) array, optional
        The exact :math:`V^\pi`; the history then records ``max |V - reference|``.
    checkpoints : int or 1-D int array
        How many log-spaced checkpoints (default 50), or the sample counts themselves.
    callback : callable, optional
        ``callback(n_done)`` after every block of at most 65 536 samples (progress bars).

    Returns
    -------
    Estimate
        ``V``, ``visits`` and ``history``; ``Q``, ``policy``, ``P``, ``r`` are ``None``.

    Examples
    --------
    >>> from mdpkit import worlds, policy_iteration
    >>> m = worlds.lab("stochastic")
    >>> sol = policy_iteration(m)
    >>> est = td0(m, sol.policy, n_steps=1_000_000, rng=0)
    >>> bool(abs(est.V - sol.V).max() < 0.1)
    True
    """
    return _td(mdp, policy, None, n_steps, rng, step_size, 0.0, episode_length, start, V0,
               reference, checkpoints, callback)


def td_lambda(
    mdp: MDP,
    policy: Any,
    *,
    lam: float,
    n_steps: int,
    rng: np.random.Generator | int,
    step_size: StepSize | None = None,
    trace_tol: float = 1e-12,
    episode_length: int | None = D.EPISODE_LENGTH,
    start: Any = None,
    V0: Any = None,
    reference: Any = None,
    checkpoints: Any = D.CHECKPOINTS,
    callback: Callable[[int], None] | None = None,
) -> Estimate:
    r"""Estimate :math:`V^\pi` by TD(:math:`\lambda`) with accumulating traces (eq. 10).

    .. math::
        z(x) &\leftarrow \gamma\lambda\, z(x) + \delta_x(x_t) \\
        V(x) &\leftarrow V(x) + \alpha_x\, z(x)\,\bigl(r_t + \gamma V(x_{t+1}) - V(x_t)\bigr)
        \quad \text{for every } x

    (the trace includes the current state, Sutton & Barto 1998, §7.3). With
    ``by="state"`` each state uses its own step :math:`\alpha_x = \alpha(N(x))`. Traces
    are cleared at each restart. A trace that falls to ``trace_tol`` or below is set to 0,
    so a sample costs ``O(number of states with a live trace)``, at most
    ``O(min(S, log(trace_tol) / log(gamma * lam)))``; ``trace_tol=0`` keeps every trace
    until it underflows. With ``lam=0`` the result equals :func:`td0` on the same seed, bit
    for bit. With ``lam=0.8`` and 2 million samples, ``max |V - V^pi| < 0.15`` on the lab
    worlds (optimal or uniform policy), ``< 0.35`` for an arbitrary one.

    Parameters
    ----------
    lam : float
        :math:`\lambda \in [0, 1]`.
    trace_tol : float
        Traces at or below this are dropped (default ``1e-12``).

    Other parameters and the result are those of :func:`td0`.

    Examples
    --------
    >>> from mdpkit import worlds, policy_iteration
    >>> m = worlds.lab("soft_obstacle")
    >>> sol = policy_iteration(m)
    >>> est = td_lambda(m, sol.policy, lam=0.8, n_steps=500_000, rng=1)
    >>> bool(abs(est.V - sol.V).max() < 0.1)
    True
    """
    lam_v = D.check_real(lam, "lam", 0.0, 1.0)
    tol = D.check_real(trace_tol, "trace_tol", 0.0, 1.0)
    return _td(mdp, policy, lam_v, n_steps, rng, step_size, tol, episode_length, start, V0,
               reference, checkpoints, callback)


def _td(mdp, policy, lam, n_steps, rng, step_size, trace_tol, episode_length, start, V0,
        reference, checkpoints, callback) -> Estimate:
    name = "td0" if lam is None else "td_lambda"
    D.check_discounted(mdp, name)
    n = D.check_count(n_steps, "n_steps")
    model = D.Model(mdp)
    K = D.kernels()
    S, A = model.S, model.A
    pol_cdf = D.policy_cdf(mdp, policy)
    by, sched = D.step_size(step_size, rescaled_linear(mdp.gamma, by="state"), _COUNTERS)
    length = D.episode(episode_length)
    s_cdf = D.start_cdf(mdp, start)
    V = D.initial(V0, (S,), "V0")
    ref = D.reference(reference, ((S,),))
    points = D.checkpoints(checkpoints, n)
    state_visits = np.zeros(S, dtype=np.int64)
    pair_visits = np.zeros(S * A, dtype=np.int64)
    cur = np.zeros(2, dtype=np.int64)
    dummy = np.zeros((1, A))
    g = float(mdp.gamma)
    args = (sched.scale, sched.omega, sched.offset)
    if lam is None:
        def advance(u: FloatArray, t0: int) -> None:
            K.td0_block(model.indptr, model.indices, model.cdf, model.r, g, V, state_visits,
                        pair_visits, u, t0, cur, length, s_cdf, pol_cdf, dummy, by, *args)
    else:
        Z = np.zeros(S)
        active = np.zeros(S, dtype=np.int64)
        in_active = np.zeros(S, dtype=np.bool_)
        n_active = np.zeros(1, dtype=np.int64)
        alpha_state = np.zeros(S)

        def advance(u: FloatArray, t0: int) -> None:
            K.td_lambda_block(model.indptr, model.indices, model.cdf, model.r, g, lam,
                              trace_tol, V, Z, active, in_active, n_active, state_visits,
                              pair_visits, alpha_state, u, t0, cur, length, s_cdf, pol_cdf,
                              dummy, by, *args)

    err, snaps, record = D.recorder(V, ref, points.size)
    seconds = D.run_blocks(n, rng, points, advance, record, callback, method=name)
    visits = pair_visits.reshape(S, A)
    history = History(steps=points, error=err, estimates=snaps)
    D.readonly(V, visits, points, err, snaps)
    return Estimate(algorithm=name, V=V, Q=None, policy=None, P=None, r=None, visits=visits,
                    history=history, n_steps=n, seconds=seconds)
