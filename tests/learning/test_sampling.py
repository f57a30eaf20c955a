"""The walker with restarts (src/mdpkit/learning/sampling.py) that every learner consumes."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from mdpkit import worlds
from mdpkit.learning import sample_transitions


def test_transitions_follow_P_and_the_policy(h):
    mdp = worlds.lab("stochastic")
    pol = h.uniform_policy(mdp)
    pol[:, 4] = 0.4
    pol[:, :4] = 0.15
    tr = sample_transitions(mdp, pol, n_steps=400_000, rng=0)
    np.testing.assert_array_equal(tr.reward, mdp.r[tr.x, tr.a])
    counts = np.bincount(tr.a, minlength=5)
    assert stats.chisquare(counts, pol[0] * len(tr)).pvalue > 1e-3
    dense = mdp.dense_P()
    for x, a in [(0, 1), (5, 2), (10, 3), (15, 0)]:
        sel = (tr.x == x) & (tr.a == a)
        obs = np.bincount(tr.y[sel], minlength=mdp.n_states)
        p = dense[x, a]
        assert np.all(obs[p == 0] == 0)
        assert stats.chisquare(obs[p > 0], p[p > 0] * sel.sum()).pvalue > 1e-3


def test_restarts_are_uniform_and_every_episode_length_steps():
    mdp = worlds.lab("hard_obstacle")
    tr = sample_transitions(mdp, n_steps=300_000, rng=1, episode_length=10)
    assert np.array_equal(np.flatnonzero(tr.restart), np.arange(0, 300_000, 10))
    cont = ~tr.restart[1:]
    np.testing.assert_array_equal(tr.x[1:][cont], tr.y[:-1][cont])
    starts = np.bincount(tr.x[tr.restart], minlength=mdp.n_states)
    assert stats.chisquare(starts).pvalue > 1e-3


def test_start_distribution_and_no_restarts():
    mdp = worlds.lab("deterministic")
    start = np.zeros(16)
    start[[0, 5]] = 0.5
    tr = sample_transitions(mdp, n_steps=10_000, rng=2, episode_length=5, start=start)
    assert set(tr.x[tr.restart].tolist()) == {0, 5}
    once = sample_transitions(mdp, n_steps=1000, rng=2, episode_length=None)
    assert once.restart.tolist() == [True] + [False] * 999


def test_same_seed_same_trajectory_other_seed_other_trajectory():
    mdp = worlds.lab("soft_obstacle")
    a = sample_transitions(mdp, n_steps=70_000, rng=3)
    b = sample_transitions(mdp, n_steps=70_000, rng=np.random.default_rng(3))
    c = sample_transitions(mdp, n_steps=70_000, rng=4)
    for f in ("x", "a", "reward", "y", "restart"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
    assert not np.array_equal(a.x, c.x)
    prefix = sample_transitions(mdp, n_steps=65_537, rng=3)
    np.testing.assert_array_equal(prefix.y, a.y[:65_537])


def test_deterministic_policy_is_followed():
    mdp = worlds.lab("deterministic")
    pol = np.arange(16) % 5
    tr = sample_transitions(mdp, pol, n_steps=1000, rng=0)
    np.testing.assert_array_equal(tr.a, pol[tr.x])


def test_bad_policy_is_refused():
    mdp = worlds.lab("deterministic")
    with pytest.raises(ValueError, match=r"behavior\[3\] is 7, expected an action in 0..4"):
        sample_transitions(mdp, np.full(16, 3) + (np.arange(16) == 3) * 4, n_steps=10, rng=0)
