"""Monte-Carlo evaluation of a belief rule beside the fully observed MDP policy [``evalPolicy``]."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from mdpkit._result import freeze
from mdpkit._typing import BoolArray, FloatArray, IntArray
from mdpkit._validate import as_generator, integer, require_pomdp
from mdpkit.errors import ValidationError
from mdpkit.model import MDP, POMDP
from mdpkit.planning import as_policy, greedy, q_values, value_iteration
from mdpkit.pomdp._sim import sample_observations
from mdpkit.pomdp.belief import check_beliefs, update

__all__ = [
    "EpisodeStats",
    "EpisodeTrace",
    "POMDPEvaluation",
    "default_goal_states",
    "evaluate_pomdp_policy",
    "simulate_episode",
]


@dataclass(frozen=True)
class EpisodeStats:
    r"""Statistics of ``N`` simulated episodes of one controller.

    Attributes
    ----------
    mean, std : float
        Mean and sample standard deviation (``ddof=1``) of the total discounted reward
        :math:`\sum_{t=0}^{H-1} \gamma^t r(x_t, a_t)`.
    sem : float
        Standard error of the mean, ``std / sqrt(N)``.
    success_rate : float or None
        Fraction of episodes whose hidden state is a goal state at some time ``0..H``;
        ``None`` when the model has no goal.
    returns : (N,) float array
        The discounted return of each episode.
    reached : (N,) bool array or None
        Whether each episode reached a goal.
    """

    mean: float
    std: float
    success_rate: float | None
    returns: FloatArray
    reached: BoolArray | None
    sem: float = 0.0

    def line(self) -> str:
        """The handout's line: mean +- std and the fraction of successful trials."""
        ok = "n/a" if self.success_rate is None else f"{self.success_rate:.3f}"
        return (
            f"Average total discounted reward per episode: {self.mean:.3f} +- {self.std:.3f}. "
            f"Percentage of successful trials: {ok}."
        )


@dataclass(frozen=True)
class POMDPEvaluation:
    """Result of :func:`evaluate_pomdp_policy` and :func:`~mdpkit.run_online`.

    The statistics of the evaluated policy are fields of their own; the fully observed
    MDP policy's, where computed, are in :attr:`full_observation`.

    Attributes
    ----------
    mean, std, sem : float
        Mean, sample standard deviation and standard error of the policy's discounted return.
    success_rate : float or None
        Fraction of episodes reaching a goal (``None`` when the model has no goal).
    returns : (N,) float array
    reached : (N,) bool array or None
    n_episodes, horizon : int
    goal_states : tuple of int
        The states counted as success (empty when the model has no goal or is generative).
    seconds : float
    method : str
        ``"monte_carlo"`` (belief tracking by eq. 1), or the online planner's name
        (``"pomcp"``, ``"despot"``).
    full_observation : EpisodeStats or None
        The optimal MDP policy acting on the true state (offline evaluation only).
    seconds_per_step : float or None
        Mean wall time of a planning step (online planners).
    simulations_per_step : float or None
        Mean simulations (POMCP) or trials (DESPOT) per step (online planners).
    """

    mean: float
    std: float
    sem: float
    success_rate: float | None
    returns: FloatArray
    reached: BoolArray | None
    n_episodes: int
    horizon: int
    goal_states: tuple[int, ...]
    seconds: float
    method: str = "monte_carlo"
    full_observation: EpisodeStats | None = None
    seconds_per_step: float | None = None
    simulations_per_step: float | None = None

    def __post_init__(self) -> None:
        """Make the arrays of the result read-only."""
        freeze(self)

    @property
    def stats(self) -> EpisodeStats:
        """The evaluated policy's statistics as one :class:`EpisodeStats`."""
        return EpisodeStats(
            self.mean, self.std, self.success_rate, self.returns, self.reached, self.sem
        )

    @property
    def rule(self) -> EpisodeStats:
        """Former name of :attr:`stats` (the evaluated policy's statistics)."""
        return self.stats

    @property
    def mdp(self) -> EpisodeStats:
        """Former name of :attr:`full_observation` (offline evaluations only).

        Raises
        ------
        ValidationError
            For an online evaluation, which has no fully observed comparison.
        """
        if self.full_observation is None:
            raise ValidationError(f"a {self.method} evaluation has no full_observation statistics")
        return self.full_observation

    def summary(self, name: str = "RULE") -> str:
        """The handout's report: the policy, then the optimal MDP policy with full observation."""
        text = f"POMDP {name} EVALUATION:\n{self.stats.line()}"
        if self.full_observation is not None:
            text += f"\nMDP OPTIMAL POLICY EVALUATION:\n{self.full_observation.line()}"
        return text


