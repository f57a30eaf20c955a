"""Model-based RTDP (src/mdpkit/learning/rtdp.py): the estimated model, Q*, policies."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from mdpkit import MDP, EpsilonGreedy, evaluate_policy, policy_iteration, rtdp, worlds
from mdpkit.learning import sample_transitions

N_STEPS = 2_000_000
Q_TOL = 0.06
NEAR_TIE = 0.02


@functools.cache
def _learned(name: str):
    mdp = worlds.lab(name)
    return rtdp(mdp, n_steps=N_STEPS, rng=0, reference=policy_iteration(mdp).Q)


@pytest.mark.parametrize("name", worlds.LAB_WORLDS)
def test_q_is_within_tolerance_of_q_star(h, name):
    mdp, sol = h.solved(name)
    est = _learned(name)
    tol = 1e-9 if name == "deterministic" else Q_TOL
    err = np.max(np.abs(est.Q - sol.Q))
    assert err < tol, f"{name}: max |Q - Q*| = {err:.3g}"
    assert est.history.error[-1] == pytest.approx(err)


@pytest.mark.parametrize("name", worlds.LAB_WORLDS)
def test_greedy_policy_is_optimal_judged_by_values(h, name):
    """Ties count as optimal; only near-ties may be resolved either way.

    Near-ties (gap < NEAR_TIE: 2 states on each obstacle world) are checked within 2 * Q_TOL.
    """
    mdp, sol = h.solved(name)
    est = _learned(name)
    clear = h.gaps(sol) > NEAR_TIE
    assert clear.sum() >= mdp.n_states - 2
    assert np.all(h.value_optimal(sol, est.policy)[clear])
    assert np.all(h.value_optimal(sol, est.policy, 2 * Q_TOL))
    assert np.max(sol.V - evaluate_policy(mdp, est.policy)) < 0.02


@pytest.mark.parametrize("name", worlds.LAB_WORLDS)
def test_estimated_model_rows_are_stochastic_at_every_checkpoint(h, name):
    mdp = h.solved(name)[0]
    est = _learned(name)
    assert len(est.history.p_row_error) == len(est.history.steps) == 50
    assert np.all(est.history.p_row_error <= 1e-12)
    MDP(est.P, est.r, mdp.gamma)  # validates every row: sum 1 within 1e-9, entries >= 0
    assert est.P.shape == mdp.P.shape and np.all(est.P.data > 0)


@pytest.mark.parametrize("name", worlds.LAB_WORLDS)
def test_estimated_model_is_close_to_the_true_one(h, name):
    mdp = h.solved(name)[0]
    est = _learned(name)
    assert np.all(est.visits > 0)
    np.testing.assert_array_equal(est.r, mdp.r)
    diff = np.abs(est.P.toarray() - mdp.P.toarray()).max()
    assert diff < (1e-15 if name == "deterministic" else 0.02)


def test_pairs_never_visited_keep_the_initial_self_loop(h):
    mdp, sol = h.solved("stochastic")
    est = rtdp(mdp, n_steps=100_000, rng=0, behavior=sol.policy, checkpoints=10)
    S, A = mdp.n_states, mdp.n_actions
    untried = est.visits.reshape(-1) == 0
    assert untried.sum() == S * (A - 1)
    P = est.P.toarray()
    np.testing.assert_array_equal(P[untried], np.eye(S)[np.flatnonzero(untried) // A])
    assert np.all(est.r.reshape(-1)[untried] == 0.0)
    assert np.all(est.history.p_row_error <= 1e-12)


def test_rtdp_is_eqs_11_12_on_the_sampled_transitions(h):
    """Eq. 11 applied literally to a dense self-loop start gives the same P, r and Q."""
    mdp = h.solved("soft_obstacle")[0]
    S, A = mdp.n_states, mdp.n_actions
    tr = sample_transitions(mdp, n_steps=5000, rng=7)
    est = rtdp(mdp, n_steps=5000, rng=7)
    P = np.zeros((S, A, S))
    P[np.arange(S), :, np.arange(S)] = 1.0
    N, Q, r = np.zeros((S, A)), np.zeros((S, A)), np.zeros((S, A))
    for x, a, rew, y in zip(tr.x, tr.a, tr.reward, tr.y, strict=True):
        N[x, a] += 1
        P[x, a] *= 1.0 - 1.0 / N[x, a]
        P[x, a, y] += 1.0 / N[x, a]
        r[x, a] = rew
        Q[x, a] = r[x, a] + mdp.gamma * P[x, a] @ Q.max(axis=1)
    np.testing.assert_allclose(est.P.toarray(), P.reshape(S * A, S), atol=1e-14)
    np.testing.assert_array_equal(est.r, r)
    np.testing.assert_allclose(est.Q, Q, atol=1e-12)
    np.testing.assert_array_equal(est.visits, N)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_mdps(h, seed):
    mdp = h.random_mdp(seed)
    sol = policy_iteration(mdp)
    est = rtdp(mdp, n_steps=N_STEPS, rng=seed)
    assert np.max(np.abs(est.Q - sol.Q)) < 0.03
    assert np.all(h.value_optimal(sol, est.policy, 0.06))
    assert np.abs(est.P.toarray() - mdp.P.toarray()).max() < 0.02


def test_epsilon_greedy_real_time_behaviour(h):
    mdp, sol = h.solved("hard_obstacle")
    est = rtdp(mdp, n_steps=N_STEPS, rng=1, behavior=EpsilonGreedy(0.3))
    assert np.max(np.abs(est.Q - sol.Q)) < 0.15
    assert np.max(sol.V - evaluate_policy(mdp, est.policy)) < 0.02


def test_same_seed_same_output_other_seed_other_output(h):
    mdp = h.solved("stochastic")[0]
    a = rtdp(mdp, n_steps=100_000, rng=2)
    b = rtdp(mdp, n_steps=100_000, rng=np.random.default_rng(2))
    c = rtdp(mdp, n_steps=100_000, rng=3)
    np.testing.assert_array_equal(a.Q, b.Q)
    np.testing.assert_array_equal(a.history.estimates, b.history.estimates)
    assert (a.P != b.P).nnz == 0
    assert not np.array_equal(a.Q, c.Q)
    assert (a.P != c.P).nnz > 0
