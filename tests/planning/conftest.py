"""Independent dense oracles for the planning tests."""

from __future__ import annotations

import numpy as np
import pytest

from mdpkit import MDP


def dense_exact(m: MDP, policy) -> np.ndarray:
    """Independent oracle: dense (I - gamma P_pi)^-1 r_pi with numpy."""
    P = m.dense_P()
    S, A = m.n_states, m.n_actions
    pi = np.eye(A)[policy] if np.ndim(policy) == 1 else np.asarray(policy)
    P_pi = np.einsum("xa,xay->xy", pi, P)
    r_pi = (pi * m.r).sum(axis=1)
    return np.linalg.solve(np.eye(S) - m.gamma * P_pi, r_pi)


def dense_optimum(m: MDP) -> tuple[np.ndarray, np.ndarray]:
    """``(V*, Q*)`` by dense policy iteration with numpy solves (exact to round-off)."""
    P = m.dense_P()
    S = m.n_states
    pol = np.zeros(S, dtype=int)
    for _ in range(10_000):
        V = dense_exact(m, pol)
        Q = m.r + m.gamma * np.einsum("xay,y->xa", P, V)
        better = Q.max(axis=1) > Q[np.arange(S), pol] + 1e-12
        if not better.any():
            return V, Q
        pol = np.where(better, Q.argmax(axis=1), pol)
    raise AssertionError("dense policy iteration did not stop")


class Oracle:
    """The dense oracles, handed to tests as the ``oracle`` fixture."""

    exact = staticmethod(dense_exact)
    optimum = staticmethod(dense_optimum)


@pytest.fixture(scope="session")
def oracle() -> type[Oracle]:
    """Dense numpy oracles: ``oracle.exact(m, policy)`` and ``oracle.optimum(m)``."""
    return Oracle