def default_goal_states(pomdp: POMDP) -> tuple[int, ...]:
    """Goal states of a grid world: where ``NoOp`` is rewarded (``r[x, NoOp] > 0``).

    A model counts as a grid world when it carries grid geometry and a ``NoOp`` action
    (:func:`mdpkit.worlds.grid`); any other model (e.g. a Cassandra file) has no goal.
    """
    mdp = require_pomdp(pomdp).mdp
    if mdp.geometry is None or "NoOp" not in mdp.action_labels:
        return ()
    noop = mdp.action_labels.index("NoOp")
    return tuple(int(x) for x in np.flatnonzero(mdp.r[:, noop] > 0))


def _goal_mask(pomdp: POMDP, goal_states: Any) -> BoolArray:
    S = pomdp.n_states
    if isinstance(goal_states, str):
        if goal_states != "auto":
            raise ValidationError(
                f"goal_states must be 'auto', None or state indices, got {goal_states!r}"
            )
        goal_states = default_goal_states(pomdp)
    mask = np.zeros(S, dtype=bool)
    if goal_states is None:
        return mask
    idx = np.asarray(goal_states)
    if idx.size == 0:
        return mask
    if idx.dtype == bool:
        if idx.shape != (S,):
            raise ValidationError(f"a boolean goal_states must have shape ({S},), got {idx.shape}")
        return idx.copy()
    if not np.issubdtype(idx.dtype, np.integer) or idx.ndim != 1:
        raise ValidationError(f"goal_states must be a 1-D array of state indices, got {idx!r}")
    bad = (idx < 0) | (idx >= S)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValidationError(f"goal_states[{i}] is {int(idx[i])}, expected a state in 0..{S - 1}")
    mask[idx] = True
    return mask


def _finite_horizon_policy(mdp: MDP, horizon: int) -> IntArray:
    """Optimal ``horizon``-step MDP policy by backward induction, shape ``(H, S)``."""
    V = np.zeros(mdp.n_states)
    pol = np.empty((horizon, mdp.n_states), dtype=np.int64)
    for t in range(horizon - 1, -1, -1):
        Q = q_values(mdp, V)
        pol[t] = greedy(Q, 1e-12)
        V = Q.max(axis=1)
    return pol


def _actions(rule: Callable[[FloatArray], Any], B: FloatArray, A: int) -> IntArray:
    out = np.asarray(rule(B))
    if out.shape != (B.shape[0],) or not np.issubdtype(out.dtype, np.integer):
        raise ValidationError(
            f"rule(beliefs of shape {B.shape}) must return {B.shape[0]} integer actions "
            f"(the batch form), got {out.dtype} of shape {out.shape}"
        )
    bad = (out < 0) | (out >= A)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValidationError(f"rule chose action {int(out[i])}, expected 0..{A - 1}")
    return out.astype(np.int64)


def _stats(returns: FloatArray, reached: BoolArray, has_goal: bool) -> EpisodeStats:
    n = returns.shape[0]
    std = float(returns.std(ddof=1)) if n > 1 else 0.0
    return EpisodeStats(
        mean=float(returns.mean()),
        std=std,
        success_rate=float(reached.mean()) if has_goal else None,
        returns=returns,
        reached=reached if has_goal else None,
        sem=std / float(np.sqrt(n)),
    )


def _check_rule(rule: Any) -> None:
    if not callable(rule):
        raise ValidationError(
            f"rule must be callable (beliefs -> actions), got {type(rule).__name__}"
        )


