"""The solver's budgets and the soundness of its bracket when a stage stops unconverged."""

from __future__ import annotations

import time
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import mdpkit
from mdpkit.errors import ConvergenceWarning
from mdpkit.pomdp import blind_lower_bound, qmdp_upper_bound, solve_pomdp


def frozen_chain(S: int, gamma: float) -> mdpkit.POMDP:
    """Identity T, ``r[x] = x``, one uninformative observation: V*(b0) = mean x / (1-g)."""
    P = np.zeros((S, 1, S))
    P[np.arange(S), 0, np.arange(S)] = 1.0
    r = np.arange(S, dtype=float)[:, None]
    return mdpkit.POMDP(mdpkit.MDP(P, r, gamma), np.ones((S, 1, 1)))


def quiet(pomdp: mdpkit.POMDP, **kw: object) -> mdpkit.POMDPSolution:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        return solve_pomdp(pomdp, **kw)


@pytest.mark.parametrize("max_seconds", [1e-9, 1.0, 5.0])
def test_the_crafted_bracket_is_sound_at_every_budget(max_seconds):
    # issue 25: value 15000000.0079 > upper 14999999.5553 with converged=True, in 27 s
    p = frozen_chain(4, 0.9999999)
    exact = 1.5 / (1.0 - p.gamma)
    quiet(frozen_chain(4, 0.9), max_backups=1)  # compile the kernels first (a fresh clone)
    start = time.perf_counter()
    sol = quiet(p, max_seconds=max_seconds)
    assert time.perf_counter() - start <= max_seconds + 2.0
    assert sol.value <= exact * (1 + 1e-12) and sol.upper >= exact * (1 - 1e-12)
    assert sol.value <= sol.upper
    if sol.converged:
        assert sol.upper - sol.value <= 1e-3 * abs(sol.upper)


def test_an_unconverged_qmdp_carries_its_error_bound():
    # S above the LU limit and gamma near 1: the value iteration stops at its sweep cap
    p = frozen_chain(2_100, 0.9999999)
    Q = qmdp_upper_bound(p)
    assert np.all(Q[0] >= np.arange(2_100) / (1.0 - p.gamma))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**32 - 1),
    S=st.integers(1, 5),
    A=st.integers(1, 3),
    Z=st.integers(1, 3),
    gamma=st.sampled_from([0.0, 0.3, 0.99, 0.999999, 0.9999999]),
)
def test_the_bracket_holds_exact_bounds_on_random_models(seed, S, A, Z, gamma):
    # independent exact bounds at b0: the blind policies (LU solves) below V*, the fully
    # observed MDP's V* (policy iteration, exact evaluation) above it
    rng = np.random.default_rng(seed)
    P = rng.random((S, A, S)) ** 3
    P /= P.sum(axis=2, keepdims=True)
    O = rng.random((S, A, Z)) ** 3 + 1e-3
    O /= O.sum(axis=2, keepdims=True)
    r = rng.normal(size=(S, A)) * 10.0 ** int(rng.integers(-2, 3))
    p = mdpkit.POMDP(mdpkit.MDP(P, r, gamma), O)
    sol = quiet(p, max_backups=40, max_seconds=20)
    b0 = p.start
    scale = 1e-9 * (1.0 + float(np.abs(r).max()) / (1.0 - gamma))
    blind = float((blind_lower_bound(p) @ b0).max())
    with warnings.catch_warnings():
        # a stable policy evaluated by LU is exact, even where gamma near 1 leaves the
        # certifying sweeps' bound above this tiny tol
        warnings.simplefilter("ignore", ConvergenceWarning)
        full = float(b0 @ mdpkit.policy_iteration(p.mdp, tol=1e-12 * scale).V)
    assert sol.value <= sol.upper + scale
    assert sol.value <= full + scale
    assert sol.upper >= blind - scale
    if sol.converged:
        assert sol.upper - sol.value <= max(1e-3 * abs(sol.upper), 1e-6) + scale


def test_max_backups_binds_the_same_with_or_without_max_seconds(tiger):
    runs = [
        quiet(tiger, max_backups=60, rtol=0, atol=0, **kw)
        for kw in ({}, {"max_seconds": 1000.0}, {"max_seconds": 30.0})
    ]
    for sol in runs:
        assert sol.backups == 60 and sol.message == "stopped at max_backups=60"
        np.testing.assert_array_equal(sol.alphas, runs[0].alphas)
        np.testing.assert_array_equal(sol.beliefs.toarray(), runs[0].beliefs.toarray())
        assert (sol.value, sol.upper, sol.fib) == (runs[0].value, runs[0].upper, runs[0].fib)


def test_a_run_that_converges_does_not_depend_on_the_clock(tiger):
    # issue 25: max_backups=2**70, max_seconds=3 gave 1,006 backups once and 712 thrice
    quiet(tiger, max_backups=5)  # load the compiled kernels
    runs = [solve_pomdp(tiger, max_backups=2**70, max_seconds=s) for s in (30.0, 60.0, 3.0)]
    assert all(s.converged for s in runs)
    assert len({(s.backups, s.value, s.upper) for s in runs}) == 1


@pytest.mark.parametrize("max_seconds", [1e-9, 0.3])
def test_the_deadline_counts_the_set_up(max_seconds):
    # S above the LU limit: QMDP sweeps, 2,100 blind LU solves, FIB sweeps, then the search
    p = frozen_chain(2_100, 0.9999999)
    quiet(p, max_backups=1)  # load the compiled kernels
    start = time.perf_counter()
    sol = quiet(p, max_seconds=max_seconds)
    assert time.perf_counter() - start <= max_seconds + 0.5
    assert "max_seconds" in sol.message and sol.value <= sol.upper
    assert sol.value <= 1049.5 / (1.0 - p.gamma) <= sol.upper * (1 + 1e-12)


def test_a_momdp_stopped_before_its_search_builds_no_search_arrays():
    from mdpkit.pomdp import _factored

    p = mdpkit.worlds.rocksample(4, 4)
    assert p.factor is not None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        sol = solve_pomdp(p, max_seconds=1e-9)
    assert sol.value <= sol.upper and "during the" in sol.message
    assert _factored._CACHE.get(p) is None
