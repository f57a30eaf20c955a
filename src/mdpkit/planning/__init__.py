"""Planning: policy evaluation, value iteration, policy iteration on the sparse model."""

from __future__ import annotations

from mdpkit.planning.evaluation import evaluate_policy, q_from_v
from mdpkit._validate import as_policy
from mdpkit.planning.kernels import (
    TIE_TOL,
    bellman_residual,
    greedy,
    optimal_actions,
    policy_model,
    policy_optimal,
    q_values,
    row_max,
)
from mdpkit.planning.policy_iteration import policy_iteration
from mdpkit.planning.result import Solution
from mdpkit.planning.solve import solve
from mdpkit.planning.value_iteration import value_iteration

__all__ = [
    "TIE_TOL",
    "Solution",
    "as_policy",
    "bellman_residual",
    "evaluate_policy",
    "greedy",
    "optimal_actions",
    "policy_iteration",
    "policy_model",
    "policy_optimal",
    "q_from_v",
    "q_values",
    "row_max",
    "solve",
    "value_iteration",
]
