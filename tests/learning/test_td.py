"""TD(0) and TD(lambda) (src/mdpkit/learning/td.py): accuracy, exactness of the updates, seeds."""

from __future__ import annotations

import numpy as np
import pytest

from mdpkit import evaluate_policy, q_from_v, td0, td_lambda, worlds
from mdpkit.learning import polynomial, rescaled_linear, sample_transitions
from mdpkit.planning import greedy

N_STEPS = 2_000_000
POLICIES = ("optimal", "arbitrary", "uniform")
#: max |V - V^pi| allowed after N_STEPS samples, by (algorithm, policy kind).
TOL = {
    ("td0", "optimal"): 0.1,
    ("td0", "arbitrary"): 0.25,
    ("td0", "uniform"): 0.1,
    ("td_lambda", "optimal"): 0.15,
    ("td_lambda", "arbitrary"): 0.35,
    ("td_lambda", "uniform"): 0.1,
}


def _policy(h, name, kind):
    mdp, sol = h.solved(name)
    if kind == "optimal":
        return sol.policy
    if kind == "arbitrary":
        return h.arbitrary_policy(mdp)
    return h.uniform_policy(mdp)


def _learn(algo, mdp, policy, **kw):
    if algo == "td0":
        return td0(mdp, policy, **kw)
    return td_lambda(mdp, policy, lam=0.8, **kw)


