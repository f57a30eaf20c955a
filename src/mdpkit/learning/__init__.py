"""Learning from samples (handout §3): TD(0), TD(lambda), Q-learning, model-based RTDP.

Every learner is a plain function of an immutable :class:`~mdpkit.MDP` used as a simulator;
it returns an :class:`Estimate` with a :class:`History` (the learning curve). The per-sample
loops are compiled with numba (single core, cached on disk after the first call).

Randomness: each sample consumes three uniforms from ``rng`` (restart state, action, next
state), drawn with the numpy Generator in blocks of 65 536 outside the compiled loop, so the
same seed gives the same result on every platform, and a shorter run is a prefix of a
longer one. By default one walker restarts from a uniformly random state every 10 samples
(``episode_length``), so every state is sampled.
"""

from __future__ import annotations

from mdpkit.learning import schedules
from mdpkit.learning.behavior import UNIFORM, EpsilonGreedy
from mdpkit.learning.compare import LEARNERS, LearningComparison, compare_with_exact
from mdpkit.learning.qlearning import q_learning
from mdpkit.learning.result import Estimate, History, Transitions
from mdpkit.learning.rtdp import rtdp
from mdpkit.learning.sampling import sample_transitions
from mdpkit.learning.schedules import StepSize, constant, harmonic, polynomial, rescaled_linear
from mdpkit.learning.td import td0, td_lambda

__all__ = [
    "LEARNERS",
    "UNIFORM",
    "EpsilonGreedy",
    "Estimate",
    "History",
    "LearningComparison",
    "StepSize",
    "Transitions",
    "compare_with_exact",
    "constant",
    "harmonic",
    "polynomial",
    "q_learning",
    "rescaled_linear",
    "rtdp",
    "sample_transitions",
    "schedules",
    "td0",
    "td_lambda",
]
