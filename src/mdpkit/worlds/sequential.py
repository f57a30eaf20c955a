"""Task augmentation: "visit goals g1 ... gk in this order, then stop" (assignment 1.3).

The augmented state ``(x, i)`` pairs a state ``x`` of the base world with the number ``i`` of
goals reached so far, ``0 <= i < k``; its index is ``i * S + x`` (LAB.md, "Sequential
tasks") [``MDPLoader(goals)``].
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import scipy.sparse as sp

from mdpkit._typing import FloatArray, IntArray
from mdpkit._validate import index, real, reward_array
from mdpkit.errors import ValidationError
from mdpkit.model import MDP, Grid

__all__ = ["sequential"]


def sequential(
    world: MDP,
    goals: Sequence[int],
    *,
    goal_reward: float = 1.0,
    cell_reward: Any = None,
    stop_action: int | None = None,
) -> MDP:
    r"""The MDP of the task "visit ``goals[0]``, ..., ``goals[k-1]`` in this order, then stop".

    State ``i * S + x`` is base state ``x`` after ``i`` goals have been reached (stage ``i``,
    heading for ``goals[i]``). Each base transition ``x -> y`` under action ``a`` is kept, and
    the stage advances, ``i -> i + 1``, exactly when ``i < k - 1`` and ``y == goals[i]``:

    .. math::
        P((x, i), a, (y, j)) = P(x, a, y) \, [\, j = i + \mathbb{1}(i < k-1,\ y = g_{i+1}) \,]

    Reaching a goal means a transition *into* it; staying in the goal cell counts, so a robot
    standing on ``goals[i]`` in stage ``i`` moves on at its next step whatever it does if the
    action keeps it there. Repeated goals therefore mean what the words say: ``[9, 15, 9]``
    is "visit 9, then 15, then come back to 9 and stop", and consecutive equal goals such as
    ``[9, 9, 15]`` ask for one extra step spent in 9 (arriving counts as the first visit, the
    next transition that stays there as the second; in ``[9, 9]`` that second visit is the
    rewarded stop itself). The last stage never changes.

    Rewards: ``goal_reward`` for ``stop_action`` in ``(goals[-1], k - 1)``, plus the cell
    reward of the base world in every stage. The base world's own goal reward is not kept.

    Cost: time and memory ``O(k * nnz(P) + k * S * A)``; no dense array is formed.

    Parameters
    ----------
    world : MDP
        Any base model, e.g. a grid world from :func:`mdpkit.worlds.grid` or
        :func:`mdpkit.worlds.lab` (deterministic or noisy, with obstacles or puddles).
    goals : sequence of int
        State indices of the base world (0-based; the lab label minus one), at least one.
    goal_reward : float
        Reward of stopping at the last goal in the last stage.
    cell_reward : array_like (S,) or (S, A), optional
        Reward of each base state (and action) kept in every stage. Default: the rows of
        ``world.r`` at the puddle cells ``~`` of a grid world (the puddle penalty is a
        property of the cell), zero everywhere else and for a world without grid geometry.
    stop_action : int, optional
        The action that is rewarded at the last goal. Default: the action labelled ``NoOp``.

    Returns
    -------
    MDP
        ``k * S`` states, the base actions and discount; state labels ``"<label>|g<i+1>"``
        (e.g. ``"10|g1"``: cell 10, heading for the first goal); the geometry of a
        single-stage grid world is repeated over ``k`` stages titled ``"to goal <label>"``
        (any other world gets no geometry).

    Examples
    --------
    >>> from mdpkit import worlds
    >>> m = sequential(worlds.lab("deterministic"), [9, 15])
    >>> m.n_states, m.state_labels[0], m.state_labels[16], m.geometry.stage_titles
    (32, '1|g1', '1|g2', ('to goal 10', 'to goal 16'))
    """
    if not isinstance(world, MDP):
        raise ValidationError(f"world must be an mdpkit.MDP, got {type(world).__name__}")
    S = world.n_states
    g = _check_goals(goals, S)
    k = int(g.size)
    reward_value = real(goal_reward, "goal_reward")
    stop = _stop_action(world, stop_action)
    base_r = _cell_reward(world, cell_reward)

    P = _augmented_P(world.P, g, S)
    r = np.tile(base_r, (k, 1))
    r[(k - 1) * S + g[-1], stop] += reward_value
    labels = [f"{lab}|g{i + 1}" for i in range(k) for lab in world.state_labels]
    return MDP(
        P,
        r,
        world.gamma,
        state_labels=labels,
        action_labels=world.action_labels,
        geometry=_geometry(world, g),
    )


def _check_goals(goals: Any, S: int) -> IntArray:
    if isinstance(goals, (str, bytes)) or not isinstance(goals, (Sequence, np.ndarray)):
        raise ValidationError(
            f"goals must be a sequence of state indices, got {type(goals).__name__}"
        )
    if len(goals) == 0:
        raise ValidationError("goals is empty: give at least one goal state")
    out = np.empty(len(goals), dtype=np.int64)
    for n, x in enumerate(goals):
        out[n] = index(x, f"goals[{n}]", S)
    return out


def _stop_action(world: MDP, stop_action: int | None) -> int:
    A = world.n_actions
    if stop_action is None:
        if "NoOp" not in world.action_labels:
            raise ValidationError(
                f"world has no action labelled 'NoOp' (actions: {', '.join(world.action_labels)}); "
                "pass stop_action="
            )
        return world.action_labels.index("NoOp")
    return index(stop_action, "stop_action", A, what="action")


def _cell_reward(world: MDP, cell_reward: Any) -> FloatArray:
    S, A = world.n_states, world.n_actions
    if cell_reward is None:
        out = np.zeros((S, A))
        geo = world.geometry
        if geo is not None and geo.n_stages == 1:
            for row, col in geo.cells_of("~"):
                x = geo.state_at(row, col)
                if x is not None:
                    out[x] = world.r[x]
        return out
    return reward_array(cell_reward, "cell_reward", S, A)


def _augmented_P(P: sp.csr_array, goals: IntArray, S: int) -> sp.csr_array:
    """Stack ``k`` copies of the base CSR matrix, shifting each column into its next stage.

    Row ``i*S*A + (x*A + a)`` of the result is row ``x*A + a`` of ``P`` with column ``y`` moved
    to ``i*S + y``, or to ``(i+1)*S + y`` when ``y`` is the goal of stage ``i < k - 1``.
    One pass over ``nnz(P)`` entries per stage.
    """
    k = int(goals.size)
    nnz = P.nnz
    rows = P.shape[0]
    indices = np.empty(k * nnz, dtype=np.int64)
    for i in range(k):
        block = indices[i * nnz : (i + 1) * nnz]
        np.add(P.indices, i * S, out=block, casting="unsafe")
        if i < k - 1:
            block[P.indices == goals[i]] += S
    indptr = np.empty(k * rows + 1, dtype=np.int64)
    indptr[:-1] = (P.indptr[:-1][None, :] + nnz * np.arange(k, dtype=np.int64)[:, None]).ravel()
    indptr[-1] = k * nnz
    data = np.tile(P.data, k)
    return sp.csr_array((data, indices, indptr), shape=(k * rows, k * S))


def _geometry(world: MDP, goals: IntArray) -> Grid | None:
    geo = world.geometry
    if geo is None or geo.n_stages != 1:
        return None
    titles = tuple(f"to goal {world.state_labels[x]}" for x in goals)
    return geo.with_stages(int(goals.size), titles, tuple(int(x) for x in goals))
