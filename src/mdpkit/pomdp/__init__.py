"""POMDPs: belief tracking (eq. 1), belief rules, Monte-Carlo evaluation and solvers.

* :func:`belief_update` — the Bayes filter of the handout's equation (1), batched;
* rules — :func:`mls_policy` (most likely state), :func:`qmdp_policy`, and the greedy
  :class:`AlphaVectorPolicy` of any set of alpha vectors;
* :func:`evaluate_pomdp_policy` — a rule against the fully observed MDP policy;
* :func:`solve_pomdp` — bound-guided point-based search (HSVI class) on sparse models,
  with a certified bracket at the start belief, over beliefs of one observed value on
  models with mixed observability (:func:`observed_partition` finds such a factor);
* :func:`solve_pomdp_exact` — exact finite-horizon value iteration with LP pruning;
* bounds — :func:`qmdp_upper_bound`, :func:`fib_upper_bound`, :func:`blind_lower_bound`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from mdpkit._lazy import attach

if TYPE_CHECKING:
    # The public names, imported on first access (mdpkit._lazy reads this block): a belief
    # rule needs neither numba nor the point-based search.
    from mdpkit.pomdp._factored import observed_partition
    from mdpkit.pomdp.belief import belief_update, observation_probabilities
    from mdpkit.pomdp.bounds import blind_lower_bound, fib_upper_bound, qmdp_upper_bound
    from mdpkit.pomdp.evaluate import (
        EpisodeStats,
        EpisodeTrace,
        POMDPEvaluation,
        default_goal_states,
        evaluate_pomdp_policy,
        simulate_episode,
    )
    from mdpkit.pomdp.exact import ExactSolution, exact_backup, prune, solve_pomdp_exact
    from mdpkit.pomdp.pointbased import POMDPSolution, point_backup, solve_pomdp
    from mdpkit.pomdp.rules import AlphaVectorPolicy, BeliefRule, MLSPolicy, mls_policy, qmdp_policy

__getattr__, __dir__ = attach(__name__, __file__)

__all__ = [
    "AlphaVectorPolicy",
    "BeliefRule",
    "EpisodeStats",
    "EpisodeTrace",
    "ExactSolution",
    "MLSPolicy",
    "POMDPEvaluation",
    "POMDPSolution",
    "belief_update",
    "blind_lower_bound",
    "default_goal_states",
    "evaluate_pomdp_policy",
    "exact_backup",
    "fib_upper_bound",
    "mls_policy",
    "observation_probabilities",
    "observed_partition",
    "point_backup",
    "prune",
    "qmdp_policy",
    "qmdp_upper_bound",
    "simulate_episode",
    "solve_pomdp",
    "solve_pomdp_exact",
]
