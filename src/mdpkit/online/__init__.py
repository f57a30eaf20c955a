"""Online POMDP planning from a generative model: POMCP and AR-DESPOT on particle beliefs.

* :class:`GenerativePOMDP` — the simulator protocol; :class:`CompiledSimulator` — its
  compiled (numba) form, which the built-in worlds
  (``mdpkit.worlds.rocksample(n, k, generative=True)``, ``mdpkit.worlds.tag(generative=True)``)
  and every explicit :class:`~mdpkit.POMDP` (through :func:`as_simulator`) provide;
* :class:`ParticleBelief`, :func:`update_particles` — weighted particle beliefs;
* :class:`POMCP` (Silver & Veness 2010) and :class:`DESPOT` (AR-DESPOT, Ye et al. 2017);
* :func:`run_online` — episodes of a planner, scored as
  :func:`~mdpkit.evaluate_pomdp_policy` scores an offline policy.
"""

from __future__ import annotations

from mdpkit.online._tree import OnlinePlanner, PlanStep
from mdpkit.online.despot import DESPOT
from mdpkit.online.generative import (
    CompiledSimulator,
    GenerativePOMDP,
    PythonSimulator,
    as_simulator,
)
from mdpkit.online.particles import (
    ParticleBelief,
    ParticleDeprivation,
    initial_particles,
    update_particles,
)
from mdpkit.online.pomcp import POMCP
from mdpkit.online.run import PLANNERS, as_planner, run_online

__all__ = [
    "CompiledSimulator",
    "DESPOT",
    "GenerativePOMDP",
    "OnlinePlanner",
    "PLANNERS",
    "POMCP",
    "ParticleBelief",
    "ParticleDeprivation",
    "PlanStep",
    "PythonSimulator",
    "as_planner",
    "as_simulator",
    "initial_particles",
    "run_online",
    "update_particles",
]
