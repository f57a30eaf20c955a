"""Q-learning (eq. 8), assignment 3.2."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from mdpkit._result import Progress
from mdpkit._typing import FloatArray
from mdpkit.learning._driver import (
    CHECKPOINTS,
    EPISODE_LENGTH,
    estimate,
    initial,
    prepare,
    recorder,
    run_blocks,
)
from mdpkit.learning._driver import behavior as check_behavior
from mdpkit.learning._driver import reference as check_reference
from mdpkit.learning._driver import step_size as check_step_size
from mdpkit.learning.behavior import UNIFORM, EpsilonGreedy
from mdpkit.learning.result import Estimate
from mdpkit.learning.schedules import COUNTERS, StepSize, rescaled_linear
from mdpkit.model import MDP

__all__ = ["q_learning"]


def q_learning(
    mdp: MDP,
    *,
    n_steps: int,
    rng: np.random.Generator | int,
    behavior: str | EpsilonGreedy | Any = UNIFORM,
    step_size: StepSize | None = None,
    episode_length: int | None = EPISODE_LENGTH,
    start: Any = None,
    Q0: Any = None,
    reference: Any = None,
    checkpoints: Any = CHECKPOINTS,
    callback: Callable[[Progress], Any] | None = None,
) -> Estimate:
    r"""Estimate :math:`Q^*` by Q-learning (eq. 8, Watkins 1989).

    .. math:: Q(x_t, a_t) \leftarrow Q(x_t, a_t)
              + \alpha_t \left(r_t + \gamma \max_b Q(x_{t+1}, b) - Q(x_t, a_t)\right)

    One walker acts by ``behavior`` and restarts every ``episode_length`` transitions from
    ``start`` (default uniform), so with the default uniform behaviour every pair is
    sampled about ``n_steps / (S*A)`` times. Cost ``O(A + log k)`` per sample, memory
    ``O(S*A + nnz(P))``; the loop runs compiled (numba), several million updates per
    second on one core.

    With the defaults, 2 million samples give ``max |Q - Q*| < 0.12`` on the four lab worlds
    and a greedy policy optimal in every state whose suboptimal actions are more than 0.05
    worse (the tests check this; closer near-ties need more samples to resolve).

    Parameters
    ----------
    mdp : MDP
    n_steps : int
        Number of samples, one update each.
    rng : numpy.random.Generator or int
        All randomness (three uniforms per sample, drawn in blocks); same seed, same result.
    behavior : "uniform", EpsilonGreedy or (S,) / (S, A) policy array
        How actions are chosen: uniformly (default), epsilon-greedy in the current ``Q``, or
        by any fixed policy (it must try every action for ``Q`` to converge everywhere).
    step_size : StepSize, optional
        Default ``rescaled_linear(mdp.gamma, by="pair")``: :math:`\alpha = 1 /
        (1 + (1-\gamma)(n-1))` with ``n`` the visits to :math:`(x_t, a_t)`. Plain
        ``harmonic()`` (1/n) is far slower at :math:`\gamma = 0.95`.
    episode_length : int or None
        Transitions per episode (default 10); ``None`` follows one trajectory forever.
    start : (S,) array, optional
        Restart distribution (default uniform over all states).
    Q0 : (S, A) array, optional
        Initial estimate (default 0).
    reference : (S, A) or (S,) array, optional
        The exact :math:`Q^*` (or :math:`V^*`, compared with :math:`\max_a Q`); the history
        then records the max-norm error.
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
        ``Q``, ``V = max_a Q``, greedy ``policy``, ``visits``, ``history``.

    Examples
    --------
    >>> from mdpkit import worlds, policy_iteration
    >>> m = worlds.lab("deterministic")
    >>> est = q_learning(m, n_steps=1_000_000, rng=0)
    >>> bool(abs(est.Q - policy_iteration(m).Q).max() < 0.05)
    True
    """
    run = prepare(
        mdp,
        "q_learning",
        n_steps=n_steps,
        episode_length=episode_length,
        start=start,
        checkpoints=checkpoints,
    )
    m, kern = run.model, run.kernels
    mode, eps, pol_cdf = check_behavior(mdp, behavior)
    by, sched = check_step_size(step_size, rescaled_linear(mdp.gamma, by="pair"), COUNTERS)
    Q = initial(Q0, (m.S, m.A), "Q0")
    ref = check_reference(reference, ((m.S, m.A), (m.S,)))
    model, counters, walker = run.arrays, run.counters, run.walker(mode, eps, pol_cdf)
    step = (by, sched.scale, sched.omega, sched.offset)

    def advance(u: FloatArray, t0: int) -> None:
        kern.q_block(model, Q, counters, (u, t0), walker, step)

    err, snaps, record = recorder(Q, ref, run.points.size)
    timing = run_blocks(run, rng, advance, record, callback=callback)
    return estimate(run, Q=Q, curve=(err, snaps, None), timing=timing)
