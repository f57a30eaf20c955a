"""The numpy kernels of small models agree with the compiled ones (planning/_numpy.py, _backend.py).

Every planner runs twice on the same model, once on each kernel module (the threshold
``COMPILE_MIN_STATES`` moved above or below the model's size): V and Q agree to 1e-12, and
iteration counts and actions are equal, except where a value lies within 1e-12 of ``tol``
or of the tie tolerance (where round-off may decide either way).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mdpkit import planning, worlds
from mdpkit.planning import TIE_TOL, _backend, _numba, _numpy
from mdpkit.planning.evaluation import solve_krylov
from mdpkit.planning.kernels import policy_model
from mdpkit.testing import random_mdp

NEAR = 1e-12

#: ``name -> run(mdp)`` of every planner and option that reaches a different kernel.
PLANNERS = {
    "vi": lambda m: planning.value_iteration(m),
    "vi-supnorm": lambda m: planning.value_iteration(m, stopping="supnorm"),
    "gs": lambda m: planning.gauss_seidel(m),
    "pi": lambda m: planning.policy_iteration(m),
    "mpi": lambda m: planning.modified_policy_iteration(m),
    "mpi-jacobi": lambda m: planning.modified_policy_iteration(m, evaluation="jacobi"),
    "mpi-gs": lambda m: planning.modified_policy_iteration(m, evaluation="gauss_seidel"),
}


def on(kernels: str, monkeypatch: pytest.MonkeyPatch, fn, *args):
    """``fn(*args)`` with every model on the ``'numpy'`` or the ``'numba'`` kernels."""
    with monkeypatch.context() as mp:
        mp.setattr(_backend, "COMPILE_MIN_STATES", 10**12 if kernels == "numpy" else 0)
        return fn(*args)


def assert_same_actions(a: np.ndarray, b: np.ndarray, Q: np.ndarray) -> None:
    """Equal actions, except between actions whose Q differ by at most TIE_TOL + 1e-12."""
    differ = np.flatnonzero(a != b)
    gaps = np.abs(Q[differ, a[differ]] - Q[differ, b[differ]])
    assert np.all(gaps <= TIE_TOL + NEAR), differ


def assert_agree(x, y, tol: float = 1e-8) -> None:
    """Two solutions of one model, from the two kernel modules, agree."""
    np.testing.assert_allclose(x.V, y.V, rtol=0, atol=NEAR)
    np.testing.assert_allclose(x.Q, y.Q, rtol=0, atol=NEAR)
    if abs(x.error_bound - tol) > NEAR and abs(y.error_bound - tol) > NEAR:
        assert x.iterations == y.iterations
        assert x.sweeps == y.sweeps
    assert_same_actions(np.asarray(x.policy), np.asarray(y.policy), x.Q)


def test_the_switch_is_one_threshold(monkeypatch):
    assert _backend.kernels(_backend.COMPILE_MIN_STATES - 1) is _numpy
    assert _backend.kernels(_backend.COMPILE_MIN_STATES) is _numba
    assert set(_numpy.__all__) <= set(_numba.__all__)
    assert _numpy.GS_BLOCKS == _numba.GS_BLOCKS


@pytest.mark.parametrize("name", sorted(PLANNERS))
@pytest.mark.parametrize("world", worlds.LAB_WORLDS)
def test_lab_worlds_agree(world, name, monkeypatch):
    m = worlds.lab(world)
    x = on("numpy", monkeypatch, PLANNERS[name], m)
    y = on("numba", monkeypatch, PLANNERS[name], m)
    assert_agree(x, y)


def test_sequential_task_agrees(monkeypatch):
    m = worlds.sequential(worlds.lab("stochastic"), [9, 15])
    for name in ("vi", "mpi", "gs"):
        assert_agree(
            on("numpy", monkeypatch, PLANNERS[name], m), on("numba", monkeypatch, PLANNERS[name], m)
        )


@settings(max_examples=25, deadline=None)
@given(
    S=st.integers(1, 30),
    A=st.integers(1, 4),
    k=st.integers(1, 5),
    gamma=st.sampled_from([0.0, 0.5, 0.9, 0.99]),
    seed=st.integers(0, 2**32 - 1),
    name=st.sampled_from(sorted(PLANNERS)),
)
def test_random_models_agree(S, A, k, gamma, seed, name):
    m = random_mdp(S, A, k, seed, gamma=gamma)
    mp = pytest.MonkeyPatch()
    try:
        x = on("numpy", mp, PLANNERS[name], m)
        y = on("numba", mp, PLANNERS[name], m)
    finally:
        mp.undo()
    assert_agree(x, y)


@pytest.mark.parametrize("world", worlds.LAB_WORLDS)
def test_average_reward_and_finite_horizon_agree(world, monkeypatch):
    m = worlds.lab(world)
    a = on("numpy", monkeypatch, planning.relative_value_iteration, m)
    b = on("numba", monkeypatch, planning.relative_value_iteration, m)
    np.testing.assert_allclose(a.V, b.V, rtol=0, atol=NEAR)
    assert a.iterations == b.iterations and a.gain == pytest.approx(b.gain, abs=NEAR)
    f = on("numpy", monkeypatch, planning.finite_horizon, m, 40)
    g = on("numba", monkeypatch, planning.finite_horizon, m, 40)
    np.testing.assert_allclose(f.V, g.V, rtol=0, atol=NEAR)
    np.testing.assert_array_equal(f.policy, g.policy)


def test_q_values_and_the_krylov_preconditioner_agree(monkeypatch):
    m = random_mdp(40, 3, 4, 7, gamma=0.9)
    V = np.random.default_rng(1).normal(size=m.n_states)
    qa = on("numpy", monkeypatch, planning.q_values, m, V)
    qb = on("numba", monkeypatch, planning.q_values, m, V)
    np.testing.assert_allclose(qa, qb, rtol=0, atol=NEAR)
    P_pi, r_pi = policy_model(m, np.zeros(m.n_states, dtype=np.int64))
    va, na = on("numpy", monkeypatch, solve_krylov, P_pi, r_pi, m.gamma, None, 1e-12)
    vb, nb = on("numba", monkeypatch, solve_krylov, P_pi, r_pi, m.gamma, None, 1e-12)
    exact = np.linalg.solve(np.eye(m.n_states) - m.gamma * P_pi.toarray(), r_pi)
    np.testing.assert_allclose(va, exact, rtol=0, atol=1e-9)
    np.testing.assert_allclose(va, vb, rtol=0, atol=NEAR)
    assert na == nb


def test_non_finite_iterates_are_counted_alike():
    m = random_mdp(6, 2, 3, 3, gamma=0.9)
    P = m.P
    r = np.ascontiguousarray(m.r).reshape(-1)
    V = np.array([1.0, np.inf, 0.0, -np.inf, 2.0, 3.0])
    out = []
    for module in (_numpy, _numba):
        W = np.empty(6)
        pol = np.empty(6, dtype=np.int64)
        stats = module.bellman_sweep_stats(P.indptr, P.indices, P.data, r, 0.9, V, 2, W, pol)
        out.append((stats[2], W.copy(), pol.copy()))
    assert out[0][0] == out[1][0] > 0
    np.testing.assert_array_equal(out[0][1], out[1][1])
    np.testing.assert_array_equal(out[0][2], out[1][2])
