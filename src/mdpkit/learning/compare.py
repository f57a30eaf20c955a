"""A learner judged against the exact answer: errors and policy agreement (``mdpkit learn``)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from mdpkit._result import Progress, freeze
from mdpkit._typing import BoolArray, FloatArray, IntArray
from mdpkit._validate import choice, require_mdp
from mdpkit.learning.qlearning import q_learning
from mdpkit.learning.result import Estimate
from mdpkit.learning.rtdp import rtdp
from mdpkit.learning.td import td0, td_lambda
from mdpkit.model import MDP
from mdpkit.planning import Solution, evaluate_policy, policy_iteration, q_from_v
from mdpkit.planning.kernels import TIE_TOL, greedy, policy_optimal

__all__ = ["LEARNERS", "LearningComparison", "compare_with_exact"]

#: The learners by method name; TD methods evaluate the optimal policy, the others learn Q*.
LEARNERS: dict[str, Callable[..., Estimate]] = {
    "td0": td0,
    "td_lambda": td_lambda,
    "q_learning": q_learning,
    "rtdp": rtdp,
}

_TD = ("td0", "td_lambda")


@dataclass(frozen=True)
class LearningComparison:
    r"""A learner's estimate beside the exact answer. Arrays are read-only.

    Attributes
    ----------
    estimate : Estimate
        What the learner returned (its history records the error against the reference).
    exact : Solution
        Policy iteration on the model (exact evaluation).
    V_exact : (S,) float array
        The target of the estimate's ``V``: :math:`V^\\pi` of ``exact.policy`` by an exact
        linear solve for TD(0) and TD(lambda), :math:`V^*` otherwise.
    policy : (S,) int array
        Greedy actions of the learned ``Q`` (TD: of :math:`Q = r + \\gamma P V`, eq. 4).
    agrees : (S,) bool array
        Whether ``policy[x]`` is optimal, by the one tie rule
        :func:`~mdpkit.planning.kernels.policy_optimal` with tolerance ``tie_tol``: an
        action agrees when :math:`Q^*(x, a) \\ge \\max_b Q^*(x, b) - \\text{tie\\_tol}`, so tied
        optimal actions count.
    max_error_V : float
        :math:`\\max_x |V(x) - V_{exact}(x)|`.
    max_error_Q : float or None
        :math:`\\max |Q - Q^*|` for Q-learning and RTDP, ``None`` for TD.
    tie_tol : float
        The tie tolerance used, :data:`~mdpkit.planning.kernels.TIE_TOL`.
    """

    estimate: Estimate
    exact: Solution
    V_exact: FloatArray
    policy: IntArray
    agrees: BoolArray
    max_error_V: float
    max_error_Q: float | None
    tie_tol: float = TIE_TOL

    def __post_init__(self) -> None:
        """Check the fields (or make the arrays read-only) once, at construction."""
        freeze(self)

    @property
    def policy_agreement(self) -> float:
        """Fraction of states whose learned action is optimal."""
        return float(self.agrees.mean())


def compare_with_exact(
    mdp: MDP,
    method: str,
    *,
    n_steps: int,
    rng: np.random.Generator | int,
    callback: Callable[[Progress], Any] | None = None,
    **options: Any,
) -> LearningComparison:
    r"""Run learner ``method`` on ``mdp`` and compare it with the exact answer.

    Solves ``mdp`` by policy iteration; TD(0) and TD(:math:`\lambda`) then evaluate the
    optimal policy (reference :math:`V^\pi`, exact linear solve), Q-learning and RTDP learn
    :math:`Q^*`. The reference is passed to the learner so that its history records the
    max-norm error. Cost: one policy-iteration solve plus the learner's.

    Parameters
    ----------
    mdp : MDP
        The model sampled (``gamma < 1``).
    method : {'td0', 'td_lambda', 'q_learning', 'rtdp'}
        The learner (see :data:`LEARNERS`).
    n_steps : int
        Samples, one update each.
    rng : numpy.random.Generator or int
        All randomness of the learner.
    callback : callable, optional
        Passed to the learner: ``callback(info)`` after each block of samples.
    **options
        Other keyword arguments of the learner (``lam`` for TD(lambda), ``behavior``,
        ``episode_length``, ``step_size``, ...).

    Returns
    -------
    LearningComparison

    Raises
    ------
    ValidationError
        On a bad argument (from the learner's own checks too).

    Examples
    --------
    >>> from mdpkit import worlds
    >>> cmp = compare_with_exact(worlds.lab("deterministic"), "rtdp", n_steps=200_000, rng=0)
    >>> cmp.policy_agreement, bool(cmp.max_error_Q < 1e-6)
    (1.0, True)
    """
    require_mdp(mdp)
    choice(method, "method", LEARNERS)
    exact = policy_iteration(mdp)
    is_td = method in _TD
    V_exact = evaluate_policy(mdp, exact.policy) if is_td else exact.V
    head = (mdp, exact.policy) if is_td else (mdp,)
    est = LEARNERS[method](
        *head,
        n_steps=n_steps,
        rng=rng,
        callback=callback,
        reference=V_exact if is_td else exact.Q,
        **options,
    )
    Q_learned = q_from_v(mdp, est.V) if est.Q is None else est.Q
    policy = greedy(Q_learned)
    return LearningComparison(
        estimate=est,
        exact=exact,
        V_exact=np.asarray(V_exact),
        policy=policy,
        agrees=policy_optimal(exact.Q, policy),
        max_error_V=float(np.max(np.abs(est.V - V_exact))),
        max_error_Q=None if est.Q is None else float(np.max(np.abs(est.Q - exact.Q))),
    )