def evaluate_pomdp_policy(
    pomdp: POMDP,
    rule: Any,
    *,
    n_episodes: int = 1000,
    horizon: int = 50,
    rng: Any,
    goal_states: Any = "auto",
    mdp_policy: Any = None,
) -> POMDPEvaluation:
    r"""Simulate a belief rule on the true hidden state, beside the fully observed MDP policy.

    Each of ``n_episodes`` episodes starts in a state drawn from ``pomdp.start`` with
    belief ``pomdp.start`` (for :func:`mdpkit.worlds.lab_pomdp`: uniform over the non-goal
    states) and runs ``horizon`` steps: the rule picks :math:`a_t` from :math:`b_t`, the
    hidden state moves, an observation is drawn from ``O[x_{t+1}, a_t, :]`` and the belief
    is updated by eq. (1). The score is the total discounted reward
    :math:`\sum_{t<H} \gamma^t r(x_t, a_t)`. The MDP policy runs the same episodes seeing
    the state, from the same start states and with the same transition random numbers
    (common random numbers, so the difference of the two means has a small variance).
    An episode succeeds if its hidden state is a goal state at some time ``0..H``; episodes
    do not stop there (the lab's goal is not absorbing: the optimal policy stays by NoOp).

    All episodes step together as one batch: cost ``O(H N (S + nnz(P)/S))`` plus ``H``
    calls of the rule on ``(N, S)`` beliefs.

    Parameters
    ----------
    pomdp : POMDP
    rule : callable, OnlinePlanner, "pomcp" or "despot"
        ``rule(B)`` maps beliefs ``(N, S)`` to ``N`` actions (every offline mdpkit policy
        does). An online planner (:class:`~mdpkit.online.POMCP`,
        :class:`~mdpkit.online.DESPOT` or their names) is run by
        :func:`~mdpkit.run_online` with its own budget; ``goal_states`` and
        ``mdp_policy`` then do not apply (no ``full_observation`` statistics).
    n_episodes, horizon : int
    rng : numpy.random.Generator or int
    goal_states : "auto", None, sequence of int or (S,) bool array
        States that count as success. ``"auto"``: :func:`default_goal_states` (the
        rewarded ``NoOp`` states of a grid world; none for other models). Without goal
        states ``success_rate`` is ``None`` (shown as n/a).
    mdp_policy : (S,) int or (S, A) array, optional
        The fully observed comparison; default the optimal policy of ``pomdp.mdp``
        (:func:`mdpkit.value_iteration`; for ``gamma = 1`` the optimal ``horizon``-step
        policy by backward induction).

    Returns
    -------
    POMDPEvaluation
        ``.mean``, ``.std``, ``.sem``, ``.success_rate`` of the policy;
        ``.full_observation`` for the MDP policy.

    Examples
    --------
    >>> import mdpkit
    >>> p = mdpkit.worlds.lab_pomdp()
    >>> ev = evaluate_pomdp_policy(p, mdpkit.mls_policy(p), n_episodes=200, rng=1)
    >>> ev.mean < ev.full_observation.mean
    True
    """
    require_pomdp(pomdp)
    N, H = integer(n_episodes, "n_episodes"), integer(horizon, "horizon")
    if isinstance(rule, str) or "mdpkit.online" in sys.modules:  # else no planner exists
        from mdpkit.online import PLANNERS, OnlinePlanner, run_online

        if isinstance(rule, OnlinePlanner) or (isinstance(rule, str) and rule in PLANNERS):
            return run_online(pomdp, rule, n_episodes=N, horizon=H, rng=rng)
    _check_rule(rule)
    gen = as_generator(rng)
    mdp = pomdp.mdp
    S, A = mdp.n_states, mdp.n_actions
    goal = _goal_mask(pomdp, goal_states)
    has_goal = bool(goal.any())
    b0 = check_beliefs(pomdp, pomdp.start, "start")
    per_step = mdp_policy is None and mdp.gamma >= 1
    pol: np.ndarray
    if per_step:
        pol = _finite_horizon_policy(mdp, H)
    elif mdp_policy is None:
        pol = value_iteration(mdp).policy
    else:
        pol = as_policy(mdp, mdp_policy, "mdp_policy")
    t0 = time.perf_counter()
    x0 = gen.choice(S, size=N, p=b0 / b0.sum())
    trans, obs, acts = np.random.SeedSequence(int(gen.integers(2**63))).spawn(3)
    disc = mdp.gamma ** np.arange(H)

    # the belief rule
    g_t, g_o = np.random.default_rng(trans), np.random.default_rng(obs)
    x = x0.copy()
    B = np.tile(b0, (N, 1))
    ret = np.zeros(N)
    reached = goal[x].copy()
    for t in range(H):
        a = _actions(rule, B, A)
        ret += disc[t] * mdp.r[x, a]
        y, _ = mdp.step(x, a, g_t)
        z = sample_observations(pomdp, y, a, g_o)
        B = update(pomdp, B, a, z)
        x = y
        reached |= goal[x]
    rule_stats = _stats(ret, reached, has_goal)

    # the fully observed MDP policy, on the same start states and transition noise
    g_t, g_a = np.random.default_rng(trans), np.random.default_rng(acts)
    x = x0.copy()
    ret = np.zeros(N)
    reached = goal[x].copy()
    cum = np.cumsum(pol, axis=1) if pol.ndim == 2 and not per_step else None
    for t in range(H):
        act: np.ndarray
        if per_step:
            act = pol[t, x]
        elif cum is not None:
            act = np.minimum((g_a.random(N)[:, None] >= cum[x]).sum(axis=1), A - 1)
        else:
            act = pol[x]
        ret += disc[t] * mdp.r[x, act]
        x, _ = mdp.step(x, act, g_t)
        reached |= goal[x]
    mdp_stats = _stats(ret, reached, has_goal)
    return POMDPEvaluation(
        mean=rule_stats.mean,
        std=rule_stats.std,
        sem=rule_stats.sem,
        success_rate=rule_stats.success_rate,
        returns=rule_stats.returns,
        reached=rule_stats.reached,
        full_observation=mdp_stats,
        n_episodes=N,
        horizon=H,
        goal_states=tuple(int(s) for s in np.flatnonzero(goal)),
        seconds=time.perf_counter() - t0,
    )


