"""Model-based learning: real-time dynamic programming on an estimated model (eqs. 11-12).

Assignment 3.4.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.sparse as sp

from mdpkit._typing import FloatArray
from mdpkit.learning import _driver as D
from mdpkit.learning.behavior import UNIFORM, EpsilonGreedy
from mdpkit.learning.qlearning import q_estimate
from mdpkit.learning.result import Estimate
from mdpkit.model import MDP

__all__ = ["rtdp"]


def rtdp(
    mdp: MDP,
    *,
    n_steps: int,
    rng: np.random.Generator | int,
    behavior: str | EpsilonGreedy | Any = UNIFORM,
    episode_length: int | None = D.EPISODE_LENGTH,
    start: Any = None,
    Q0: Any = None,
    reference: Any = None,
    checkpoints: Any = D.CHECKPOINTS,
    callback: Callable[[int], None] | None = None,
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
    D.check_discounted(mdp, "rtdp")
    n = D.check_count(n_steps, "n_steps")
    model = D.Model(mdp)
    K = D.kernels()
    S, A = model.S, model.A
    mode, eps, pol_cdf = D.behavior(mdp, behavior)
    length = D.episode(episode_length)
    s_cdf = D.start_cdf(mdp, start)
    Q = D.initial(Q0, (S, A), "Q0")
    ref = D.reference(reference, ((S, A), (S,)))
    points = D.checkpoints(checkpoints, n)
    V = Q.max(axis=1)
    counts = np.zeros(model.indices.shape[0])
    r_hat = np.zeros((S, A))
    state_visits = np.zeros(S, dtype=np.int64)
    pair_visits = np.zeros(S * A, dtype=np.int64)
    cur = np.zeros(2, dtype=np.int64)
    g = float(mdp.gamma)

    def advance(u: FloatArray, t0: int) -> None:
        K.rtdp_block(model.indptr, model.indices, model.cdf, model.r, g, Q, V, counts, r_hat,
                     state_visits, pair_visits, u, cur, length, s_cdf, mode, eps, pol_cdf)

    err, snaps, record_q = D.recorder(Q, ref, points.size)
    row_err = np.empty(points.size)

    def record(k: int) -> None:
        record_q(k)
        row_err[k] = row_sum_error(estimated_P(model, counts, pair_visits))

    seconds = D.run_blocks(n, rng, points, advance, record, callback, method="rtdp")
    P_hat = estimated_P(model, counts, pair_visits)
    return q_estimate("rtdp", Q, pair_visits, points, err, snaps, row_err, P_hat, r_hat, n,
                      seconds)


def estimated_P(model: D.Model, counts: FloatArray, pair_visits: np.ndarray) -> sp.csr_array:
    """:math:`\\hat P` as CSR ``(S*A, S)``: ``C / N`` on visited rows, a self-loop elsewhere."""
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
