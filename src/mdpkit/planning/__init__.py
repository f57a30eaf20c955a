"""Planning on the sparse model.

Evaluation, VI, Gauss-Seidel, PI, MPI, LP, average reward, finite horizon, and the
``solve`` dispatcher with its public method table.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from mdpkit._lazy import attach

if TYPE_CHECKING:
    # The public names, imported on first access (mdpkit._lazy reads this block).
    from mdpkit._validate import as_policy
    from mdpkit.planning.average import relative_value_iteration
    from mdpkit.planning.evaluation import LU_MAX_STATES, evaluate_policy, q_from_v
    from mdpkit.planning.finite_horizon import finite_horizon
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
    from mdpkit.planning.lp import linear_program
    from mdpkit.planning.methods import (
        ALIASES,
        METHODS,
        Method,
        auto_method,
        method_options,
        method_table,
    )
    from mdpkit.planning.policy_iteration import modified_policy_iteration, policy_iteration
    from mdpkit.planning.result import AverageRewardSolution, FiniteHorizonSolution, Solution
    from mdpkit.planning.solve import solve
    from mdpkit.planning.value_iteration import gauss_seidel, value_iteration

__getattr__, __dir__ = attach(__name__, __file__)

__all__ = [
    "ALIASES",
    "LU_MAX_STATES",
    "METHODS",
    "TIE_TOL",
    "AverageRewardSolution",
    "Method",
    "FiniteHorizonSolution",
    "Solution",
    "as_policy",
    "auto_method",
    "bellman_residual",
    "evaluate_policy",
    "finite_horizon",
    "gauss_seidel",
    "greedy",
    "linear_program",
    "method_options",
    "method_table",
    "modified_policy_iteration",
    "optimal_actions",
    "policy_iteration",
    "policy_model",
    "policy_optimal",
    "q_from_v",
    "q_values",
    "relative_value_iteration",
    "row_max",
    "solve",
    "value_iteration",
]
