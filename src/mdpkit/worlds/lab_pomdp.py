"""The goal-sensor POMDP of assignment 1.4 [``POMDPLoad``] (LAB.md, "The goal-sensor POMDP")."""

from __future__ import annotations

import numpy as np

from mdpkit._validate import require_mdp
from mdpkit.errors import ValidationError
from mdpkit.model import MDP, POMDP
from mdpkit.worlds.lab import lab

__all__ = ["GOAL_SENSOR_OBSERVATIONS", "goal_sensor_pomdp", "lab_pomdp"]

#: Observation labels of the goal sensor, in index order.
GOAL_SENSOR_OBSERVATIONS: tuple[str, ...] = ("None", "Goal")


def goal_sensor_pomdp(mdp: MDP) -> POMDP:
    """A grid world seen through a goal sensor: ``Goal`` exactly in a goal cell, else ``None``.

    ``O[y, a, Goal] = 1`` if ``y`` is a goal cell (``G`` in the map), whatever the action
    ``a``; ``O[y, a, None] = 1`` otherwise. The start belief is uniform over the non-goal
    states (where the evaluation's episodes start).

    Parameters
    ----------
    mdp : MDP
        A single-stage grid world built by :func:`mdpkit.worlds.grid` (it must carry its
        map) with at least one goal cell and one other cell.

    Returns
    -------
    POMDP
        The model with ``O`` of shape ``(S, A, 2)`` and observation labels ``None, Goal``.

    Raises
    ------
    ValidationError
        If ``mdp`` is not an MDP over a single-stage grid, or its map has no goal cell or
        nothing but goal cells.

    Examples
    --------
    >>> from mdpkit import worlds
    >>> p = goal_sensor_pomdp(worlds.grid(["..G"]))
    >>> p.O[:, 0, 1].tolist(), p.start.tolist()
    ([0.0, 0.0, 1.0], [0.5, 0.5, 0.0])
    """
    mdp = require_mdp(mdp)
    geo = mdp.geometry
    if geo is None or geo.n_stages != 1:
        raise ValidationError(
            "goal_sensor_pomdp needs a single-stage grid world (mdp.geometry from worlds.grid)"
        )
    goals = [geo.state_at(i, j) for i, j in geo.cells_of("G")]
    goal = np.zeros(mdp.n_states, dtype=bool)
    goal[[g for g in goals if g is not None]] = True
    if not goal.any():
        raise ValidationError("the grid world has no goal cell 'G' for the goal sensor to see")
    if goal.all():
        raise ValidationError("every cell is a goal: no start state for the goal-sensor POMDP")
    O = np.zeros((mdp.n_states, mdp.n_actions, 2))
    O[~goal, :, 0] = 1.0
    O[goal, :, 1] = 1.0
    start = (~goal).astype(np.float64) / float((~goal).sum())
    return POMDP(mdp, O, start=start, observation_labels=GOAL_SENSOR_OBSERVATIONS)


def lab_pomdp(name: str = "stochastic") -> POMDP:
    """The handout's goal-sensor POMDP on a lab world (default, as in 1.4: ``'stochastic'``).

    Observations ``None, Goal``; ``Goal`` is seen with probability 1 exactly when the robot
    is in the goal cell, whatever the action. The start belief is uniform over the 15
    non-goal states.

    Parameters
    ----------
    name : str
        One of :data:`mdpkit.worlds.LAB_WORLDS`.

    Returns
    -------
    POMDP
        :func:`goal_sensor_pomdp` of :func:`mdpkit.worlds.lab` ``(name)``: ``O`` of shape
        ``(S, A, 2)``.

    Raises
    ------
    ValidationError
        If ``name`` is not a lab world.

    References
    ----------
    F. S. Melo, *RLSS09 Reinforcement Learning Lab Session* (Robot Learning Summer
    School 2009), assignment 1.4 (``POMDPLoad``).

    Examples
    --------
    >>> p = lab_pomdp()
    >>> p.n_states, p.n_observations, p.observation_labels
    (16, 2, ('None', 'Goal'))
    >>> float(p.start[15]), round(float(p.start[0]), 4)
    (0.0, 0.0667)
    """
    return goal_sensor_pomdp(lab(name))