@dataclass(frozen=True)
class EpisodeTrace:
    """One simulated episode of a belief rule (for plots and inspection).

    Attributes
    ----------
    states : (H+1,) int array
        Hidden states ``x_0 .. x_H``.
    actions, observations : (H,) int arrays
        ``a_t`` chosen from ``b_t`` and ``z_{t+1}`` drawn from ``O[x_{t+1}, a_t, :]``.
    rewards : (H,) float array
        ``r(x_t, a_t)``.
    beliefs : (H+1, S) float array
        ``b_0 .. b_H`` by eq. (1).
    discounted_return : float
    """

    states: IntArray
    actions: IntArray
    observations: IntArray
    rewards: FloatArray
    beliefs: FloatArray
    discounted_return: float


def simulate_episode(
    pomdp: POMDP,
    rule: Callable[[FloatArray], Any],
    *,
    horizon: int = 50,
    rng: Any,
    start_state: int | None = None,
) -> EpisodeTrace:
    """Simulate one episode of ``rule`` and record the beliefs (as :func:`evaluate_pomdp_policy`).

    The start state is drawn from ``pomdp.start`` unless ``start_state`` is given; the
    belief starts at ``pomdp.start`` either way. Cost ``O(H (S + nnz(P)/S))``.
    """
    require_pomdp(pomdp)
    H = integer(horizon, "horizon")
    _check_rule(rule)
    gen = as_generator(rng)
    mdp = pomdp.mdp
    S, A = mdp.n_states, mdp.n_actions
    b0 = check_beliefs(pomdp, pomdp.start, "start")
    if start_state is None:
        x = np.array([gen.choice(S, p=b0 / b0.sum())])
    elif isinstance(start_state, (int, np.integer)) and 0 <= start_state < S:
        x = np.array([int(start_state)])
    else:
        raise ValidationError(f"start_state is {start_state!r}, expected a state in 0..{S - 1}")
    states = np.empty(H + 1, dtype=np.int64)
    acts = np.empty(H, dtype=np.int64)
    obs = np.empty(H, dtype=np.int64)
    rew = np.empty(H)
    beliefs = np.empty((H + 1, S))
    B = b0[None, :].copy()
    states[0], beliefs[0] = x[0], B[0]
    for t in range(H):
        a = _actions(rule, B, A)
        rew[t] = mdp.r[x[0], a[0]]
        x, _ = mdp.step(x, a, gen)
        z = sample_observations(pomdp, x, a, gen)
        B = update(pomdp, B, a, z)
        states[t + 1], acts[t], obs[t], beliefs[t + 1] = x[0], a[0], z[0], B[0]
    ret = float(rew @ (mdp.gamma ** np.arange(H)))
    return EpisodeTrace(
        states=states,
        actions=acts,
        observations=obs,
        rewards=rew,
        beliefs=beliefs,
        discounted_return=ret,
    )
