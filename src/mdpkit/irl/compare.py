"""An IRL method judged on a world: recover a reward, re-plan, compare state by state.

This is what ``mdpkit irl`` reports; the command only presents :class:`IRLComparison`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mdpkit._result import freeze
from mdpkit._typing import FloatArray
from mdpkit._validate import (
    as_generator,
    choice,
    finite_array,
    integer,
    nonnegative,
    positive,
    require_mdp,
)
from mdpkit.errors import ValidationError
from mdpkit.irl.demonstrations import sample_demonstrations
from mdpkit.irl.lp import DEFAULT_L1, lp_irl_result
from mdpkit.irl.maxent import maxent_irl_result
from mdpkit.irl.ml import DEFAULT_PSEUDO_COUNT, ml_irl
from mdpkit.model import MDP
from mdpkit.planning import Solution, solve
from mdpkit.planning.kernels import TIE_TOL, policy_optimal

__all__ = [
    "DEMOS_PER_STATE",
    "IRL_METHODS",
    "IRLComparison",
    "compare_irl",
    "goal_states",
    "match_policies",
]

#: The methods :func:`compare_irl` runs, by short name.
IRL_METHODS = ("lp", "ml", "maxent")

#: Demonstrations per state when ``n_demos`` is not given.
DEMOS_PER_STATE = 200


def goal_states(mdp: MDP) -> list[int]:
    """Return the stage-0 states of the grid's goal cells ``G`` (empty without a grid)."""
    require_mdp(mdp)
    geo = mdp.geometry
    if geo is None:
        return []
    found = (geo.state_at(i, j) for i, j in geo.cells_of("G"))
    return sorted(x for x in found if x is not None)


def match_policies(
    Q_true: Any, original: Any, recovered: Any, *, tol: float = TIE_TOL
) -> list[str]:
    """Compare two policies state by state: ``"yes"``, ``"tie"`` or ``"no"``.

    ``"yes"``: the same action; ``"tie"``: another action optimal for ``Q_true`` by the one
    tie rule :func:`~mdpkit.planning.kernels.policy_optimal`; ``"no"``: neither.

    Parameters
    ----------
    Q_true : (S, A) float array
        The optimal ``Q`` of the true reward.
    original, recovered : (S,) int arrays
        The true optimal policy and the policy optimal for the recovered reward.
    tol : float, keyword-only
        Tie tolerance, :data:`~mdpkit.planning.kernels.TIE_TOL` by default.

    Returns
    -------
    list of str

    Examples
    --------
    >>> match_policies([[1.0, 1.0], [1.0, 0.0]], [0, 0], [1, 1])
    ['tie', 'no']
    """
    Q = finite_array(Q_true, "Q_true")
    if Q.ndim != 2:
        raise ValidationError(f"Q_true must have shape (S, A), got {Q.shape}")
    tol = nonnegative(tol, "tol")
    orig = np.asarray(original)
    rec = np.asarray(recovered)
    optimal = policy_optimal(Q, rec, tol)
    return [
        "yes" if rec[x] == orig[x] else "tie" if optimal[x] else "no" for x in range(rec.shape[0])
    ]


@dataclass(frozen=True)
class IRLComparison:
    """A recovered reward beside the true one. Arrays are read-only.

    Attributes
    ----------
    method : str
        ``"lp"``, ``"ml"`` or ``"maxent"``.
    r : (S,) or (S, A) float array
        The recovered reward (LP IRL gives a state reward).
    true : Solution
        The optimal solution under the model's own reward.
    recovered : Solution
        The optimal solution under ``r``.
    match : tuple of str
        Per state, see :func:`match_policies`.
    goal_states : tuple of int
        See :func:`goal_states`.
    details : dict
        What the method reports: LP ``l1, r_max, r_min, objective, F, status, message,
        n_constraints, min_margin``; ML and MaxEnt ``eta, n_demos, seed`` and ``alpha``
        (ML) or ``theta, log_likelihood, iterations, converged, message`` (MaxEnt).
    seconds : float
        Wall-clock time of the whole comparison.
    """

    method: str
    r: FloatArray
    true: Solution
    recovered: Solution
    match: tuple[str, ...]
    goal_states: tuple[int, ...]
    details: dict[str, Any] = field(default_factory=dict)
    seconds: float = 0.0

    def __post_init__(self) -> None:
        """Check the fields (or make the arrays read-only) once, at construction."""
        freeze(self)

    @property
    def n_match(self) -> int:
        """States that take the original action."""
        return self.match.count("yes")

    @property
    def n_tie(self) -> int:
        """States that take another action optimal for the true reward."""
        return self.match.count("tie")


