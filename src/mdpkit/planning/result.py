"""The result type every planner returns."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mdpkit._typing import FloatArray, IntArray
from mdpkit.planning.kernels import greedy, row_max


@dataclass(frozen=True)
class Solution:
    """An optimal (or best-found) value function and policy.

    Attributes
    ----------
    V : (S,) float array
        State values; for the default tolerance ``max |V - V*| <= 1e-8``.
    Q : (S, A) float array
        ``Q = r + gamma P V`` (eq. 4) from the returned ``V``.
    policy : (S,) int array
        Greedy actions of ``Q``, ties broken toward the lowest action index.
    iterations : int
        Sweeps (value iteration) or improvement steps (policy iteration).
    seconds : float
        Wall-clock time of the solve.
    residual : float
        Sup-norm Bellman residual ``max_x |max_a Q(x, a) - V(x)|`` of the returned ``V``.
    converged : bool
        Whether the stopping rule was met before ``max_iter``.
    method : str
        ``"value_iteration"`` or ``"policy_iteration"``.
    """

    V: FloatArray
    Q: FloatArray
    policy: IntArray
    iterations: int
    seconds: float
    residual: float
    converged: bool
    method: str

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
    ) -> Solution:
        """Build a result from final ``V`` and ``Q = r + gamma P V``: the residual is measured and
        the policy is greedy in ``Q`` with ties within ``2 * tol`` going to the lowest action."""
        return cls(
            V=V,
            Q=Q,
            policy=greedy(Q, 2 * tol),
            iterations=iterations,
            seconds=seconds,
            residual=float(np.max(np.abs(row_max(Q) - V))),
            converged=converged,
            method=method,
        )

    @property
    def seconds_per_iteration(self) -> float:
        return self.seconds / max(self.iterations, 1)

    def summary(self) -> str:
        """The handout's report: total running time, iterations, average iteration time."""
        name = self.method.replace("_", " ")
        return (
            f"Running {name}... Done.\n"
            f"Total running time: {self.seconds:.4f} seconds.\n"
            f"Total iterations: {self.iterations}.\n"
            f"Average iteration time: {self.seconds_per_iteration:.6f} seconds."
        )
