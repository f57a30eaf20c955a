"""Import Gymnasium toy-text environments (``env.unwrapped.P``) as mdpkit models."""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp

from mdpkit._validate import fits_in_memory, real
from mdpkit.errors import ValidationError
from mdpkit.model import MDP

__all__ = ["from_gymnasium", "TERMINAL_LABEL"]

#: Label of the absorbing state that receives every terminating transition.
TERMINAL_LABEL = "terminal"


def _space_size(space: Any, name: str) -> int:
    n = getattr(space, "n", None)
    if not isinstance(n, (int, np.integer)) or n < 1:
        raise ValidationError(f"env.{name} must be a Discrete space, got {type(space).__name__}")
    return int(n)


def from_gymnasium(env: Any, gamma: float) -> MDP:
    r"""The MDP of a Gymnasium environment that publishes its model as ``env.unwrapped.P``.

    ``P[s][a]`` is a list of ``(probability, next_state, reward, terminated)`` tuples, as in
    FrozenLake, CliffWalking and Taxi. Rewards become expectations
    :math:`r(s, a) = \sum_k p_k\, \mathrm{reward}_k`. A terminating transition ends the episode
    whatever state it lands in, so it is sent to one extra absorbing, zero-reward state
    labelled ``"terminal"`` (index ``S``); it is added only when some transition terminates.
    Repeated ``(next_state, terminated)`` entries are summed. Cost ``O(total entries)``.

    Parameters
    ----------
    env : gymnasium.Env
        An environment (wrapped or not) with Discrete observation and action spaces.
    gamma : float
        Discount of the returned model.

    Returns
    -------
    MDP
        ``S`` states (``S + 1`` with the terminal state) and the env's actions.

    Raises
    ------
    ValidationError
        When the table is missing or malformed: a missing state or action, an entry that is
        not a 4-tuple, a next state that is not an integer in ``0..S-1`` (``1.5`` is refused,
        not truncated), a probability outside ``[0, 1]`` or a non-finite reward.
    """
    base = getattr(env, "unwrapped", env)
    table = getattr(base, "P", None)
    if not isinstance(table, dict):
        raise ValidationError(
            "env has no transition table env.unwrapped.P (a dict: P[s][a] -> "
            "[(probability, next_state, reward, terminated), ...])"
        )
    S = _space_size(base.observation_space, "observation_space")
    A = _space_size(base.action_space, "action_space")
    if len(table) < S:  # found before anything of size S is allocated
        missing = next(s for s in range(len(table) + 1) if s not in table)
        raise ValidationError(
            f"env.unwrapped.P has no entry for state {missing}: it has {len(table):_} entries "
            f"for the {S:_} states of env.observation_space"
        )
    fits_in_memory(16 * (S + 1) * A, f"the rewards and transitions of {S:_} states x {A} actions")
    rows: list[int] = []
    cols: list[int] = []
    probs: list[float] = []
    r = np.zeros((S + 1, A))
    terminal_used = False
    for s in range(S):
        if s not in table:
            raise ValidationError(f"env.unwrapped.P has no entry for state {s}")
        for a in range(A):
            outcomes = table[s].get(a) if isinstance(table[s], dict) else None
            if not outcomes:
                raise ValidationError(f"env.unwrapped.P[{s}][{a}] is missing or empty")
            for k, item in enumerate(outcomes):
                try:
                    p, y, rew, done = item
                except (TypeError, ValueError):
                    raise ValidationError(
                        f"env.unwrapped.P[{s}][{a}][{k}] is {item!r}, expected "
                        "(probability, next_state, reward, terminated)"
                    ) from None
                where = f"env.unwrapped.P[{s}][{a}][{k}]"
                if isinstance(y, (bool, np.bool_)) or not isinstance(y, (int, np.integer)):
                    raise ValidationError(
                        f"{where} has next state "
                        f"{y.item() if isinstance(y, np.generic) else y!r}, "
                        "expected an integer state index"
                    )
                p = real(p, f"{where} probability", low=0.0, high=1.0)
                rew = real(rew, f"{where} reward")
                y = int(y)
                if not 0 <= y < S:
                    raise ValidationError(
                        f"env.unwrapped.P[{s}][{a}][{k}] goes to state {y}, outside 0..{S - 1}"
                    )
                rows.append(s * A + a)
                cols.append(S if done else y)
                probs.append(p)
                r[s, a] += p * rew
                terminal_used |= bool(done)
    n = S + 1 if terminal_used else S
    if terminal_used:
        rows += [S * A + a for a in range(A)]
        cols += [S] * A
        probs += [1.0] * A
    P = sp.coo_array((probs, (rows, cols)), shape=(n * A, n)).tocsr()
    labels = [str(s) for s in range(S)] + ([TERMINAL_LABEL] if terminal_used else [])
    return MDP(P, r[:n], gamma, state_labels=labels)
