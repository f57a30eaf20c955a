"""Fixtures of the learning tests: exact answers of the lab worlds, fixed policies, random MDPs.

Sample budgets and tolerances used by the tests (max-norm errors after 2 000 000 samples,
default settings, fixed seeds; lab values lie in [-1, 20], random-MDP values in [0, 10]):

=================  ==================================================
learner            tolerance
=================  ==================================================
TD(0)              0.1 (optimal, uniform policy), 0.25 (arbitrary)
TD(lambda=0.8)     0.15 (optimal), 0.1 (uniform), 0.35 (arbitrary)
Q-learning         0.12
RTDP               0.06 (deterministic world: 1e-9)
=================  ==================================================
"""

from __future__ import annotations

import functools
from types import SimpleNamespace

import numpy as np
import pytest

from mdpkit import MDP, policy_iteration, worlds

TIE_TOL = 1e-6


@functools.cache
def _solved(name: str):
    mdp = worlds.lab(name)
    return mdp, policy_iteration(mdp)


@functools.cache
def _random_mdp(seed: int, S: int = 12, A: int = 3, k: int = 3, gamma: float = 0.9) -> MDP:
    gen = np.random.default_rng(seed)
    P = np.zeros((S, A, S))
    for x in range(S):
        for a in range(A):
            ys = gen.choice(S, size=k, replace=False)
            P[x, a, ys] = gen.dirichlet(np.ones(k))
    return MDP(P, gen.random((S, A)), gamma)


def _arbitrary_policy(mdp: MDP, seed: int = 5) -> np.ndarray:
    pol = np.random.default_rng(seed).integers(0, mdp.n_actions - 1, mdp.n_states)
    pol[-1] = mdp.n_actions - 1
    return pol


def _uniform_policy(mdp: MDP) -> np.ndarray:
    return np.full((mdp.n_states, mdp.n_actions), 1.0 / mdp.n_actions)


def _gaps(sol) -> np.ndarray:
    d = sol.V[:, None] - sol.Q
    return np.where(d > TIE_TOL, d, np.inf).min(axis=1)


def _value_optimal(sol, policy, slack=TIE_TOL) -> np.ndarray:
    return sol.Q[np.arange(sol.V.size), policy] >= sol.V - slack


@pytest.fixture(scope="session")
def h():
    """Return the shared test helpers.

    ``solved(name) -> (mdp, Solution)``, ``random_mdp(seed)`` (12 states, 3 actions,
    3 successors per pair, rewards in [0, 1), gamma 0.9), ``arbitrary_policy(mdp)`` (random
    moves, NoOp in the last state), ``uniform_policy(mdp)``, ``gaps(sol)`` (per state, V* minus
    the best strictly suboptimal Q*), ``value_optimal(sol, policy, slack)`` (per state,
    Q*(x, policy(x)) >= V*(x) - slack: tied actions count as optimal).
    """
    return SimpleNamespace(
        solved=_solved,
        random_mdp=_random_mdp,
        arbitrary_policy=_arbitrary_policy,
        uniform_policy=_uniform_policy,
        gaps=_gaps,
        value_optimal=_value_optimal,
        TIE_TOL=TIE_TOL,
    )
