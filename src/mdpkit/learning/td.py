"""Policy evaluation from samples: TD(0) (eq. 7) and TD(lambda) (eq. 10), assignments 3.1, 3.3."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from mdpkit._result import Progress
from mdpkit._typing import FloatArray
from mdpkit._validate import probability
from mdpkit.learning._driver import (
    CHECKPOINTS,
    EPISODE_LENGTH,
    estimate,
    initial,
    policy_cdf,
    prepare,
    recorder,
    run_blocks,
)
from mdpkit.learning._driver import reference as check_reference
from mdpkit.learning._driver import step_size as check_step_size
from mdpkit.learning.result import Estimate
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
    episode_length: int | None = EPISODE_LENGTH,
    start: Any = None,
    V0: Any = None,
    reference: Any = None,
    checkpoints: Any = CHECKPOINTS,
    callback: Callable[[Progress], Any] | None = None,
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
        How many log-spaced checkpoints (default 50, else at most ``n_steps``), or the
        sample counts themselves.
    callback : callable, optional
        ``callback(info)`` with a :class:`mdpkit.Progress` (``info.iteration`` samples done
        of ``info.total``) after every block of at most 65 536 samples; returning ``True``
        stops the run (``converged=False``).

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
    return _td(
        mdp,
        policy,
        lam=None,
        trace_tol=0.0,
        n_steps=n_steps,
        rng=rng,
        step_size=step_size,
        episode_length=episode_length,
        start=start,
        V0=V0,
        reference=reference,
        checkpoints=checkpoints,
        callback=callback,
    )


def td_lambda(
    mdp: MDP,
    policy: Any,
    *,
    lam: float,
    n_steps: int,
    rng: np.random.Generator | int,
    step_size: StepSize | None = None,
    trace_tol: float = 1e-12,
    episode_length: int | None = EPISODE_LENGTH,
    start: Any = None,
    V0: Any = None,
    reference: Any = None,
    checkpoints: Any = CHECKPOINTS,
    callback: Callable[[Progress], Any] | None = None,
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
    lam_v = probability(lam, "lam")
    tol = probability(trace_tol, "trace_tol")
    return _td(
        mdp,
        policy,
        lam=lam_v,
        trace_tol=tol,
        n_steps=n_steps,
        rng=rng,
        step_size=step_size,
        episode_length=episode_length,
        start=start,
        V0=V0,
        reference=reference,
        checkpoints=checkpoints,
        callback=callback,
    )


def _td(
    mdp: MDP,
    policy: Any,
    *,
    lam: float | None,
    trace_tol: float,
    n_steps: Any,
    rng: Any,
    step_size: StepSize | None,
    episode_length: Any,
    start: Any,
    V0: Any,
    reference: Any,
    checkpoints: Any,
    callback: Callable[[Progress], Any] | None,
) -> Estimate:
    """TD(0) (``lam=None``) or TD(lambda): the shared set-up, the compiled loop, the result."""
    run = prepare(
        mdp,
        "td0" if lam is None else "td_lambda",
        n_steps=n_steps,
        episode_length=episode_length,
        start=start,
        checkpoints=checkpoints,
    )
    kern = run.kernels
    S = run.model.S
    pol_cdf = policy_cdf(mdp, policy)
    by, sched = check_step_size(step_size, rescaled_linear(mdp.gamma, by="state"), _COUNTERS)
    V = initial(V0, (S,), "V0")
    ref = check_reference(reference, ((S,),))
    model, counters = run.arrays, run.counters
    walker = run.walker(1, 1.0, pol_cdf)
    step = (by, sched.scale, sched.omega, sched.offset)
    if lam is None:

        def advance(u: FloatArray, t0: int) -> None:
            kern.td0_block(model, V, counters, (u, t0), walker, step)
    else:
        trace = (
            lam,
            trace_tol,
            np.zeros(S),
            np.zeros(S, dtype=np.int64),
            np.zeros(S, dtype=np.bool_),
            np.zeros(1, dtype=np.int64),
            np.zeros(S),
        )

        def advance(u: FloatArray, t0: int) -> None:
            kern.td_lambda_block(model, V, trace, counters, (u, t0), walker, step)

    err, snaps, record = recorder(V, ref, run.points.size)
    timing = run_blocks(run, rng, advance, record, callback=callback)
    return estimate(run, V=V, curve=(err, snaps, None), timing=timing)
