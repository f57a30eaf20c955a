"""Models shared by the POMDP tests: tiger built by hand, random POMDPs, the data files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import mdpkit

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "pomdp"


def make_tiger(gamma: float = 0.95) -> mdpkit.POMDP:
    """The tiger problem (Kaelbling, Littman & Cassandra 1998), as in ``tiger.95.POMDP``.

    States tiger-left, tiger-right; actions listen, open-left, open-right; listening is
    right with probability 0.85; opening a door resets the problem.
    """
    T = np.zeros((2, 3, 2))
    T[:, 0, :] = np.eye(2)
    T[:, 1:, :] = 0.5
    O = np.full((2, 3, 2), 0.5)
    O[:, 0, :] = [[0.85, 0.15], [0.15, 0.85]]
    r = np.array([[-1.0, -100.0, 10.0], [-1.0, 10.0, -100.0]])
    mdp = mdpkit.MDP(
        T,
        r,
        gamma,
        state_labels=["tiger-left", "tiger-right"],
        action_labels=["listen", "open-left", "open-right"],
    )
    return mdpkit.POMDP(mdp, O, observation_labels=["tiger-left", "tiger-right"])


def random_pomdp(
    rng: np.random.Generator, S: int, A: int, Z: int, *, sparsity: float = 0.4, gamma: float = 0.9
) -> mdpkit.POMDP:
    """A random POMDP with some zero transition and observation probabilities."""
    P = rng.random((S, A, S)) * (rng.random((S, A, S)) > sparsity)
    P[np.arange(S), :, np.arange(S)] += 0.05
    P /= P.sum(axis=2, keepdims=True)
    O = rng.random((S, A, Z)) * (rng.random((S, A, Z)) > sparsity)
    O[:, :, 0] += 0.01
    O /= O.sum(axis=2, keepdims=True)
    r = rng.normal(size=(S, A))
    return mdpkit.POMDP(mdpkit.MDP(P, r, gamma), O)


def read(name: str) -> mdpkit.POMDP:
    """A model of ``shared/data/pomdp`` by file name; skips when the folder is absent."""
    path = DATA / name
    if not path.is_file():
        pytest.skip(f"shared POMDP data file not found: {path}")
    return mdpkit.io.read_pomdp(path)


@pytest.fixture
def tiger() -> mdpkit.POMDP:
    return make_tiger()


@pytest.fixture(scope="session")
def make_random():
    """``make_random(rng, S, A, Z, ...)`` -> a random POMDP (see :func:`random_pomdp`)."""
    return random_pomdp


@pytest.fixture(scope="session")
def data():
    """``data(name)`` -> the POMDP of a shared data file (skips when it is absent)."""
    return read


@pytest.fixture(scope="session")
def lab_pomdp() -> mdpkit.POMDP:
    return mdpkit.worlds.lab_pomdp()
