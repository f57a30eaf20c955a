"""Trajectories with restarts: the exact sample stream the learners consume."""

from __future__ import annotations

from typing import Any

import numpy as np

from mdpkit._typing import FloatArray
from mdpkit.learning._driver import EPISODE_LENGTH, prepare, run_blocks
from mdpkit.learning._driver import behavior as check_behavior
from mdpkit.learning.behavior import UNIFORM
from mdpkit.learning.result import Transitions
from mdpkit.model import MDP

__all__ = ["sample_transitions"]


def sample_transitions(
    mdp: MDP,
    policy: Any = UNIFORM,
    *,
    n_steps: int,
    rng: np.random.Generator | int,
    episode_length: int | None = EPISODE_LENGTH,
    start: Any = None,
) -> Transitions:
    """Sample ``n_steps`` transitions of one walker that restarts every ``episode_length`` steps.

    The walker acts by ``policy`` (``"uniform"`` or an ``(S,)`` / ``(S, A)`` policy) and
    restarts from ``start`` (default uniform over states). With the same ``rng``,
    ``episode_length`` and ``start`` these are exactly the transitions that
    :func:`~mdpkit.learning.td0` and :func:`~mdpkit.learning.td_lambda` (``policy``
    given), or :func:`~mdpkit.learning.q_learning` and :func:`~mdpkit.learning.rtdp`
    (``behavior=policy``), learn from. Cost ``O(log k)`` per sample, compiled; memory
    ``O(n_steps)``.

    >>> from mdpkit import worlds
    >>> tr = sample_transitions(worlds.lab("stochastic"), n_steps=5, rng=0, episode_length=2)
    >>> tr.restart.tolist()
    [True, False, True, False, True]
    """
    run = prepare(
        mdp,
        "sample_transitions",
        n_steps=n_steps,
        episode_length=episode_length,
        start=start,
        checkpoints=1,
        discounted=False,
    )
    kern, n = run.kernels, run.n_steps
    mode, _, pol_cdf = check_behavior(mdp, policy)
    model, walker = run.arrays, run.walker(mode, 1.0, pol_cdf)
    xs = np.empty(n, dtype=np.int64)
    acts = np.empty(n, dtype=np.int64)
    ys = np.empty(n, dtype=np.int64)
    rews = np.empty(n)
    restarts = np.empty(n, dtype=np.bool_)

    def advance(u: FloatArray, t0: int) -> None:
        e = t0 + u.shape[0]
        out = (xs[t0:e], acts[t0:e], rews[t0:e], ys[t0:e], restarts[t0:e])
        kern.sample_block(model, (u, t0), walker, out)

    run_blocks(run, rng, advance, lambda k: None)
    return Transitions(x=xs, a=acts, reward=rews, y=ys, restart=restarts)
