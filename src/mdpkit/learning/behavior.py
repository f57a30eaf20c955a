"""Behaviour policies for the off-policy learners (:func:`q_learning`, :func:`rtdp`)."""

from __future__ import annotations

from dataclasses import dataclass

from mdpkit._validate import probability

__all__ = ["EpsilonGreedy", "UNIFORM"]

#: Uniformly random actions, the default behaviour.
UNIFORM = "uniform"


@dataclass(frozen=True)
class EpsilonGreedy:
    """With probability ``epsilon`` a uniformly random action, else greedy in the current ``Q``.

    Greedy ties go to the lowest action index. ``epsilon = 1`` is :data:`UNIFORM`; with
    ``epsilon = 0`` only the restarts explore.

    Attributes
    ----------
    epsilon : float
        Exploration probability in ``[0, 1]``.
    """

    epsilon: float = 0.1

    def __post_init__(self) -> None:
        """Check the fields (or make the arrays read-only) once, at construction."""
        object.__setattr__(self, "epsilon", probability(self.epsilon, "epsilon"))
