"""Policy evaluation, and the behaviour VI and PI share on the lab worlds (planning/evaluation.py)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mdpkit
from mdpkit import MDP, ConvergenceWarning, MDPKitError, worlds
from mdpkit.planning import bellman_residual, greedy, policy_model, q_values
from mdpkit.testing import random_mdp


def test_two_state_chain_by_hand():
    # One action; x0 -> x1 w.p. p, x1 -> x0 w.p. q; reward 1 in x0. Solving the 2x2 system:
    # V0 = (1 - g(1-q)) / ((1 - g(1-p))(1 - g(1-q)) - g^2 p q), V1 = g q V0 / (1 - g(1-q)).
    p, q, g = 0.3, 0.6, 0.9
    P = np.array([[[1 - p, p]], [[q, 1 - q]]])
    m = MDP(P, np.array([[1.0], [0.0]]), g)
    V0 = (1 - g * (1 - q)) / ((1 - g * (1 - p)) * (1 - g * (1 - q)) - g * g * p * q)
    V1 = g * q * V0 / (1 - g * (1 - q))
    for method in ("exact", "iterative"):
        np.testing.assert_allclose(mdpkit.evaluate_policy(m, [0, 0], method), [V0, V1], atol=1e-8)


def test_exact_and_iterative_evaluation_agree(lab_world, rng, oracle):
    _, m = lab_world
    arbitrary = rng.integers(0, 5, m.n_states)
    stochastic = rng.dirichlet(np.ones(5), m.n_states)
    for pol in (arbitrary, stochastic, mdpkit.policy_iteration(m).policy):
        exact = mdpkit.evaluate_policy(m, pol)
        np.testing.assert_allclose(exact, oracle.exact(m, pol), atol=1e-10)
        it = mdpkit.evaluate_policy(m, pol, "iterative", tol=1e-9)
        assert np.max(np.abs(it - exact)) <= 1e-9


def test_greedy_actions_of_q_from_v_are_optimal(lab_world):
    _, m = lab_world
    sol = mdpkit.policy_iteration(m)
    Q = mdpkit.q_from_v(m, mdpkit.evaluate_policy(m, sol.policy))
    best = Q.max(axis=1)
    np.testing.assert_allclose(Q[np.arange(m.n_states), sol.policy], best, atol=1e-12)
    assert bellman_residual(m, sol.V) <= 1e-8


def test_vi_and_pi_agree_on_lab_worlds(lab_world):
    _, m = lab_world
    vi = mdpkit.value_iteration(m)
    pi = mdpkit.policy_iteration(m)
    assert vi.converged and pi.converged
    assert np.max(np.abs(vi.V - pi.V)) <= 1e-8  # the documented guarantee, not just 1e-6
    np.testing.assert_array_equal(vi.policy, pi.policy)
    assert pi.residual <= 1e-8 and vi.residual <= 1e-8
    assert vi.Q.shape == (m.n_states, 5) and vi.error_bound <= 1e-8


@settings(max_examples=60, deadline=None)
@given(
    S=st.integers(1, 30),
    A=st.integers(1, 4),
    k=st.integers(1, 4),
    gamma=st.floats(0.0, 0.97),
    seed=st.integers(0, 2**31),
)
def test_vi_and_pi_agree_on_random_sparse_mdps(S, A, k, gamma, seed, oracle):
    m = random_mdp(S, A, k, seed, gamma=gamma)
    vi = mdpkit.value_iteration(m)
    pi = mdpkit.policy_iteration(m)
    assert np.max(np.abs(vi.V - pi.V)) <= 1e-8
    np.testing.assert_array_equal(vi.policy, pi.policy)
    np.testing.assert_allclose(pi.V, oracle.exact(m, pi.policy), atol=1e-9)
    # no deterministic policy beats PI's anywhere (optimality by a one-step check)
    assert np.all(q_values(m, pi.V).max(axis=1) <= pi.V + 1e-9)


@settings(max_examples=30, deadline=None)
@given(S=st.integers(1, 20), A=st.integers(1, 4), seed=st.integers(0, 2**31))
def test_stochastic_policy_evaluation_matches_dense_oracle(S, A, seed, oracle):
    m = random_mdp(S, A, 3, seed)
    pol = np.random.default_rng(seed).dirichlet(np.ones(A), S)
    np.testing.assert_allclose(mdpkit.evaluate_policy(m, pol), oracle.exact(m, pol), atol=1e-9)
    P_pi, r_pi = policy_model(m, pol)
    np.testing.assert_allclose(P_pi.sum(axis=1), 1.0)


def test_vi_tolerance_bounds_the_error_to_the_exact_values():
    m = random_mdp(200, 4, 5, 3, gamma=0.99)
    exact = mdpkit.policy_iteration(m).V
    for tol in (1e-2, 1e-5, 1e-8):
        vi = mdpkit.value_iteration(m, tol=tol)
        assert np.max(np.abs(vi.V - exact)) <= tol


def test_ties_break_toward_the_lowest_action():
    Q = np.array([[1.0, 1.0, 0.0], [0.0, 2.0, 2.0 + 1e-12], [3.0, 2.0, 1.0]])
    assert greedy(Q).tolist() == [0, 2, 0]
    assert greedy(Q, 1e-9).tolist() == [0, 1, 0]
    # identical actions: every solver picks action 0
    P = np.ones((3, 3, 3)) / 3
    m = MDP(P, np.zeros((3, 3)), 0.9)
    for fn in (mdpkit.value_iteration, mdpkit.policy_iteration):
        assert fn(m).policy.tolist() == [0, 0, 0]


def test_max_iter_reports_non_convergence_with_a_warning():
    m = worlds.lab("stochastic")
    with pytest.warns(ConvergenceWarning, match="max_iter=5"):
        sol = mdpkit.value_iteration(m, max_iter=5)
    assert not sol.converged and sol.iterations == 5
    with pytest.warns(ConvergenceWarning):
        mdpkit.evaluate_policy(m, np.full(16, 4), "iterative", max_iter=3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert mdpkit.value_iteration(m).converged


def test_solution_summary_and_timings():
    sol = mdpkit.value_iteration(worlds.lab("deterministic"))
    text = sol.summary()
    assert "Running value iteration... Done." in text
    assert f"Total iterations: {sol.iterations}." in text
    assert sol.seconds > 0 and sol.seconds_per_iteration == pytest.approx(
        sol.seconds / sol.iterations
    )


def test_callback_sees_every_sweep():
    seen = []
    sol = mdpkit.value_iteration(
        worlds.lab("deterministic"),
        stopping="supnorm",
        callback=lambda info: seen.append(info.residual),
    )
    assert len(seen) == sol.iterations and seen[-1] * 19 < 1e-8
    steps = []
    pi = mdpkit.policy_iteration(
        worlds.lab("stochastic"), callback=lambda info: steps.append(info.iteration)
    )
    assert steps == list(range(1, pi.iterations + 1))


def test_solve_dispatcher():
    m = worlds.lab("soft_obstacle")
    assert mdpkit.solve(m).method == "policy_iteration"
    assert mdpkit.solve(m, "vi").method == "value_iteration"
    assert mdpkit.solve(m, "policy_iteration", tol=1e-10).method == "policy_iteration"
    with pytest.raises(MDPKitError, match="unknown method 'simplex'"):
        mdpkit.solve(m, "simplex")


@pytest.mark.parametrize(
    ("policy", "message"),
    [
        (np.full(16, 5), r"policy\[0\] is 5, expected an action in 0..4"),
        (np.array([0] * 15 + [-1]), r"policy\[15\] is -1"),
        (np.zeros(15, int), r"policy must have shape \(S,\) = \(16,\)"),
        (np.full((16, 5), 0.3), r"policy\[0, :\] sums to 1.5"),
        (np.full(16, 0.5), r"policy\[0\] is 0.5, expected an integer action"),
        (np.array(["N"] * 16), "policy must be a real numeric array"),
    ],
)
def test_policy_validation(policy, message):
    with pytest.raises(MDPKitError, match=message):
        mdpkit.evaluate_policy(worlds.lab("stochastic"), policy)


def test_other_parameter_errors():
    m = worlds.lab("deterministic")
    with pytest.raises(MDPKitError, match="method must be one of exact, iterative; got 'magic'"):
        mdpkit.evaluate_policy(m, np.zeros(16, int), "magic")
    with pytest.raises(MDPKitError, match="tol must be a finite number > 0"):
        mdpkit.value_iteration(m, tol=0)
    with pytest.raises(MDPKitError, match="max_iter must be an integer >= 1"):
        mdpkit.value_iteration(m, max_iter=0)
    with pytest.raises(MDPKitError, match=r"V0 must have shape \(16,\)"):
        mdpkit.value_iteration(m, V0=np.zeros(3))
    with pytest.raises(MDPKitError, match=r"V must have shape \(16,\)"):
        mdpkit.q_from_v(m, np.zeros(4))
    with pytest.raises(MDPKitError, match="policy0 must be deterministic"):
        mdpkit.policy_iteration(m, policy0=np.full((16, 5), 0.2))


def test_agrees_with_pymdptoolbox_policy_iteration(lab_world):
    mdptoolbox = pytest.importorskip("mdptoolbox.mdp")
    _, m = lab_world
    P = np.transpose(m.dense_P(), (1, 0, 2))
    peer = mdptoolbox.PolicyIteration(P, m.r, m.gamma, eval_type=0)  # exact (matrix) evaluation
    peer.run()
    ours = mdpkit.policy_iteration(m)
    np.testing.assert_allclose(np.asarray(peer.V), ours.V, atol=1e-8)
    # the peer breaks ties differently; compare by value: its actions are optimal for us too
    Q = ours.Q
    np.testing.assert_allclose(Q[np.arange(m.n_states), np.asarray(peer.policy)], ours.V, atol=1e-8)