def _recover(
    mdp: MDP, method: str, true: Solution, options: dict[str, Any]
) -> tuple[FloatArray, dict[str, Any]]:
    if method == "lp":
        res = lp_irl_result(
            mdp, true.policy, l1=options["l1"], r_max=options["r_max"], r_min=options["r_min"]
        )
        return res.r, {
            "l1": res.l1,
            "r_max": res.r_max,
            "r_min": res.r_min,
            "objective": res.objective,
            "F": res.F,
            "status": res.status,
            "message": res.message,
            "n_constraints": res.n_constraints,
            "min_margin": float(res.margins.min()),
        }
    n_demos, eta, seed = options["n_demos"], options["eta"], options["rng"]
    n = DEMOS_PER_STATE * mdp.n_states if n_demos is None else integer(n_demos, "n_demos")
    demos = sample_demonstrations(mdp, n, eta, seed, Q=true.Q)
    info: dict[str, Any] = {"eta": eta, "n_demos": n, "seed": seed}
    if method == "ml":
        info["alpha"] = DEFAULT_PSEUDO_COUNT
        return ml_irl(mdp, demos, eta), info
    fit = maxent_irl_result(mdp, demos, eta)
    info.update(
        theta=fit.theta,
        log_likelihood=fit.log_likelihood,
        iterations=fit.iterations,
        converged=fit.converged,
        message=fit.message,
    )
    return fit.r, info


def compare_irl(
    mdp: MDP,
    method: str = "lp",
    *,
    l1: float = DEFAULT_L1,
    r_max: float = 1.0,
    r_min: float = 0.0,
    eta: float = 10.0,
    n_demos: int | None = None,
    rng: np.random.Generator | int = 0,
) -> IRLComparison:
    """Recover a reward on ``mdp`` with ``method``, re-plan under it and compare the policies.

    ``'lp'`` runs :func:`~mdpkit.irl.lp_irl_result` on the optimal policy; ``'ml'`` and
    ``'maxent'`` draw ``n_demos`` softmax demonstrations (default 200 per state, every
    state covered) with confidence ``eta`` and run :func:`~mdpkit.irl.ml_irl` or
    :func:`~mdpkit.irl.maxent_irl_result`. Cost: two planning solves plus the method's.

    Parameters
    ----------
    mdp : MDP
        The world, with its true reward.
    method : {'lp', 'ml', 'maxent'}
        The IRL method.
    l1, r_max, r_min : float, keyword-only
        LP IRL's l1 weight and reward bounds.
    eta : float, keyword-only
        The demonstrator's confidence (ML, MaxEnt).
    n_demos : int, keyword-only
        Demonstrated pairs (ML, MaxEnt).
    rng : numpy.random.Generator or int, keyword-only
        Randomness of the demonstrations.

    Returns
    -------
    IRLComparison

    Raises
    ------
    ValidationError
        On a bad argument.

    Examples
    --------
    >>> from mdpkit import worlds
    >>> cmp = compare_irl(worlds.lab("deterministic"))
    >>> cmp.n_match, cmp.goal_states
    (15, (15,))
    """
    start = time.perf_counter()
    require_mdp(mdp)
    choice(method, "method", IRL_METHODS)
    positive(eta, "eta")
    as_generator(rng)
    if n_demos is not None:
        integer(n_demos, "n_demos")
    true = solve(mdp)
    options = {"l1": l1, "r_max": r_max, "r_min": r_min, "eta": eta, "n_demos": n_demos, "rng": rng}
    r, details = _recover(mdp, method, true, options)
    recovered = solve(mdp.with_reward(r))
    return IRLComparison(
        method=method,
        r=r,
        true=true,
        recovered=recovered,
        match=tuple(match_policies(true.Q, true.policy, recovered.policy)),
        goal_states=tuple(goal_states(mdp)),
        details=details,
        seconds=time.perf_counter() - start,
    )
