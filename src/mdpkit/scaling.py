"""The scaling study of assignment 1.3 (f): solve time of sequential tasks against their length.

For each length ``L = 1, ..., K`` the study draws ``R`` random goal sequences, builds each
task with :func:`mdpkit.worlds.sequential` (``L * S`` states) and solves it, recording the
states, the iterations and the solve time; :class:`ScalingRow` reports the median over the
``R`` sequences.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from mdpkit._result import Progress, notify
from mdpkit._typing import FloatArray, IntArray
from mdpkit._validate import as_generator, choice, integer, positive, require_mdp
from mdpkit._validate import callback as check_callback
from mdpkit.model import MDP
from mdpkit.planning.methods import METHODS, Method
from mdpkit.worlds.sequential import sequential

__all__ = ["ScalingResult", "ScalingRow", "planners", "scaling_study"]


def planners() -> dict[str, Method]:
    """Return the planners the study can time, by every name the method registry accepts.

    The short names, each planner's function name (``"value_iteration"`` for ``"vi"``, ...)
    and the aliases, all read from the registry.

    Examples
    --------
    >>> planners()["value_iteration"] is planners()["vi"]
    True
    """
    return {name: m for m in METHODS.values() for name in m.names}


@dataclass(frozen=True)
class ScalingRow:
    """Measurements for one task length.

    Attributes
    ----------
    length : int
        Number of goals ``L`` in each task.
    n_states : int
        States of each task, ``L * S``.
    nnz : int
        Stored transition probabilities of each task, ``L * nnz(P)`` of the base world.
    goals : tuple of tuple of int
        The ``R`` random goal sequences (state indices of the base world).
    iterations : tuple of int
        Iterations of the planner on each task.
    seconds : tuple of float
        Solve time of each task (:attr:`mdpkit.Solution.seconds`; the build is excluded).
    build_seconds : tuple of float
        Time of each :func:`~mdpkit.worlds.sequential` call.
    """

    length: int
    n_states: int
    nnz: int
    goals: tuple[tuple[int, ...], ...]
    iterations: tuple[int, ...]
    seconds: tuple[float, ...]
    build_seconds: tuple[float, ...]

    @property
    def median_iterations(self) -> float:
        """Median of :attr:`iterations` over the repeats."""
        return float(np.median(self.iterations))

    @property
    def median_seconds(self) -> float:
        """Median of :attr:`seconds` over the repeats."""
        return float(np.median(self.seconds))

    @property
    def median_build_seconds(self) -> float:
        """Median of :attr:`build_seconds` over the repeats."""
        return float(np.median(self.build_seconds))


@dataclass(frozen=True)
class ScalingResult:
    """The outcome of :func:`scaling_study`: one :class:`ScalingRow` per length ``1, ..., K``.

    Attributes
    ----------
    rows : tuple of ScalingRow
        In order of increasing length.
    method : str
        ``"value_iteration"`` or ``"policy_iteration"``.
    repeats : int
        Random goal sequences per length, ``R``.
    base_states : int
        States ``S`` of the base world.
    """

    rows: tuple[ScalingRow, ...]
    method: str
    repeats: int
    base_states: int

    @property
    def lengths(self) -> IntArray:
        """Task lengths ``(K,)``."""
        return np.array([row.length for row in self.rows], dtype=np.int64)

    @property
    def n_states(self) -> IntArray:
        """States per task ``(K,)``."""
        return np.array([row.n_states for row in self.rows], dtype=np.int64)

    @property
    def median_seconds(self) -> FloatArray:
        """Median solve time per length ``(K,)``."""
        return np.array([row.median_seconds for row in self.rows], dtype=np.float64)

    @property
    def median_iterations(self) -> FloatArray:
        """Median iterations per length ``(K,)``."""
        return np.array([row.median_iterations for row in self.rows], dtype=np.float64)

    @property
    def seconds(self) -> float:
        """Total solve time over every task of the study (builds excluded)."""
        return float(sum(sum(row.seconds) for row in self.rows))

    def table(self) -> list[str]:
        """Return the study as text lines.

        A header, then per length the states, the median iterations, solve and build times.

        Examples
        --------
        >>> from mdpkit import worlds
        >>> result = scaling_study(worlds.lab("deterministic"), max_goals=2, repeats=1)
        >>> result.table()[0].split()
        ['length', 'states', 'iterations', 'solve', 's', 'build', 's']
        """
        lines = [
            f"{'length':>6}  {'states':>8}  {'iterations':>10}  {'solve s':>10}  {'build s':>10}"
        ]
        for row in self.rows:
            lines.append(
                f"{row.length:>6}  {row.n_states:>8}  {row.median_iterations:>10g}  "
                f"{row.median_seconds:>10.4f}  {row.median_build_seconds:>10.4f}"
            )
        return lines


def scaling_study(
    world: MDP,
    *,
    max_goals: int = 10,
    repeats: int = 5,
    rng: np.random.Generator | int = 0,
    method: str = "vi",
    tol: float = 1e-8,
    callback: Callable[[Progress], Any] | None = None,
) -> ScalingResult:
    """Time the solution of sequential tasks of length ``1, ..., max_goals`` on ``world``.

    For each length ``L`` draws ``repeats`` goal sequences of ``L`` states, each goal uniform
    over the ``S`` states of ``world`` and independent (so a sequence may repeat a goal),
    builds each task with :func:`mdpkit.worlds.sequential` and solves it with ``method``.
    Value iteration (the default, the handout's planner) costs ``O(L * (nnz(P) + S*A))`` per
    sweep, so the whole study costs about ``repeats * K^2 / 2`` sweeps of the base world
    times the iterations.

    Parameters
    ----------
    world : MDP
        The base world, e.g. ``mdpkit.worlds.lab("deterministic")``.
    max_goals : int
        Longest task length ``K >= 1``.
    repeats : int
        Random goal sequences per length ``R >= 1``; the report is the median.
    rng : numpy.random.Generator or int
        Source of the goal sequences (default seed 0).
    method : str
        A key of the planning method table :data:`mdpkit.planning.METHODS` (``'vi'``,
        ``'pi'``, ...) or the planner's function name (``'value_iteration'``, ...); see
        :func:`planners`.
    tol : float
        Tolerance passed to the planner.
    callback : callable, optional
        ``callback(info)`` with a :class:`mdpkit.Progress` after each solve:
        ``info.iteration`` solves done of ``info.total = repeats * max_goals``, and the
        solved task's ``value`` and ``policy``; returning ``True`` stops the study after the
        current length.

    Returns
    -------
    ScalingResult

    Raises
    ------
    ValidationError
        On a bad argument.

    Examples
    --------
    >>> from mdpkit import worlds
    >>> result = scaling_study(worlds.lab("deterministic"), max_goals=3, repeats=2)
    >>> result.lengths.tolist(), result.n_states.tolist()
    ([1, 2, 3], [16, 32, 48])
    """
    require_mdp(world, "world")
    K = integer(max_goals, "max_goals")
    R = integer(repeats, "repeats")
    table = planners()
    planner = table[choice(method, "method", table)]
    tol = positive(tol, "tol")
    check_callback(callback)
    gen = as_generator(rng)
    S = world.n_states
    rows = []
    name = ""
    begin = time.perf_counter()
    stop = False
    for length in range(1, K + 1):
        goals, iterations, seconds, builds = [], [], [], []
        for rep in range(R):
            g = tuple(int(x) for x in gen.integers(0, S, size=length))
            start = time.perf_counter()
            task = sequential(world, g)
            builds.append(time.perf_counter() - start)
            sol = planner(task, tol=tol)
            name = sol.method
            goals.append(g)
            iterations.append(sol.iterations)
            seconds.append(sol.seconds)
            info = Progress(
                method="scaling_study",
                iteration=(length - 1) * R + rep + 1,
                total=K * R,
                seconds=time.perf_counter() - begin,
                value=sol.V,
                policy=sol.policy,
            )
            stop = notify(callback, info) or stop
        rows.append(
            ScalingRow(
                length=length,
                n_states=task.n_states,
                nnz=task.nnz,
                goals=tuple(goals),
                iterations=tuple(iterations),
                seconds=tuple(seconds),
                build_seconds=tuple(builds),
            )
        )
        if stop:
            break
    return ScalingResult(rows=tuple(rows), method=name, repeats=R, base_states=S)
