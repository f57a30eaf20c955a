"""Value iteration (span and sup-norm rules) and Gauss-Seidel (planning/value_iteration.py)."""

from __future__ import annotations

import time
import warnings

import numpy as np
import pytest

import mdpkit
from mdpkit import ConvergenceWarning, MDP, MDPKitError, worlds
from mdpkit.errors import SolverError
from mdpkit.planning import gauss_seidel, q_values, row_max
from mdpkit.testing import random_mdp


def test_supnorm_rule_is_the_handouts_eq5_loop(lab_world):
    # the plain loop, written out independently with scipy: same sweeps, same values
    _, m = lab_world
    V, k, g = np.zeros(m.n_states), 0, m.gamma
    while True:
        V_new = row_max(q_values(m, V))
        delta = np.max(np.abs(V_new - V))
        V, k = V_new, k + 1
        if g / (1 - g) * delta < 1e-8:
            break
    sol = mdpkit.value_iteration(m, stopping="supnorm")
    assert sol.iterations == k == 418
    np.testing.assert_allclose(sol.V, V, rtol=0, atol=1e-13)
    assert sol.error_bound == pytest.approx(g / (1 - g) * delta)


def test_span_rule_needs_far_fewer_sweeps_and_is_certified(oracle):
    m = random_mdp(300, 4, 4, 1, gamma=0.95)
    V_star, _ = oracle.optimum(m)
    span = mdpkit.value_iteration(m, tol=1e-8)
    sup = mdpkit.value_iteration(m, tol=1e-8, stopping="supnorm")
    assert span.iterations * 5 < sup.iterations
    for sol in (span, sup):
        assert np.max(np.abs(sol.V - V_star)) <= sol.error_bound + 1e-12 <= 1e-8 + 1e-12


def test_gauss_seidel_is_certified_and_sweeps_in_place(oracle):
    # a chain 0 <- 1 <- 2 <- ... into an absorbing zero-reward state 0, reward 1 for 1 -> 0:
    # in state order one in-place sweep is exact, value iteration needs S sweeps
    S = 50
    P = np.zeros((S, 1, S))
    P[0, 0, 0] = 1.0
    for x in range(1, S):
        P[x, 0, x - 1] = 1.0
    r = np.zeros((S, 1))
    r[1, 0] = 1.0
    m = MDP(P, r, 0.9)
    sol = gauss_seidel(m, tol=1e-10)
    V_star, _ = oracle.optimum(m)
    assert np.max(np.abs(sol.V - V_star)) <= sol.error_bound + 1e-12 and sol.error_bound <= 1e-10
    assert sol.iterations < mdpkit.value_iteration(m, tol=1e-10).iterations


def test_max_iter_reports_non_convergence_once():
    m = worlds.lab("stochastic")
    for fn in (mdpkit.value_iteration, gauss_seidel):
        with pytest.warns(ConvergenceWarning, match="max_iter=3") as record:
            sol = fn(m, max_iter=3)
        assert len(record) == 1
        assert not sol.converged and sol.iterations == 3 and sol.error_bound > 1e-8
        # even unconverged, the bound is certified
        V_star = mdpkit.policy_iteration(m).V
        assert np.max(np.abs(sol.V - V_star)) <= sol.error_bound


def test_callback_progress_and_early_stop():
    seen = []

    def cb(info):
        seen.append(info)
        assert not info.value.flags.writeable
        return info.iteration == 2

    with pytest.warns(ConvergenceWarning, match="the callback"):
        sol = mdpkit.value_iteration(worlds.lab("stochastic"), callback=cb)
    assert sol.iterations == 2 and [i.iteration for i in seen] == [1, 2]
    assert seen[0].residual == pytest.approx(1.0) and np.isfinite(seen[0].error_bound)
    with pytest.raises(MDPKitError, match="callback must be callable"):
        mdpkit.value_iteration(worlds.lab("stochastic"), callback=3)


@pytest.mark.parametrize("fn", [mdpkit.value_iteration, gauss_seidel])
def test_non_finite_start_is_refused(fn):
    m = worlds.lab("deterministic")
    V0 = np.zeros(16)
    V0[3] = np.nan
    with pytest.raises(MDPKitError, match=r"V0\[3\] is nan, expected a finite number"):
        fn(m, V0=V0)
    V0[3] = np.inf
    with pytest.raises(MDPKitError, match=r"V0\[3\] is inf"):
        fn(m, V0=V0)


@pytest.mark.parametrize("key", ["vi", "gs", "mpi", "pi"])
def test_overflowing_rewards_stop_at_once(key):
    m = worlds.lab("deterministic")
    huge = m.with_reward(np.full((16, 5), 1.7e308))
    start = time.perf_counter()
    with pytest.raises(SolverError, match="non-finite"):
        mdpkit.solve(huge, key, max_iter=1_000_000)
    assert time.perf_counter() - start < 5.0


def test_span_rule_default_converges_without_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert mdpkit.value_iteration(worlds.lab("soft_obstacle")).converged


def test_stopping_must_be_a_known_rule():
    with pytest.raises(MDPKitError, match="stopping must be one of span, supnorm; got 'l2'"):
        mdpkit.value_iteration(worlds.lab("stochastic"), stopping="l2")
