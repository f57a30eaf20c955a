"""Model-based learning: real-time dynamic programming on an estimated model (eqs. 11-12).

Assignment 3.4.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.sparse as sp

from mdpkit._result import Progress
from mdpkit._typing import FloatArray
from mdpkit.learning._driver import (
    CHECKPOINTS,
    EPISODE_LENGTH,
    Model,
    estimate,
    initial,
    prepare,
    recorder,
    run_blocks,
)
from mdpkit.learning._driver import behavior as check_behavior
from mdpkit.learning._driver import reference as check_reference
from mdpkit.learning.behavior import UNIFORM, EpsilonGreedy
from mdpkit.learning.result import Estimate
from mdpkit.model import MDP

__all__ = ["rtdp"]


def rtdp(
    mdp: MDP,
    *,
    n_steps: int,
    rng: np.random.Generator | int,
    behavior: str | EpsilonGreedy | Any = UNIFORM,
    episode_length: int | None = EPISODE_LENGTH,
    start: Any = None,
    Q0: Any = None,
    reference: Any = None,
    checkpoints: Any = CHECKPOINTS,
    callback: Callable[[Progress], Any] | None = None,
) -> Estimate:
    r"""Estimate :math:`P`, :math:`r` and :math:`Q^*` from samples by RTDP (eqs. 11-12).

    After each sample :math:`(x_t, a_t, r_t, x_{t+1})`, with :math:`N` the visits to the
    pair so far (including this one):

    .. math::
        \hat P(x_t, a_t, \cdot) &\leftarrow (1 - 1/N)\,\hat P(x_t, a_t, \cdot)
            + (1/N)\, \delta_{x_{t+1}} \qquad (11) \\
        \hat r(x_t, a_t) &\leftarrow r_t \\
        Q(x_t, a_t) &\leftarrow \hat r(x_t, a_t)
            + \gamma \sum_y \hat P(x_t, a_t, y) \max_b Q(y, b) \qquad (12)

    Eq. 11 from any row-stochastic start is the empirical frequency
    :math:`\hat P = C(x, a, y) / N(x, a)` once the pair is visited, so the counts ``C``
    are stored instead, one per stored entry of ``mdp.P`` (the simulator reports which
    entry it sampled; only the observed counts enter the estimate). Rows are then
    stochastic up to one rounding per entry at every step; a pair never visited keeps
    the initial self-loop :math:`\hat P(x, a, x) = 1`. Cost ``O(k + A)`` per sample
    (``k`` successors of the pair), memory ``O(nnz(P) + S*A)`` — no ``S*A*S`` array.

    On the lab worlds, 2 million uniform samples give ``max |Q - Q*| < 0.06`` and a greedy
    policy optimal up to near-ties (gaps below 0.02); on ``deterministic`` the model, hence
    ``Q``, is exact.

    Parameters
    ----------
    mdp : MDP
        The simulator sampled (its ``P`` is never read by the estimate).
    n_steps, rng, behavior, episode_length, start, Q0, reference, checkpoints, callback
        As in :func:`~mdpkit.learning.q_learning`.

    Returns
    -------
    Estimate
        ``Q``, ``V = max_a Q``, greedy ``policy``, the estimated model ``P`` (CSR
        ``(S*A, S)``) and ``r``, ``visits``, and a history whose ``p_row_error`` records
        the largest row-sum deviation of :math:`\hat P` at each checkpoint.

    Examples
    --------
    >>> from mdpkit import MDP, worlds, policy_iteration
    >>> m = worlds.lab("deterministic")
    >>> est = rtdp(m, n_steps=200_000, rng=0)
    >>> bool(abs(est.Q - policy_iteration(m).Q).max() < 1e-6)
    True
    >>> learned = MDP(est.P, est.r, m.gamma)   # the estimated model is a valid MDP
    """
    run = prepare(
        mdp,
        "rtdp",
        n_steps=n_steps,
        episode_length=episode_length,
        start=start,
        checkpoints=checkpoints,
    )
    m, kern = run.model, run.kernels
    mode, eps, pol_cdf = check_behavior(mdp, behavior)
    Q = initial(Q0, (m.S, m.A), "Q0")
    ref = check_reference(reference, ((m.S, m.A), (m.S,)))
    V = Q.max(axis=1)
    counts = np.zeros(m.indices.shape[0])
    r_hat = np.zeros((m.S, m.A))
    model, counters, walker = run.arrays, run.counters, run.walker(mode, eps, pol_cdf)
    est = (V, counts, r_hat)

    def advance(u: FloatArray, t0: int) -> None:
        kern.rtdp_block(model, Q, est, counters, (u, t0), walker)

    err, snaps, record_q = recorder(Q, ref, run.points.size)
    row_err = np.empty(run.points.size)

    def record(k: int) -> None:
        record_q(k)
        row_err[k] = row_sum_error(estimated_P(m, counts, run.pair_visits))

    timing = run_blocks(run, rng, advance, record, callback=callback)
    P_hat = estimated_P(m, counts, run.pair_visits)
    return estimate(run, Q=Q, curve=(err, snaps, row_err), timing=timing, P=P_hat, r=r_hat)


def estimated_P(model: Model, counts: FloatArray, pair_visits: np.ndarray) -> sp.csr_array:
    r"""Return :math:`\hat P` as CSR ``(S*A, S)``: ``C / N`` on visited rows, else a self-loop."""
    S, A = model.S, model.A
    n_rows = S * A
    row_of = np.repeat(np.arange(n_rows), np.diff(model.indptr))
    seen = counts > 0
    rows = row_of[seen]
    data = counts[seen] / pair_visits[rows]
    cols = model.indices[seen]
    fresh = np.flatnonzero(pair_visits == 0)
    rows = np.concatenate((rows, fresh))
    cols = np.concatenate((cols, fresh // A))
    data = np.concatenate((data, np.ones(fresh.size)))
    P = sp.csr_array((data, (rows, cols)), shape=(n_rows, S))
    P.sort_indices()
    return P


def row_sum_error(P: sp.csr_array) -> float:
    """``max |row sum - 1|`` of a CSR matrix (rows with no entry count as sum 0)."""
    sums = np.asarray(P.sum(axis=1)).reshape(-1)
    return float(np.max(np.abs(sums - 1.0))) if sums.size else 0.0
