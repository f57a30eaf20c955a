"""Maximum-entropy IRL and the soft Bellman equation: src/mdpkit/irl/maxent.py."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import logsumexp

import mdpkit
from mdpkit import ConvergenceWarning, MDPKitError, maxent_irl, maxent_irl_result, worlds
from mdpkit import sample_demonstrations as demos_of
from mdpkit.irl import maxent as maxent_module
from mdpkit.irl import soft_bellman
from mdpkit.irl.maxent import _features, _objective


@pytest.fixture(scope="module")
def fits(solved):
    """MaxEnt fits from 200 demonstrations per state, once per module."""
    out = {}
    for name, eta in (("deterministic", 10.0), ("stochastic", 10.0), ("stochastic", 20.0)):
        mdp, sol = solved[name]
        demos = demos_of(mdp, 200 * mdp.n_states, eta, 31, Q=sol.Q)
        out[name, eta] = (demos, maxent_irl_result(mdp, demos, eta))
    return out


@pytest.mark.parametrize(("name", "eta"), [("deterministic", 10.0), ("stochastic", 20.0)])
def test_recovered_reward_optimal_policy_matches_the_demonstrator(
    solved, fits, name, eta, goal_state, optimal_sets
):
    mdp, sol = solved[name]
    _, res = fits[name, eta]
    assert res.converged
    assert res.r.shape == (mdp.n_states, mdp.n_actions)
    again = mdpkit.policy_iteration(mdp.with_reward(res.r)).policy
    others = np.arange(mdp.n_states) != goal_state(mdp)
    best = optimal_sets(sol.Q)
    assert best[np.arange(mdp.n_states), again][others].all()
    unique = (best.sum(axis=1) == 1) & others
    np.testing.assert_array_equal(again[unique], sol.policy[unique])


def test_soft_policy_follows_the_demonstrator_at_eta_10(solved, fits, goal_state, optimal_sets):
    """At eta = 10 the soft-optimal favourite action is optimal in every non-goal state.

    The *hard*-optimal policy of the same reward may differ in near-ties.
    """
    mdp, sol = solved["stochastic"]
    _, res = fits["stochastic", 10.0]
    others = np.arange(mdp.n_states) != goal_state(mdp)
    favourite = np.argmax(res.policy, axis=1)
    assert optimal_sets(sol.Q)[np.arange(mdp.n_states), favourite][others].all()


def test_result_fields_are_consistent(solved, fits):
    mdp, _ = solved["deterministic"]
    demos, res = fits["deterministic", 10.0]
    np.testing.assert_allclose(res.r, np.repeat(res.theta[:, None], mdp.n_actions, axis=1))
    V, _, pi = soft_bellman(mdp, res.r, 10.0)
    np.testing.assert_allclose(res.V, V, atol=1e-9)
    np.testing.assert_allclose(res.policy, pi, atol=1e-9)
    xs, acts = demos
    assert res.log_likelihood == pytest.approx(np.mean(np.log(pi[xs, acts])), abs=1e-9)
    assert res.iterations >= 1 and res.evaluations >= res.iterations and res.seconds > 0


@pytest.mark.parametrize("kind", ["state", "state-action"])
def test_gradient_matches_finite_differences(solved, kind):
    mdp, sol = solved["stochastic"]
    S, A = mdp.n_states, mdp.n_actions
    demos = demos_of(mdp, 160, 2.0, 4, Q=sol.Q)
    N = np.bincount(demos[0] * A + demos[1], minlength=S * A).reshape(S, A).astype(float)
    rng = np.random.default_rng(0)
    if kind == "state":
        feats = rng.normal(size=(S, 3))
    else:
        feats = rng.normal(size=(S, A, 4))
    Phi = _features(mdp, feats)
    theta = rng.normal(size=Phi.shape[1]) * 0.5
    value, grad, _, ok = _objective(mdp, theta, Phi=Phi, N=N, eta=2.0, l2=0.1, V0=None)
    assert ok
    h = 1e-6
    fd = np.array(
        [
            (
                _objective(mdp, theta + h * e, Phi=Phi, N=N, eta=2.0, l2=0.1, V0=None)[0]
                - _objective(mdp, theta - h * e, Phi=Phi, N=N, eta=2.0, l2=0.1, V0=None)[0]
            )
            / (2 * h)
            for e in np.eye(theta.size)
        ]
    )
    np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-7)


def test_state_action_features_can_prefer_noop_at_the_goal(solved, goal_state):
    mdp, sol = solved["deterministic"]
    S, A = mdp.n_states, mdp.n_actions
    phi = np.zeros((S, A, S + 1))
    phi[:, :, :S] = np.eye(S)[:, None, :]
    phi[:, 4, S] = 1.0  # "took NoOp"
    demos = demos_of(mdp, 100 * S, 10.0, 8, Q=sol.Q)
    r = maxent_irl(mdp, demos, 10.0, features=phi)
    assert mdpkit.policy_iteration(mdp.with_reward(r)).policy[goal_state(mdp)] == 4
    one_hot = maxent_irl(mdp, demos, 10.0, features=np.eye(S))
    np.testing.assert_allclose(one_hot, maxent_irl(mdp, demos, 10.0))


def test_soft_bellman_solves_the_equation_and_brackets_v_star(solved):
    mdp, sol = solved["soft_obstacle"]
    eta = 50.0
    V, Q, pi = soft_bellman(mdp, mdp.r, eta)
    np.testing.assert_allclose(Q, mdp.r + mdp.gamma * (mdp.dense_P() @ V), atol=1e-9)
    np.testing.assert_allclose(V, logsumexp(eta * Q, axis=1) / eta, atol=1e-9)
    np.testing.assert_allclose(pi.sum(axis=1), 1.0)
    gap = V - sol.V
    assert gap.min() >= -1e-9
    assert gap.max() <= np.log(mdp.n_actions) / (eta * (1 - mdp.gamma)) + 1e-9


def test_max_iter_reached_warns(solved):
    mdp, sol = solved["deterministic"]
    demos = demos_of(mdp, 160, 10.0, 1, Q=sol.Q)
    with pytest.warns(ConvergenceWarning, match="L-BFGS-B stopped"):
        res = maxent_irl_result(mdp, demos, 10.0, max_iter=1)
    assert not res.converged and np.all(np.isfinite(res.r))


def test_same_demonstrations_same_reward(solved):
    mdp, sol = solved["deterministic"]
    demos = demos_of(mdp, 160, 10.0, 1, Q=sol.Q)
    np.testing.assert_array_equal(maxent_irl(mdp, demos, 10.0), maxent_irl(mdp, demos, 10.0))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"eta": 0.0}, r"eta must be a finite number > 0, got 0.0"),
        ({"l2": -1.0}, r"l2 must be a finite number >= 0, got -1.0"),
        ({"l2": "x"}, r"l2 must be a real number"),
        ({"tol": 0.0}, r"tol must be a finite number > 0, got 0.0"),
        ({"max_iter": 0}, r"max_iter must be an integer >= 1, got 0"),
        ({"features": np.ones((15, 2))}, r"features must have shape \(S, K\) = \(16, K\)"),
        ({"features": np.ones((16, 5, 0))}, r"features must have shape"),
        (
            {"features": np.full((16, 2), np.nan)},
            r"features\[0, 0\] is nan, expected a finite number",
        ),
        ({"features": np.array([["a"]] * 16)}, r"features must be a real numeric array"),
        ({"demos": ([], [])}, r"demos is empty"),
        ({"demos": ([0], [7])}, r"demos actions\[0\] is 7"),
    ],
)
def test_bad_input(kwargs, match):
    args = {"demos": ([0, 15], [1, 4]), "eta": 1.0} | kwargs
    with pytest.raises(MDPKitError, match=match):
        maxent_irl(worlds.lab("deterministic"), args.pop("demos"), args.pop("eta"), **args)


def test_bad_soft_bellman_input(solved):
    mdp, _ = solved["deterministic"]
    with pytest.raises(
        MDPKitError, match=r"r must have shape \(S, A\) = \(16, 5\) or \(S,\) = \(16,\), got \(3,\)"
    ):
        soft_bellman(mdp, np.zeros(3), 1.0)
    with pytest.raises(MDPKitError, match="r must be a real numeric array"):
        soft_bellman(mdp, ["a"] * 16, 1.0)
    with pytest.raises(MDPKitError, match="gamma = 1 is not supported by soft_bellman"):
        soft_bellman(mdp.with_gamma(1.0), mdp.r, 1.0)
    with pytest.raises(MDPKitError, match="mdp must be an mdpkit.MDP"):
        maxent_irl(None, ([0], [0]), 1.0)


def test_result_protocol_and_read_only_arrays(solved, fits):
    _, res = fits["deterministic", 10.0]
    assert isinstance(res, mdpkit.Result) and res.method == "maxent_irl" and res.converged
    for arr in (res.r, res.theta, res.policy, res.V):
        assert not arr.flags.writeable


def test_a_soft_bellman_step_limit_inside_maxent_is_visible(solved, monkeypatch):
    """Issue 12: the inner soft-Bellman solve stopped at its step limit silently."""
    mdp, sol = solved["stochastic"]
    demos = demos_of(mdp, 160, 10.0, 1, Q=sol.Q)
    monkeypatch.setattr(maxent_module, "_SOFT_MAX_ITER", 1)
    with pytest.warns(ConvergenceWarning) as record:
        res = maxent_irl_result(mdp, demos, 10.0, max_iter=5)
    assert len(record) == 1
    assert "inner soft Bellman solve stopped at its step limit (1)" in str(record[0].message)
    assert res.converged is False and "step limit" in res.message


def test_soft_bellman_callback_and_its_stop(solved):
    mdp, _ = solved["soft_obstacle"]
    seen = []
    soft_bellman(mdp, mdp.r, 5.0, callback=seen.append)
    assert seen and all(info.method == "soft_bellman" for info in seen)
    residuals = [info.residual for info in seen]
    assert all(r >= 1e-10 for r in residuals) and residuals[-1] < residuals[0]
    assert [info.iteration for info in seen] == list(range(1, len(seen) + 1))
    with pytest.warns(ConvergenceWarning, match="soft_bellman: stopped"):
        soft_bellman(mdp, mdp.r, 5.0, callback=lambda info: True)
    with pytest.warns(ConvergenceWarning, match="soft_bellman: stopped"):
        soft_bellman(mdp, mdp.r, 5.0, max_iter=1)


def test_maxent_callback_sees_every_iteration_and_can_stop(solved):
    mdp, sol = solved["deterministic"]
    demos = demos_of(mdp, 160, 10.0, 1, Q=sol.Q)
    seen = []
    res = maxent_irl_result(mdp, demos, 10.0, callback=seen.append)
    assert [info.iteration for info in seen] == list(range(1, res.iterations + 1))
    assert all(info.theta.shape == (16,) and info.total == 500 for info in seen)
    with pytest.warns(ConvergenceWarning, match="maxent_irl"):
        stopped = maxent_irl_result(mdp, demos, 10.0, callback=lambda info: info.iteration == 2)
    assert not stopped.converged and stopped.iterations == 2


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"V0": np.full(16, np.nan)}, r"V0\[0\] is nan"),
        ({"tol": 0.0}, "tol must be a finite number > 0"),
        ({"max_iter": 0}, "max_iter must be an integer >= 1"),
        ({"callback": 1}, "callback must be callable"),
    ],
)
def test_bad_soft_bellman_options(solved, kwargs, match):
    mdp, _ = solved["deterministic"]
    with pytest.raises(MDPKitError, match=match):
        soft_bellman(mdp, mdp.r, 1.0, **kwargs)
