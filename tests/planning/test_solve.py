"""Every discounted method through ``solve`` (planning/solve.py).

Agreement with an exact dense solve, the certified error bound, the method table and its
error messages.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mdpkit
from mdpkit import MDPKitError, worlds
from mdpkit.planning import ALIASES, METHODS, auto_method, method_options, policy_optimal
from mdpkit.testing import random_mdp

ALL = sorted(METHODS)


@settings(max_examples=25, deadline=None)
@given(
    S=st.integers(1, 25),
    A=st.integers(1, 4),
    k=st.integers(1, 4),
    gamma=st.floats(0.0, 0.97),
    seed=st.integers(0, 2**31),
    tol=st.sampled_from([1e-4, 1e-6, 1e-8]),
)
def test_every_method_agrees_with_the_dense_optimum(S, A, k, gamma, seed, tol, oracle):
    m = random_mdp(S, A, k, seed, gamma=gamma)
    V_star, Q_star = oracle.optimum(m)
    for key in ALL:
        sol = mdpkit.solve(m, key, tol=tol)
        err = float(np.max(np.abs(sol.V - V_star)))
        assert sol.converged, key
        assert err <= sol.error_bound + 1e-12 and sol.error_bound <= tol, (key, err)
        # the returned policy is optimal (up to the tie rule at the resolution of tol)
        assert policy_optimal(Q_star, sol.policy, 4 * tol / max(1e-3, 1 - gamma)).all(), key


@pytest.mark.parametrize("key", ALL)
def test_every_method_on_the_lab_worlds(key, lab_world, oracle):
    _, m = lab_world
    V_star, _ = oracle.optimum(m)
    sol = mdpkit.solve(m, key)
    assert sol.converged and sol.method == METHODS[key].function_name
    assert np.max(np.abs(sol.V - V_star)) <= sol.error_bound + 1e-12 <= 1e-8 + 1e-12
    np.testing.assert_array_equal(sol.policy, mdpkit.policy_iteration(m).policy)
    assert not sol.V.flags.writeable and not sol.Q.flags.writeable
    assert sol.message and sol.iterations >= 1 and sol.seconds >= 0


def test_lp_equals_pi_on_random_models():
    for seed in range(5):
        m = random_mdp(60, 4, 3, seed, gamma=0.9)
        lp, pi = mdpkit.solve(m, "lp"), mdpkit.solve(m, "pi")
        np.testing.assert_array_equal(lp.policy, pi.policy)
        assert np.max(np.abs(lp.V - pi.V)) <= 2e-8


def test_auto_rule_is_recorded_and_documented():
    small = worlds.lab("stochastic")
    assert mdpkit.solve(small).method == "modified_policy_iteration"
    assert auto_method(small) == "mpi" and auto_method(small.with_gamma(0.9995)) == "pi"
    assert mdpkit.solve(small.with_gamma(0.9995)).method == "policy_iteration"
    big = random_mdp(3000, 3, 3, 0)
    assert auto_method(big) == "mpi"
    sol = mdpkit.solve(big, tol=1e-6)
    assert sol.method == "modified_policy_iteration" and sol.error_bound <= 1e-6


def test_long_names_are_aliases():
    m = worlds.lab("deterministic")
    for long, key in ALIASES.items():
        assert mdpkit.solve(m, long).method == METHODS[key].function_name


def test_unknown_method_and_options_list_the_valid_ones():
    m = worlds.lab("deterministic")
    with pytest.raises(MDPKitError, match=r"unknown method 'simplex'; valid: auto, vi, gs, pi"):
        mdpkit.solve(m, "simplex")
    with pytest.raises(MDPKitError, match=r"unknown option 'V0' for method 'pi'.*valid: policy0"):
        mdpkit.solve(m, "pi", V0=np.zeros(16))
    with pytest.raises(MDPKitError, match="unknown option 'n_eval' for method 'vi'"):
        mdpkit.solve(m, "vi", n_eval=3)
    with pytest.raises(MDPKitError, match="method must be a string"):
        mdpkit.solve(m, 3)
    assert "n_eval" in method_options("mpi") and "stopping" in method_options("vi")


@pytest.mark.parametrize("key", ALL)
@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"tol": 0}, "tol must be a finite number > 0, got 0"),
        ({"tol": -1.0}, "tol must be a finite number > 0, got -1.0"),
        ({"tol": "1e-3"}, "tol must be a real number, got '1e-3'"),
        ({"max_iter": 0}, "max_iter must be an integer >= 1, got 0"),
        ({"max_iter": 2.5}, "max_iter must be an integer >= 1, got 2.5"),
    ],
)
def test_bad_options_name_the_argument_and_value(key, options, message):
    with pytest.raises(MDPKitError, match=message):
        mdpkit.solve(worlds.lab("deterministic"), key, **options)


@pytest.mark.parametrize("key", ["auto", *ALL])
def test_gamma_one_is_refused_by_discounted_methods(key):
    m = worlds.lab("deterministic").with_gamma(1.0)
    with pytest.raises(MDPKitError, match="gamma = 1 is not supported"):
        mdpkit.solve(m, key)


@pytest.mark.parametrize("key", ALL)
def test_not_an_mdp_is_refused(key):
    with pytest.raises(MDPKitError, match="mdp must be an mdpkit.MDP, got dict"):
        METHODS[key]({})
    with pytest.raises(MDPKitError, match="mdp must be an mdpkit.MDP, got dict"):
        mdpkit.solve({}, key)
