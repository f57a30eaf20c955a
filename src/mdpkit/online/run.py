"""``run_online``: episodes of an online planner on a model or simulator."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

import numpy as np

from mdpkit._progress import progress
from mdpkit._validate import as_generator, choice, integer, positive
from mdpkit.errors import ValidationError
from mdpkit.online._tree import OnlinePlanner
from mdpkit.online.despot import DESPOT
from mdpkit.online.generative import as_simulator
from mdpkit.online.particles import initial_particles, update_particles
from mdpkit.online.pomcp import POMCP

if TYPE_CHECKING:
    from mdpkit.pomdp.evaluate import POMDPEvaluation

__all__ = ["PLANNERS", "as_planner", "run_online"]

#: The planners ``run_online`` builds from a name (default configuration).
PLANNERS: dict[str, type[OnlinePlanner]] = {"pomcp": POMCP, "despot": DESPOT}


def as_planner(planner: Any) -> OnlinePlanner:
    """A configured planner: an :class:`OnlinePlanner` as is, or one of :data:`PLANNERS` by name."""
    if isinstance(planner, OnlinePlanner):
        return planner
    if isinstance(planner, str):
        return PLANNERS[choice(planner, "planner", tuple(PLANNERS))]()
    raise ValidationError(
        f"planner must be 'pomcp', 'despot' or an OnlinePlanner, got {type(planner).__name__}"
    )


def run_online(
    model: Any,
    planner: Any,
    *,
    n_episodes: int,
    horizon: int,
    seconds_per_step: float | None = None,
    n_simulations: int | None = None,
    rng: Any,
    progress_bar: bool | None = None,
) -> POMDPEvaluation:
    r"""Run ``n_episodes`` episodes of an online planner and score them.

    Each episode draws a hidden state from the initial distribution and a particle belief
    of ``planner.n_particles`` states; at every step the planner searches from the belief
    (within ``seconds_per_step`` and/or ``n_simulations``, else its own budget), the
    simulator steps the hidden state, and the belief is updated from the observation
    (:func:`~mdpkit.online.update_particles`). An episode ends at ``horizon`` steps or when
    the simulator reports ``done``. The score is :math:`\sum_{t<H}\gamma^t r_t`.

    Parameters
    ----------
    model : POMDP, CompiledSimulator or GenerativePOMDP
        See :func:`~mdpkit.online.as_simulator`.
    planner : "pomcp", "despot" or OnlinePlanner
    n_episodes, horizon : int
    seconds_per_step : float, optional
        Wall-clock budget of each planning step.
    n_simulations : int, optional
        Simulations (POMCP) or trials (DESPOT) per step; deterministic for a given ``rng``.
    rng : numpy.random.Generator or int
    progress_bar : bool, optional
        Draw a progress bar (default: on a terminal).

    Returns
    -------
    POMDPEvaluation
        ``.mean``, ``.std``, ``.sem``, ``.success_rate`` (episodes ending in a goal or
        ``done``), ``.seconds_per_step``, ``.simulations_per_step``.

    Raises
    ------
    MDPKitError
        If the simulator returns a state or observation out of range or a non-finite
        reward (the message names the step).
    """
    from mdpkit.pomdp.evaluate import POMDPEvaluation

    sim = as_simulator(model)
    plan = as_planner(planner)
    N, H = integer(n_episodes, "n_episodes"), integer(horizon, "horizon")
    budget_s = None if seconds_per_step is None else positive(seconds_per_step, "seconds_per_step")
    budget_n = None if n_simulations is None else integer(n_simulations, "n_simulations")
    gen = as_generator(rng)
    returns = np.zeros(N)
    reached = np.zeros(N, dtype=bool)
    steps = 0
    plan_seconds = 0.0
    sims = 0
    t0 = time.perf_counter()
    with progress(N, f"{plan.name} episodes", enabled=progress_bar) as advance:
        for ep in range(N):
            s = sim.initial_state(gen)
            belief = initial_particles(sim, plan.n_particles, gen)
            disc = 1.0
            for _ in range(H):
                step = plan.plan(sim, belief, gen, n_simulations=budget_n, seconds=budget_s)
                steps += 1
                plan_seconds += step.seconds
                sims += step.simulations
                s2, z, r, done = sim.sample(s, step.action, gen)
                returns[ep] += disc * r
                disc *= sim.discount
                s = s2
                if sim.goal is not None and sim.goal(s):
                    reached[ep] = True
                if done:
                    break
                belief = update_particles(
                    sim, belief, step.action, z, gen, method=plan.belief_update
                )
            advance(1)
    std = float(returns.std(ddof=1)) if N > 1 else 0.0
    has_goal = sim.goal is not None
    return POMDPEvaluation(
        mean=float(returns.mean()),
        std=std,
        sem=std / float(np.sqrt(N)),
        success_rate=float(reached.mean()) if has_goal else None,
        returns=returns,
        reached=reached if has_goal else None,
        n_episodes=N,
        horizon=H,
        goal_states=(),
        seconds=time.perf_counter() - t0,
        method=plan.name,
        seconds_per_step=plan_seconds / max(steps, 1),
        simulations_per_step=sims / max(steps, 1),
    )
