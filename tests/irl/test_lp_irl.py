"""LP IRL, problem (13): src/mdpkit/irl/lp.py."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import OptimizeResult, linprog

import mdpkit
from mdpkit import MDPKitError, SolverError, lp_irl, lp_irl_result, policy_iteration, worlds
from mdpkit.irl import ZeroRewardWarning
from mdpkit.irl import lp as lp_module
from mdpkit.irl.lp import DEFAULT_L1


def dense_G(mdp, policy):
    """``G[x, a, :]`` = row x of (P_pi - P_a)(I - gamma P_pi)^{-1}, the test's own dense way."""
    P = mdp.dense_P()
    S = mdp.n_states
    pol = np.asarray(policy)
    P_pi = P[np.arange(S), pol]
    X = np.linalg.inv(np.eye(S) - mdp.gamma * P_pi)
    return np.einsum("xay,yz->xaz", P_pi[:, None, :] - P, X)


@pytest.mark.parametrize("name", ["deterministic", "stochastic", "hard_obstacle"])
@pytest.mark.parametrize("l1", [0.0, DEFAULT_L1, 1.0, 10.0])
def test_recovered_reward_gives_back_the_optimal_actions(solved, name, l1, goal_state):
    mdp, sol = solved[name]
    r = lp_irl(mdp, sol.policy, l1=l1)
    again = mdpkit.policy_iteration(mdp.with_reward(r)).policy
    goal = goal_state(mdp)
    others = np.arange(mdp.n_states) != goal
    np.testing.assert_array_equal(again[others], sol.policy[others])


def test_demonstrated_action_stays_optimal_everywhere(solved, lab_world, optimal_sets):
    name, _ = lab_world
    mdp, sol = solved[name]
    r = lp_irl(mdp, sol.policy)
    Q = mdpkit.policy_iteration(mdp.with_reward(r)).Q
    best = optimal_sets(Q)
    assert best[np.arange(mdp.n_states), sol.policy].all()


def test_soft_obstacle_leaves_a_tie_beside_the_puddle(solved, tie):
    """A non-negative state reward cannot make the puddle worse than a free cell (docs/irl.md)."""
    mdp, sol = solved["soft_obstacle"]
    puddle = mdp.geometry.state_at(*mdp.geometry.cells_of("~")[0])
    above = mdp.geometry.state_at(0, 2)  # lab state 9, north of the puddle (state 10)
    r = lp_irl(mdp, sol.policy)
    assert r[puddle] == 0.0 == r.min()
    Q = mdpkit.policy_iteration(mdp.with_reward(r)).Q
    N, S, E = 0, 1, 2
    assert sol.policy[above] == E  # the true reward goes around the puddle...
    assert Q[above, S] == pytest.approx(Q[above, E], abs=tie)  # ...the recovered one ties
    assert Q[above, N] < Q[above, E] - 1e-3


def test_goal_noop_ties_with_wall_moves_in_the_deterministic_world(solved, goal_state):
    """Assignment 4.1 (i): NoOp and a move into the wall have the same next state."""
    mdp, sol = solved["deterministic"]
    goal = goal_state(mdp)
    res = lp_irl_result(mdp, sol.policy)
    Q = mdpkit.policy_iteration(mdp.with_reward(res.r)).Q
    S, E, NOOP = 1, 2, 4
    assert Q[goal, NOOP] == pytest.approx(Q[goal, S]) == pytest.approx(Q[goal, E])
    assert mdpkit.policy_iteration(mdp.with_reward(res.r)).policy[goal] == S
    assert res.margins[goal, S] == res.margins[goal, E] == 0.0


