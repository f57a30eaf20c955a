"""Q-learning (eq. 8), assignment 3.2."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from mdpkit._typing import FloatArray
from mdpkit.learning import _driver as D
from mdpkit.learning.behavior import UNIFORM, EpsilonGreedy
from mdpkit.learning.result import Estimate, History
from mdpkit.learning.schedules import COUNTERS, StepSize, rescaled_linear
from mdpkit.model import MDP
from mdpkit.planning.kernels import greedy

__all__ = ["q_learning"]


def q_learning(
    mdp: MDP,
    *,
    n_steps: int,
    rng: np.random.Generator | int,
    behavior: str | EpsilonGreedy | Any = UNIFORM,
    step_size: StepSize | None = None,
    episode_length: int | None = D.EPISODE_LENGTH,
    start: Any = None,
    Q0: Any = None,
    reference: Any = None,
    checkpoints: Any = D.CHECKPOINTS,
    callback: Callable[[int], None] | None = None,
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
        How many log-spaced checkpoints (default 50), or the sample counts themselves.
    callback : callable, optional
        ``callback(n_done)`` after every block of at most 65 536 samples.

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
    D.check_discounted(mdp, "q_learning")
    n = D.check_count(n_steps, "n_steps")
    model = D.Model(mdp)
    K = D.kernels()
    S, A = model.S, model.A
    mode, eps, pol_cdf = D.behavior(mdp, behavior)
    by, sched = D.step_size(step_size, rescaled_linear(mdp.gamma, by="pair"), COUNTERS)
    length = D.episode(episode_length)
    s_cdf = D.start_cdf(mdp, start)
    Q = D.initial(Q0, (S, A), "Q0")
    ref = D.reference(reference, ((S, A), (S,)))
    points = D.checkpoints(checkpoints, n)
    state_visits = np.zeros(S, dtype=np.int64)
    pair_visits = np.zeros(S * A, dtype=np.int64)
    cur = np.zeros(2, dtype=np.int64)
    g = float(mdp.gamma)

    def advance(u: FloatArray, t0: int) -> None:
        K.q_block(model.indptr, model.indices, model.cdf, model.r, g, Q, state_visits,
                  pair_visits, u, t0, cur, length, s_cdf, mode, eps, pol_cdf, by,
                  sched.scale, sched.omega, sched.offset)

    err, snaps, record = D.recorder(Q, ref, points.size)
    seconds = D.run_blocks(n, rng, points, advance, record, callback, method="q_learning")
    return q_estimate("q_learning", Q, pair_visits, points, err, snaps, None, None, None, n,
                      seconds)


def q_estimate(algorithm, Q, pair_visits, points, err, snaps, p_row_error, P, r_hat, n,
               seconds) -> Estimate:
    S, A = Q.shape
    visits = pair_visits.reshape(S, A)
    V = Q.max(axis=1)
    policy = greedy(Q)
    history = History(steps=points, error=err, estimates=snaps, p_row_error=p_row_error)
    D.readonly(Q, V, policy, visits, points, err, snaps, p_row_error, r_hat)
    return Estimate(algorithm=algorithm, V=V, Q=Q, policy=policy, P=P, r=r_hat, visits=visits,
                    history=history, n_steps=n, seconds=seconds)
