"""Behaviour policies for the off-policy learners (:func:`q_learning`, :func:`rtdp`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mdpkit.errors import ValidationError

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
        e = self.epsilon
        if isinstance(e, bool) or not isinstance(e, (int, float, np.number)):
            raise ValidationError(f"epsilon must be a number, got {e!r}")
        if not math.isfinite(float(e)) or not 0.0 <= float(e) <= 1.0:
            raise ValidationError(f"epsilon is {float(e)!r}, expected 0 <= epsilon <= 1")
        object.__setattr__(self, "epsilon", float(e))