@pytest.mark.parametrize("l1", [0.0, DEFAULT_L1, 3.0])
def test_constraints_hold_and_objective_is_recomputed(solved, lab_world, l1):
    name, _ = lab_world
    mdp, sol = solved[name]
    res = lp_irl_result(mdp, sol.policy, l1=l1)
    assert res.status == 0 and isinstance(res.message, str)
    assert res.r.shape == (mdp.n_states,)
    assert np.all(res.r >= 0) and np.all(res.r <= 1)
    G = dense_G(mdp, sol.policy)
    margins = G @ res.r
    assert margins.min() >= -1e-9
    np.testing.assert_allclose(res.margins, margins, atol=1e-10)
    F = float(margins.sum())
    assert res.F == pytest.approx(F, abs=1e-8)
    assert res.objective == pytest.approx(F - l1 * np.abs(res.r).sum(), abs=1e-7)
    V = np.linalg.solve(
        np.eye(mdp.n_states) - mdp.gamma * mdp.dense_P()[np.arange(mdp.n_states), sol.policy], res.r
    )
    np.testing.assert_allclose(res.V, V, atol=1e-10)


@pytest.mark.parametrize("l1", [0.0, DEFAULT_L1, 5.0])
def test_negative_lower_bound(solved, lab_world, l1):
    name, _ = lab_world
    mdp, sol = solved[name]
    res = lp_irl_result(mdp, sol.policy, l1=l1, r_min=-1.0)
    assert res.r_min == -1.0 and res.r.min() >= -1.0 and res.r.max() <= 1.0
    margins = dense_G(mdp, sol.policy) @ res.r
    assert margins.min() >= -1e-9
    assert res.objective == pytest.approx(margins.sum() - l1 * np.abs(res.r).sum(), abs=1e-7)
    plain = lp_irl_result(mdp, sol.policy, l1=l1)
    assert res.objective >= plain.objective - 1e-9  # a larger feasible set


def test_negative_rewards_do_not_remove_the_puddle_tie(solved, tie):
    """docs/irl.md: the tie at state 9 comes from the margin-sum objective as well."""
    mdp, sol = solved["soft_obstacle"]
    r = lp_irl(mdp, sol.policy, l1=5.0, r_min=-1.0)
    assert r[9] < 0 and r[9] < r[[5, 8, 10, 13]].min()  # the puddle is now the worst cell
    Q = mdpkit.policy_iteration(mdp.with_reward(r)).Q
    assert Q[8, 1] == pytest.approx(Q[8, 2], abs=tie)


def test_objective_is_optimal(solved, lab_world):
    """Cross-check with the same LP built densely and solved by interior point."""
    name, _ = lab_world
    mdp, sol = solved[name]
    G = dense_G(mdp, sol.policy).reshape(-1, mdp.n_states)
    l1 = DEFAULT_L1
    ref = linprog(
        -(G.sum(axis=0) - l1),
        A_ub=-G,
        b_ub=np.zeros(len(G)),
        bounds=[(0, 1)] * mdp.n_states,
        method="highs-ipm",
    )
    assert ref.status == 0
    assert lp_irl_result(mdp, sol.policy, l1=l1).objective == pytest.approx(-ref.fun, abs=1e-6)


def test_reward_plugs_back_broadcast_to_every_action(solved):
    mdp, sol = solved["stochastic"]
    r = lp_irl(mdp, sol.policy)
    np.testing.assert_array_equal(r, lp_irl_result(mdp, sol.policy).r)
    R = mdp.with_reward(r).r
    assert R.shape == (mdp.n_states, mdp.n_actions)
    np.testing.assert_array_equal(R, np.repeat(r[:, None], mdp.n_actions, axis=1))


def test_stochastic_policy_makes_every_mixed_action_optimal(solved, optimal_sets):
    mdp, sol = solved["deterministic"]
    mix = optimal_sets(sol.Q).astype(float)
    mix /= mix.sum(axis=1, keepdims=True)
    r = lp_irl(mdp, mix)
    Q = mdpkit.policy_iteration(mdp.with_reward(r)).Q
    assert np.all(optimal_sets(Q)[mix > 0])


def test_larger_noisy_grid(optimal_sets):
    layout = [
        "......#...",
        "..~...#...",
        "......#...",
        "...~......",
        "..........",
        "####.###..",
        "..........",
        ".~......~.",
        "..........",
        ".........G",
    ]
    mdp = worlds.grid(layout)
    sol = mdpkit.policy_iteration(mdp)
    res = lp_irl_result(mdp, sol.policy)
    assert res.status == 0 and res.n_constraints <= mdp.n_states * (mdp.n_actions - 1)
    Q = mdpkit.policy_iteration(mdp.with_reward(res.r)).Q
    assert optimal_sets(Q)[np.arange(mdp.n_states), sol.policy].all()


