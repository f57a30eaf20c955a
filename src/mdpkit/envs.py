"""A Gymnasium environment that samples an mdpkit model (optional dependency ``gymnasium``)."""

from __future__ import annotations

from typing import Any

import numpy as np

from mdpkit._validate import integer, probability_vector, require_mdp
from mdpkit.errors import ValidationError
from mdpkit.model import MDP

__all__ = ["MDPEnv"]

gymnasium: Any
try:
    import gymnasium
    from gymnasium import spaces
except ImportError:  # pragma: no cover - exercised only without gymnasium
    gymnasium = None


def _require_gymnasium() -> None:
    if gymnasium is None:
        raise ValidationError(
            "mdpkit.envs.MDPEnv needs gymnasium: install it with `pip install gymnasium`"
        )


def _states(value: Any) -> list[Any]:
    """``terminal_states`` (any iterable of state indices) as a list."""
    try:
        if isinstance(value, (str, bytes, dict)):
            raise TypeError
        return list(value)
    except TypeError:
        raise ValidationError(
            f"terminal_states must be a sequence of state indices, got {value!r:.60}"
        ) from None


_Base: Any = gymnasium.Env if gymnasium is not None else object


class MDPEnv(_Base):  # type: ignore[misc]  # gymnasium.Env, or object without it
    """Gymnasium view of an :class:`~mdpkit.MDP`: Discrete(S) observations, Discrete(A) actions.

    ``reset`` draws the start state from ``start`` (default uniform over all states);
    ``step(a)`` samples ``y ~ P[x, a, :]`` with :meth:`MDP.step` and returns
    ``(y, r[x, a], terminated, truncated, info)``. An episode terminates when it enters one of
    ``terminal_states`` (none by default: MDPs here are continuing) and is truncated after
    ``horizon`` steps. Randomness comes only from the seed given to ``reset``.
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        mdp: MDP,
        *,
        start: Any = None,
        horizon: int | None = None,
        terminal_states: Any = (),
    ) -> None:
        _require_gymnasium()
        require_mdp(mdp)
        S = mdp.n_states
        p0 = np.full(S, 1.0 / S) if start is None else probability_vector(start, "start", S)
        if horizon is not None:
            horizon = integer(horizon, "horizon")
        term = np.zeros(S, dtype=bool)
        for i, x in enumerate(_states(terminal_states)):
            term[integer(x, f"terminal_states[{i}]", minimum=0, maximum=S - 1)] = True
        self.mdp = mdp
        self.observation_space = spaces.Discrete(S)
        self.action_space = spaces.Discrete(mdp.n_actions)
        self._start = p0
        self._terminal = term
        self._horizon = horizon
        self._state = 0
        self._t = 0

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[int, dict[str, Any]]:
        """Start an episode: draw the start state (seeded by ``seed``); return ``(x, {})``."""
        super().reset(seed=seed)
        self._state = int(self.np_random.choice(self.mdp.n_states, p=self._start))
        self._t = 0
        return self._state, {}

    def step(self, action: Any) -> tuple[int, float, bool, bool, dict[str, Any]]:
        """Sample ``y ~ P[x, action, :]``; return ``(y, reward, terminated, truncated, {})``."""
        a = integer(action, "action", minimum=0, maximum=self.mdp.n_actions - 1)
        y, reward = self.mdp.step(self._state, a, self.np_random)
        self._state = y
        self._t += 1
        terminated = bool(self._terminal[y])
        truncated = self._horizon is not None and self._t >= self._horizon and not terminated
        return y, reward, terminated, truncated, {}
