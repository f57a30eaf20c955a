"""Q-learning (src/mdpkit/learning/qlearning.py): Q*, optimal policies up to ties, behaviours."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from mdpkit import EpsilonGreedy, evaluate_policy, q_learning, worlds
from mdpkit.learning import harmonic, polynomial, sample_transitions

N_STEPS = 2_000_000
Q_TOL = 0.12
#: Suboptimality gaps below this are near-ties that Q_TOL-accurate estimates may not resolve.
NEAR_TIE = 0.05


@functools.cache
def _learned(name: str, seed: int = 0):
    mdp = worlds.lab(name)
    return q_learning(mdp, n_steps=N_STEPS, rng=seed)


@pytest.mark.parametrize("name", worlds.LAB_WORLDS)
def test_q_is_within_tolerance_of_q_star(h, name):
    mdp, sol = h.solved(name)
    est = _learned(name)
    err = np.max(np.abs(est.Q - sol.Q))
    assert err < Q_TOL, f"{name}: max |Q - Q*| = {err:.3f}"
    np.testing.assert_array_equal(est.V, est.Q.max(axis=1))
    assert est.visits.sum() == N_STEPS and est.visits.min() > 0


@pytest.mark.parametrize("name", worlds.LAB_WORLDS)
def test_greedy_policy_is_optimal_judged_by_values(h, name):
    """Tied actions count as optimal (values are compared, not raw argmax).

    A state whose best suboptimal action is within NEAR_TIE of the optimum (at most 4 states
    per world, gaps 0.003-0.047) may get that action: Q_TOL-accurate estimates
    cannot separate them; it must then be within 2 * Q_TOL. Every other state gets an
    optimal action, and the learned policy loses less than 0.02 of value anywhere.
    """
    mdp, sol = h.solved(name)
    est = _learned(name)
    clear = h.gaps(sol) > NEAR_TIE
    exact_ok = h.value_optimal(sol, est.policy)
    assert np.all(exact_ok[clear]), f"{name}: suboptimal in {np.flatnonzero(~exact_ok & clear)}"
    assert np.all(h.value_optimal(sol, est.policy, 2 * Q_TOL))
    assert clear.sum() >= mdp.n_states - 4
    loss = sol.V - evaluate_policy(mdp, est.policy)
    assert loss.max() < 0.02


@pytest.mark.parametrize("name", ["deterministic", "stochastic"])
def test_policy_is_optimal_in_every_state_without_near_ties(h, name):
    """No gap below 0.04 here: the greedy action is optimal (up to exact ties) everywhere."""
    mdp, sol = h.solved(name)
    assert np.all(h.gaps(sol) > 0.04)
    assert np.all(h.value_optimal(sol, _learned(name).policy))


def test_tied_actions_make_the_raw_argmax_vary_between_runs_while_staying_optimal(h):
    """Assignment 3.2 (g): the policy computed varies between runs, but is always optimal."""
    mdp, sol = h.solved("deterministic")
    policies = [q_learning(mdp, n_steps=300_000, rng=s).policy for s in range(4)]
    assert len({tuple(p) for p in policies}) > 1
    tied = (sol.Q >= sol.V[:, None] - h.TIE_TOL).sum(axis=1) > 1
    for p in policies:
        assert np.all(h.value_optimal(sol, p))
        assert np.array_equal(p[~tied], sol.policy[~tied])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_mdps(h, seed):
    mdp = h.random_mdp(seed)
    from mdpkit import policy_iteration

    sol = policy_iteration(mdp)
    est = q_learning(mdp, n_steps=N_STEPS, rng=seed)
    assert np.max(np.abs(est.Q - sol.Q)) < 0.05
    assert np.all(h.value_optimal(sol, est.policy, 0.1))


def test_epsilon_greedy_behaviour_learns_q_star(h):
    mdp, sol = h.solved("stochastic")
    est = q_learning(mdp, n_steps=N_STEPS, rng=3, behavior=EpsilonGreedy(0.5))
    assert np.max(np.abs(est.Q - sol.Q)) < 0.2
    assert np.all(h.value_optimal(sol, est.policy, 0.1))
    greedy_share = est.visits[np.arange(mdp.n_states), est.policy].sum() / N_STEPS
    assert greedy_share > 0.5


def test_any_stochastic_behaviour_policy_is_accepted(h):
    mdp, sol = h.solved("soft_obstacle")
    gen = np.random.default_rng(0)
    behaviour = gen.dirichlet(np.ones(mdp.n_actions), size=mdp.n_states) * 0.5 + 0.1
    est = q_learning(mdp, n_steps=N_STEPS, rng=4, behavior=behaviour)
    assert np.max(np.abs(est.Q - sol.Q)) < 0.2
    freq = est.visits / est.visits.sum(axis=1, keepdims=True)
    np.testing.assert_allclose(freq, behaviour, atol=0.01)


def test_a_behaviour_that_never_tries_an_action_leaves_its_q_at_q0(h):
    mdp, sol = h.solved("deterministic")
    est = q_learning(mdp, n_steps=50_000, rng=0, behavior=sol.policy, Q0=np.full((16, 5), -1.0))
    untried = est.visits == 0
    assert untried.sum() == 16 * 4
    assert np.all(est.Q[untried] == -1.0)


def test_harmonic_steps_are_much_slower_than_the_default(h):
    """The handout's 1/n per pair: the goal's self-loop error decays only like n^-(1-gamma)."""
    mdp, sol = h.solved("deterministic")
    slow = q_learning(mdp, n_steps=500_000, rng=0, step_size=harmonic())
    fast = q_learning(mdp, n_steps=500_000, rng=0)
    poly = q_learning(mdp, n_steps=500_000, rng=0, step_size=polynomial(0.6))
    assert np.max(np.abs(slow.Q - sol.Q)) > 5.0
    assert np.max(np.abs(fast.Q - sol.Q)) < 0.1
    assert np.max(np.abs(poly.Q - sol.Q)) < 0.5


@pytest.mark.parametrize("by", ["global", "state", "pair"])
def test_q_learning_is_eq_8_on_the_sampled_transitions(h, by):
    mdp = h.solved("hard_obstacle")[0]
    sched = polynomial(0.8, scale=0.9, offset=3.0, by=by)
    tr = sample_transitions(mdp, n_steps=5000, rng=9, episode_length=7)
    est = q_learning(mdp, n_steps=5000, rng=9, episode_length=7, step_size=sched)
    S, A = mdp.n_states, mdp.n_actions
    Q, N, Ns = np.zeros((S, A)), np.zeros((S, A)), np.zeros(S)
    for t, (x, a, r, y) in enumerate(zip(tr.x, tr.a, tr.reward, tr.y, strict=True)):
        N[x, a] += 1
        Ns[x] += 1
        n = {"global": t + 1, "state": Ns[x], "pair": N[x, a]}[by]
        Q[x, a] += sched(n) * (r + mdp.gamma * Q[y].max() - Q[x, a])
    np.testing.assert_allclose(est.Q, Q, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(est.visits, N)


def test_same_seed_same_output_other_seed_other_output(h):
    mdp, sol = h.solved("stochastic")
    a = q_learning(mdp, n_steps=200_000, rng=5, reference=sol.Q)
    b = q_learning(mdp, n_steps=200_000, rng=np.random.default_rng(5), reference=sol.Q)
    c = q_learning(mdp, n_steps=200_000, rng=6, reference=sol.Q)
    np.testing.assert_array_equal(a.Q, b.Q)
    np.testing.assert_array_equal(a.history.error, b.history.error)
    assert not np.array_equal(a.Q, c.Q)
    assert not np.array_equal(a.history.error, c.history.error)


def test_results_do_not_depend_on_checkpoints_or_callbacks(h):
    mdp = h.solved("stochastic")[0]
    seen = []
    a = q_learning(mdp, n_steps=300_000, rng=8, checkpoints=3, callback=seen.append)
    b = q_learning(mdp, n_steps=300_000, rng=8, checkpoints=np.arange(1, 300_001, 997))
    np.testing.assert_array_equal(a.Q, b.Q)
    done = [info.iteration for info in seen]
    assert done == sorted(done) and done[-1] == 300_000 and len(done) == 5
    assert {info.method for info in seen} == {"q_learning"} and seen[0].total == 300_000
    part = q_learning(mdp, n_steps=b.history.steps[100], rng=8)
    np.testing.assert_array_equal(part.Q, b.history.estimates[100])


def test_v_reference_is_compared_with_max_q(h):
    mdp, sol = h.solved("stochastic")
    est = q_learning(mdp, n_steps=100_000, rng=0, reference=sol.V, checkpoints=[100_000])
    assert est.history.error[0] == pytest.approx(np.max(np.abs(est.V - sol.V)))