def test_too_large_l1_gives_zero_reward_with_a_warning(solved):
    mdp, sol = solved["deterministic"]
    with pytest.warns(ZeroRewardWarning, match="lower l1"):
        r = lp_irl(mdp, sol.policy, l1=100.0)
    assert not r.any()


def test_solver_failure_raises_solver_error(solved, monkeypatch):
    mdp, sol = solved["deterministic"]

    def failing(*args, **kwargs):
        return OptimizeResult(
            x=None,
            fun=None,
            status=4,
            success=False,
            nit=3,
            message="Numerical difficulties encountered.",
        )

    monkeypatch.setattr(lp_module, "linprog", failing)
    with pytest.raises(SolverError, match=r"status 4: Numerical difficulties"):
        lp_irl(mdp, sol.policy)


@pytest.mark.parametrize(
    ("policy", "kwargs", "match"),
    [
        (np.zeros(15, dtype=int), {}, r"policy must have shape \(S,\) = \(16,\)"),
        (np.full(16, 5), {}, r"policy\[0\] is 5, expected an action in 0..4"),
        (np.r_[np.zeros(15, dtype=int), -1], {}, r"policy\[15\] is -1"),
        (np.full(16, 1.5), {}, r"policy\[0\] is 1.5, expected an integer action"),
        (np.full((16, 5), 0.1), {}, r"policy\[0, :\] sums to 0.5"),
        (np.zeros(16, dtype=int), {"l1": -1.0}, r"l1 must be a finite number >= 0, got -1.0"),
        (np.zeros(16, dtype=int), {"l1": float("nan")}, r"l1 must be a finite number .*, got nan"),
        (np.zeros(16, dtype=int), {"r_max": 0.0}, r"r_max must be a finite number > 0, got 0.0"),
        (np.zeros(16, dtype=int), {"r_max": "big"}, r"r_max must be a real number"),
        (np.zeros(16, dtype=int), {"max_entries": 100}, r"would be dense .* max_entries = 100"),
        (np.zeros(16, dtype=int), {"r_min": 1.0}, r"r_min must be a finite number < 1, got 1.0"),
        (np.zeros(16, dtype=int), {"r_min": None}, r"r_min must be a real number, got None"),
    ],
)
def test_bad_input(policy, kwargs, match):
    with pytest.raises(MDPKitError, match=match):
        lp_irl(worlds.lab("deterministic"), policy, **kwargs)


def test_bad_model():
    with pytest.raises(MDPKitError, match="mdp must be an mdpkit.MDP"):
        lp_irl("deterministic", np.zeros(16, dtype=int))
    with pytest.raises(MDPKitError, match="gamma = 1 is not supported by lp_irl"):
        lp_irl(worlds.lab("deterministic").with_gamma(1.0), np.zeros(16, dtype=int))


def test_result_protocol_and_read_only_arrays():
    m = worlds.lab("deterministic")
    res = lp_irl_result(m, policy_iteration(m).policy)
    assert isinstance(res, mdpkit.Result)
    assert (res.method, res.converged, res.status) == ("lp_irl", True, 0)
    assert res.iterations >= 0 and res.seconds > 0 and res.message
    for arr in (res.r, res.margins, res.V):
        assert not arr.flags.writeable


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"l1": "0.1"}, "l1 must be a real number, got '0.1'"),
        ({"r_max": 0.0}, "r_max must be a finite number > 0, got 0.0"),
        ({"r_min": float("nan")}, "r_min must be a finite number < 1, got nan"),
        ({"max_entries": 1.5}, "max_entries must be an integer >= 1, got 1.5"),
    ],
)
def test_options_go_through_the_validation_module(kwargs, match):
    m = worlds.lab("deterministic")
    with pytest.raises(MDPKitError, match=match):
        lp_irl_result(m, np.zeros(16, dtype=int), **kwargs)
