"""mdpkit: finite Markov decision problems — models, planning, learning, POMDPs and inverse RL."""

from __future__ import annotations

from typing import TYPE_CHECKING

from mdpkit._lazy import attach

if TYPE_CHECKING:
    # The public names, imported on first access (mdpkit._lazy reads this block).
    from mdpkit import io, worlds
    from mdpkit._result import Progress, Result
    from mdpkit.errors import (
        ConvergenceWarning,
        MDPKitError,
        ParseError,
        SolverError,
        ValidationError,
    )
    from mdpkit.irl import (
        LPIRLResult,
        MaxEntIRLResult,
        lp_irl,
        lp_irl_result,
        maxent_irl,
        maxent_irl_result,
        ml_irl,
        sample_demonstrations,
    )
    from mdpkit.learning import EpsilonGreedy, Estimate, q_learning, rtdp, td0, td_lambda
    from mdpkit.model import MDP, POMDP, Grid
    from mdpkit.online import run_online
    from mdpkit.planning import (
        AverageRewardSolution,
        FiniteHorizonSolution,
        Solution,
        evaluate_policy,
        finite_horizon,
        modified_policy_iteration,
        policy_iteration,
        q_from_v,
        relative_value_iteration,
        solve,
        value_iteration,
    )
    from mdpkit.pomdp import (
        AlphaVectorPolicy,
        ExactSolution,
        POMDPEvaluation,
        POMDPSolution,
        belief_update,
        evaluate_pomdp_policy,
        mls_policy,
        qmdp_policy,
        solve_pomdp,
        solve_pomdp_exact,
    )

__version__ = "0.1.0"

__getattr__, __dir__ = attach(
    __name__,
    __file__,
    extra_submodules=(
        "envs",
        "errors",
        "irl",
        "lab",
        "learning",
        "model",
        "planning",
        "plot",
        "pomdp",
        "scaling",
        "testing",
    ),
)

__all__ = [
    "MDP",
    "POMDP",
    "Progress",
    "Result",
    "ConvergenceWarning",
    "EpsilonGreedy",
    "Estimate",
    "Grid",
    "LPIRLResult",
    "MaxEntIRLResult",
    "MDPKitError",
    "ParseError",
    "Solution",
    "AverageRewardSolution",
    "FiniteHorizonSolution",
    "SolverError",
    "ValidationError",
    "evaluate_policy",
    "finite_horizon",
    "lp_irl",
    "lp_irl_result",
    "maxent_irl",
    "maxent_irl_result",
    "ml_irl",
    "modified_policy_iteration",
    "policy_iteration",
    "q_from_v",
    "q_learning",
    "relative_value_iteration",
    "rtdp",
    "sample_demonstrations",
    "solve",
    "td0",
    "td_lambda",
    "value_iteration",
    "AlphaVectorPolicy",
    "ExactSolution",
    "POMDPEvaluation",
    "POMDPSolution",
    "belief_update",
    "evaluate_pomdp_policy",
    "run_online",
    "mls_policy",
    "qmdp_policy",
    "solve_pomdp",
    "solve_pomdp_exact",
    "io",
    "worlds",
]
