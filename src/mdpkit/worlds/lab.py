"""The lab's four named grid worlds (LAB.md table) [``MDPLoad(name)``]."""

from __future__ import annotations

from mdpkit._validate import choice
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

    All are 4 x 4 grids (:data:`LAYOUTS`) with five actions N, S, E, W, NoOp, ``gamma =
    0.95`` and the goal reward ``r[goal, NoOp] = 1``; every world but ``deterministic`` uses
    the noise model of assignment 1.2: the intended move with probability 0.65, no move
    with 0.15, a uniformly chosen free neighbour with 0.20. The hard obstacle is a wall (no
    state), the soft one a puddle of reward -1.

    Parameters
    ----------
    name : str
        One of :data:`LAB_WORLDS`.

    Returns
    -------
    MDP
        ``S = 16`` states (15 with the hard obstacle) and ``A = 5`` actions, with grid
        geometry for :mod:`mdpkit.plot`.

    Raises
    ------
    ValidationError
        If ``name`` is not one of :data:`LAB_WORLDS`.

    References
    ----------
    F. S. Melo, *RLSS09 Reinforcement Learning Lab Session* (Robot Learning Summer
    School 2009), assignment 1.1 (``MDPLoad(name)``).

    Examples
    --------
    >>> m = lab("hard_obstacle")
    >>> m.n_states, m.n_actions, m.gamma
    (15, 5, 0.95)
    """
    if isinstance(name, str) and name not in LAYOUTS:
        raise ValidationError(f"unknown world {name!r}; valid worlds: {', '.join(LAB_WORLDS)}")
    name = choice(name, "name", LAB_WORLDS)
    if name == "deterministic":
        return grid(LAYOUTS[name], 1.0, 0.0, 0.0)
    return grid(LAYOUTS[name])
