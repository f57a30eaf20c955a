"""The lab's four named grid worlds (LAB.md table) [``MDPLoad(name)``]."""

from __future__ import annotations

from mdpkit.errors import ValidationError
from mdpkit.model import MDP
from mdpkit.worlds.grid import grid

__all__ = ["lab", "LAB_WORLDS", "LAYOUTS"]

LAYOUTS: dict[str, tuple[str, ...]] = {
    "deterministic": ("....", "....", "....", "...G"),
    "stochastic": ("....", "....", "....", "...G"),
    "hard_obstacle": ("....", "..#.", "....", "...G"),
    "soft_obstacle": ("....", "..~.", "....", "...G"),
}
LAB_WORLDS: tuple[str, ...] = tuple(LAYOUTS)


def lab(name: str) -> MDP:
    """A lab world: ``'deterministic' | 'stochastic' | 'hard_obstacle' | 'soft_obstacle'``.

    All use ``gamma = 0.95`` and the goal reward ``r[goal, NoOp] = 1``; every world but
    ``deterministic`` uses the noise model 0.65 / 0.15 / 0.20.

    >>> lab("hard_obstacle").n_states
    15
    """
    if name not in LAYOUTS:
        raise ValidationError(f"unknown world {name!r}; valid worlds: {', '.join(LAB_WORLDS)}")
    if name == "deterministic":
        return grid(LAYOUTS[name], 1.0, 0.0, 0.0)
    return grid(LAYOUTS[name])
