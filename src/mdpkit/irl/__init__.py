"""Inverse reinforcement learning: LP IRL, demonstrations, ML IRL, maximum-entropy IRL."""

from __future__ import annotations

from mdpkit.irl.compare import IRLComparison, compare_irl, goal_states, match_policies
from mdpkit.irl.demonstrations import (
    as_demonstrations,
    boltzmann_policy,
    demo_counts,
    sample_demonstrations,
)
from mdpkit.irl.lp import LPIRLResult, ZeroRewardWarning, lp_irl, lp_irl_result
from mdpkit.irl.maxent import MaxEntIRLResult, maxent_irl, maxent_irl_result, soft_bellman
from mdpkit.irl.ml import ml_irl, ml_q

__all__ = [
    "IRLComparison",
    "LPIRLResult",
    "MaxEntIRLResult",
    "ZeroRewardWarning",
    "as_demonstrations",
    "boltzmann_policy",
    "compare_irl",
    "demo_counts",
    "goal_states",
    "lp_irl",
    "lp_irl_result",
    "match_policies",
    "maxent_irl",
    "maxent_irl_result",
    "ml_irl",
    "ml_q",
    "sample_demonstrations",
    "soft_bellman",
]
