"""Fixtures for the inverse-RL tests: the solved lab worlds, goal states, tie-aware checks."""

from __future__ import annotations

import numpy as np
import pytest

import mdpkit
from mdpkit import worlds

#: Two actions whose ``Q`` differ by less than this count as tied.
TIE_TOL = 1e-7


@pytest.fixture(scope="session")
def solved():
    """``name -> (mdp, Solution)`` for the four lab worlds, solved once per session."""
    out = {}
    for name in worlds.LAB_WORLDS:
        m = worlds.lab(name)
        out[name] = (m, mdpkit.policy_iteration(m))
    return out


@pytest.fixture(scope="session")
def tie():
    """The tolerance under which two ``Q`` values count as tied."""
    return TIE_TOL


@pytest.fixture(scope="session")
def goal_state():
    """``goal_state(mdp)``: the state index of the grid's single ``G`` cell."""

    def find(mdp) -> int:
        (cell,) = mdp.geometry.cells_of("G")
        return mdp.geometry.state_at(*cell)

    return find


@pytest.fixture(scope="session")
def optimal_sets():
    """``optimal_sets(Q)``: ``(S, A)`` booleans, which actions are optimal within the tolerance."""

    def best(Q) -> np.ndarray:
        return Q >= Q.max(axis=1, keepdims=True) - TIE_TOL

    return best