@pytest.mark.parametrize("kind", POLICIES)
@pytest.mark.parametrize("algo", ["td0", "td_lambda"])
@pytest.mark.parametrize("name", worlds.LAB_WORLDS)
def test_estimate_is_within_tolerance_of_exact_evaluation(h, name, algo, kind):
    mdp = h.solved(name)[0]
    policy = _policy(h, name, kind)
    V = evaluate_policy(mdp, policy)
    est = _learn(algo, mdp, policy, n_steps=N_STEPS, rng=11, reference=V)
    err = np.max(np.abs(est.V - V))
    assert err < TOL[algo, kind], f"{algo} on {name}, {kind} policy: max error {err:.3f}"
    assert est.history.error[-1] == pytest.approx(err)
    assert est.Q is None and est.P is None and est.policy is None
    assert est.visits.sum() == N_STEPS and np.all(est.visits.sum(axis=1) > 0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_mdps(h, seed):
    mdp = h.random_mdp(seed)
    for policy in (h.uniform_policy(mdp), h.arbitrary_policy(mdp, seed)):
        V = evaluate_policy(mdp, policy)
        for algo in ("td0", "td_lambda"):
            est = _learn(algo, mdp, policy, n_steps=N_STEPS, rng=seed)
            assert np.max(np.abs(est.V - V)) < 0.05


def test_greedy_in_q_from_learned_values_is_optimal_on_the_deterministic_world(h):
    """Assignment 3.1 (h): actions maximising Q from the learned V are optimal actions."""
    mdp, sol = h.solved("deterministic")
    est = td0(mdp, sol.policy, n_steps=N_STEPS, rng=0)
    pol = greedy(q_from_v(mdp, est.V))
    assert np.all(h.value_optimal(sol, pol))


@pytest.mark.parametrize("by", ["state", "global"])
@pytest.mark.parametrize("kind", ["optimal", "uniform"])
def test_lambda_zero_reproduces_td0_bit_for_bit(h, by, kind):
    mdp = h.solved("soft_obstacle")[0]
    policy = _policy(h, "soft_obstacle", kind)
    kw = dict(n_steps=300_000, rng=3, step_size=rescaled_linear(mdp.gamma, by=by))
    a = td0(mdp, policy, **kw)
    b = td_lambda(mdp, policy, lam=0.0, **kw)
    np.testing.assert_array_equal(a.V, b.V)
    np.testing.assert_array_equal(a.history.estimates, b.history.estimates)
    np.testing.assert_array_equal(a.visits, b.visits)


def test_td0_is_eq_7_on_the_sampled_transitions(h):
    mdp = h.solved("stochastic")[0]
    pol = h.uniform_policy(mdp)
    sched = polynomial(0.7, by="state")
    tr = sample_transitions(mdp, pol, n_steps=4000, rng=7)
    est = td0(mdp, pol, n_steps=4000, rng=7, step_size=sched)
    V, N = np.zeros(mdp.n_states), np.zeros(mdp.n_states)
    for x, r, y in zip(tr.x, tr.reward, tr.y, strict=True):
        N[x] += 1
        V[x] += sched(N[x]) * (r + mdp.gamma * V[y] - V[x])
    np.testing.assert_allclose(est.V, V, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("lam", [0.5, 1.0])
def test_td_lambda_is_eq_10_with_dense_traces(h, lam):
    """The sparse active-trace kernel equals eq. 10 on every state, traces reset at restarts."""
    mdp = h.solved("soft_obstacle")[0]
    pol = h.uniform_policy(mdp)
    sched = rescaled_linear(mdp.gamma, by="state")
    tr = sample_transitions(mdp, pol, n_steps=4000, rng=8, episode_length=25)
    est = td_lambda(mdp, pol, lam=lam, n_steps=4000, rng=8, episode_length=25, trace_tol=0.0)
    S = mdp.n_states
    V, N, Z, alpha = np.zeros(S), np.zeros(S), np.zeros(S), np.zeros(S)
    for x, r, y, fresh in zip(tr.x, tr.reward, tr.y, tr.restart, strict=True):
        if fresh:
            Z[:] = 0.0
        N[x] += 1
        alpha[x] = sched(N[x])
        delta = r + mdp.gamma * V[y] - V[x]
        Z *= mdp.gamma * lam
        Z[x] += 1.0
        V += alpha * Z * delta
    np.testing.assert_allclose(est.V, V, rtol=1e-12, atol=1e-12)


def test_trace_cutoff_changes_the_estimate_only_negligibly(h):
    mdp, sol = h.solved("stochastic")
    pol = sol.policy
    a = td_lambda(mdp, pol, lam=0.9, n_steps=200_000, rng=4, trace_tol=0.0)
    b = td_lambda(mdp, pol, lam=0.9, n_steps=200_000, rng=4)
    np.testing.assert_allclose(a.V, b.V, atol=1e-9)


@pytest.mark.parametrize("algo", ["td0", "td_lambda"])
def test_same_seed_same_output_other_seed_other_output(h, algo):
    mdp = h.solved("stochastic")[0]
    pol = h.uniform_policy(mdp)
    a = _learn(algo, mdp, pol, n_steps=100_000, rng=21)
    b = _learn(algo, mdp, pol, n_steps=100_000, rng=np.random.default_rng(21))
    c = _learn(algo, mdp, pol, n_steps=100_000, rng=22)
    np.testing.assert_array_equal(a.V, b.V)
    np.testing.assert_array_equal(a.history.estimates, b.history.estimates)
    assert not np.array_equal(a.V, c.V)
    assert not np.array_equal(a.visits, c.visits)


def test_history_records_estimates_or_errors_at_checkpoints(h):
    mdp, sol = h.solved("hard_obstacle")
    pol = sol.policy
    est = td0(mdp, pol, n_steps=150_000, rng=0, checkpoints=[1000, 70_000, 150_000])
    assert est.history.steps.tolist() == [1000, 70_000, 150_000]
    assert est.history.error is None and est.history.estimates.shape == (3, mdp.n_states)
    np.testing.assert_array_equal(est.history.estimates[-1], est.V)
    shorter = td0(mdp, pol, n_steps=70_000, rng=0)
    np.testing.assert_array_equal(est.history.estimates[1], shorter.V)
    with_ref = td0(mdp, pol, n_steps=150_000, rng=0, reference=sol.V)
    assert with_ref.history.estimates is None and len(with_ref.history) == 50
    assert with_ref.history.steps[-1] == 150_000
    np.testing.assert_array_equal(with_ref.V, est.V)
    assert with_ref.history.error[-1] < with_ref.history.error[0]


def test_restarts_reach_every_state_under_a_policy_that_stays_put(h):
    mdp = h.solved("deterministic")[0]
    stay = np.full(mdp.n_states, 4)
    est = td0(mdp, stay, n_steps=200_000, rng=0)
    assert np.all(est.visits[:, 4] > 0)
    np.testing.assert_allclose(est.V, evaluate_policy(mdp, stay), atol=0.05)
    once = td0(mdp, stay, n_steps=20_000, rng=0, episode_length=None)
    assert np.count_nonzero(once.visits) == 1


def test_result_arrays_are_read_only(h):
    est = td0(h.solved("deterministic")[0], np.zeros(16, dtype=int), n_steps=1000, rng=0)
    with pytest.raises(ValueError):
        est.V[0] = 1.0
