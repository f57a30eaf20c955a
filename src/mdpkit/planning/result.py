"""The result types of the planners.

:class:`Solution` (discounted), and the average-reward and finite-horizon results.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mdpkit._result import freeze
from mdpkit._typing import FloatArray, IntArray
from mdpkit.planning.kernels import greedy, row_max

__all__ = ["AverageRewardSolution", "FiniteHorizonSolution", "Solution"]


@dataclass(frozen=True)
class Solution:
    """An optimal (or best-found) value function and policy of a discounted MDP.

    Attributes
    ----------
    V : (S,) float array
        State values, with ``max |V - V*| <= error_bound``.
    Q : (S, A) float array
        ``Q = r + gamma P V`` (eq. 4) from the returned ``V``.
    policy : (S,) int array
        Greedy actions of ``Q``, ties within ``2 * tol`` broken toward the lowest action.
    iterations : int
        Sweeps (value iteration, Gauss-Seidel), improvement steps (policy iteration,
        modified policy iteration) or 1 (linear program).
    seconds : float
        Wall-clock time of the solve.
    residual : float
        Sup-norm Bellman residual ``max_x |max_a Q(x, a) - V(x)|`` of the returned ``V``.
    converged : bool
        Whether the stopping rule was met before ``max_iter``.
    method : str
        The solver that ran, e.g. ``"value_iteration"``; ``solve(..., 'auto')`` records its
        choice here.
    error_bound : float
        A certified bound on ``max |V - V*|`` (MacQueen bounds, Bellman residual or the
        plain sup-norm rule, whichever the method used).
    message : str
        How the run ended, in words.
    sweeps : int
        Passes over ``P``: Bellman sweeps plus policy-evaluation sweeps (Krylov mat-vecs
        for policy iteration).
    """

    V: FloatArray
    Q: FloatArray
    policy: IntArray
    iterations: int
    seconds: float
    residual: float
    converged: bool
    method: str
    error_bound: float = math.nan
    message: str = ""
    sweeps: int = 0

    def __post_init__(self) -> None:
        """Make the arrays read-only."""
        freeze(self)

    @classmethod
    def from_values(
        cls,
        V: FloatArray,
        Q: FloatArray,
        *,
        tol: float,
        iterations: int,
        seconds: float,
        converged: bool,
        method: str,
        error_bound: float = math.nan,
        message: str = "",
        sweeps: int = 0,
    ) -> Solution:
        """Build a result from final ``V`` and ``Q = r + gamma P V``.

        The residual is measured, and the policy is greedy in ``Q`` with ties within
        ``2 * tol`` going to the lowest action.
        """
        return cls(
            V=V,
            Q=Q,
            policy=greedy(Q, 2 * tol),
            iterations=iterations,
            seconds=seconds,
            residual=float(np.max(np.abs(row_max(Q) - V))),
            converged=converged,
            method=method,
            error_bound=float(error_bound),
            message=message or ("converged" if converged else "stopped before tol"),
            sweeps=sweeps or iterations,
        )

    @property
    def seconds_per_iteration(self) -> float:
        """Mean wall-clock seconds per iteration."""
        return self.seconds / max(self.iterations, 1)

    def summary(self) -> str:
        """Return the handout's report: total running time, iterations, average iteration time."""
        name = self.method.replace("_", " ")
        return (
            f"Running {name}... Done.\n"
            f"Total running time: {self.seconds:.4f} seconds.\n"
            f"Total iterations: {self.iterations}.\n"
            f"Average iteration time: {self.seconds_per_iteration:.6f} seconds."
        )


@dataclass(frozen=True)
class AverageRewardSolution:
    """Result of :func:`~mdpkit.relative_value_iteration` (average-reward criterion).

    Attributes
    ----------
    gain : float
        Optimal average reward per step ``g*`` (midpoint of ``gain_bounds``).
    gain_bounds : (float, float)
        Certified ``lo <= g* <= hi`` (Odoni bounds of the last sweep).
    V : (S,) float array
        Bias (relative values) ``h`` with ``h[reference] = 0``, solving
        ``h + g = max_a r + P h`` to within ``error_bound``.
    policy : (S,) int array
        Greedy actions of the last sweep, lowest index on ties.
    error_bound : float
        ``(hi - lo) / 2``, a bound on ``|gain - g*|``.
    iterations, seconds, converged, method, message
        As in :class:`Solution`.
    """

    gain: float
    gain_bounds: tuple[float, float]
    V: FloatArray
    policy: IntArray
    error_bound: float
    iterations: int
    seconds: float
    converged: bool
    method: str = "relative_value_iteration"
    message: str = ""

    def __post_init__(self) -> None:
        """Make the arrays read-only."""
        freeze(self)


@dataclass(frozen=True)
class FiniteHorizonSolution:
    """Result of :func:`~mdpkit.finite_horizon` (backward induction).

    Attributes
    ----------
    V : (horizon + 1, S) float array
        ``V[t]`` is the optimal value with ``horizon - t`` steps to go; ``V[horizon]`` is the
        terminal value.
    policy : (horizon, S) int array
        ``policy[t, x]``: optimal action at time ``t`` in state ``x`` (lowest on ties).
    iterations : int
        The horizon (one backward step each).
    seconds, converged, method, message
        As in :class:`Solution`; backward induction is exact, so ``converged`` is True.
    """

    V: FloatArray
    policy: IntArray
    iterations: int
    seconds: float
    converged: bool = True
    method: str = "finite_horizon"
    message: str = "exact backward induction"

    def __post_init__(self) -> None:
        """Make the arrays read-only."""
        freeze(self)
