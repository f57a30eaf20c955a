"""The softmax demonstrator: src/mdpkit/irl/demonstrations.py."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from mdpkit import MDPKitError, sample_demonstrations, worlds
from mdpkit.irl import boltzmann_policy, demo_counts


def test_same_seed_same_demonstrations(solved):
    mdp, _ = solved["stochastic"]
    a = sample_demonstrations(mdp, 500, 2.0, 7)
    b = sample_demonstrations(mdp, 500, 2.0, np.random.default_rng(7))
    c = sample_demonstrations(mdp, 500, 2.0, 8)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert not np.array_equal(a[1], c[1])


def test_default_covers_every_state_evenly(solved):
    mdp, _ = solved["hard_obstacle"]
    xs, acts = sample_demonstrations(mdp, 15 * 7 + 3, 1.0, 0)
    assert xs.dtype == acts.dtype == np.int64
    counts = np.bincount(xs, minlength=15)
    assert counts.min() == 7 and counts.max() == 8 and counts.sum() == 108
    assert acts.min() >= 0 and acts.max() <= 4


def test_frequencies_follow_the_softmax(solved):
    mdp, sol = solved["stochastic"]
    n_per = 4000
    eta = 1.5
    N = demo_counts(mdp, sample_demonstrations(mdp, 16 * n_per, eta, 3, Q=sol.Q))
    p = boltzmann_policy(sol.Q, eta)
    sd = np.sqrt(p * (1 - p) / n_per)
    assert np.all(np.abs(N / n_per - p) <= 5 * sd + 1e-12)
    z = eta * sol.Q
    expected = np.exp(z - z.max(axis=1, keepdims=True))
    np.testing.assert_allclose(p, expected / expected.sum(axis=1, keepdims=True))


def test_huge_eta_is_stable_and_optimal(solved, optimal_sets):
    mdp, sol = solved["deterministic"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        p = boltzmann_policy(sol.Q, 1e300)
        xs, acts = sample_demonstrations(mdp, 1600, 1e300, 1, Q=sol.Q)
    assert np.all(np.isfinite(p))
    np.testing.assert_allclose(p.sum(axis=1), 1.0)
    assert optimal_sets(sol.Q)[xs, acts].all()
    tied = optimal_sets(sol.Q)[0]
    assert np.count_nonzero(tied) == 2
    np.testing.assert_allclose(p[0][tied], 0.5)  # tied optimal actions share evenly


def test_eta_zero_is_uniform(solved):
    mdp, sol = solved["deterministic"]
    np.testing.assert_allclose(boltzmann_policy(sol.Q, 0.0), 0.2)


def test_explicit_and_uniform_states(solved):
    mdp, _ = solved["deterministic"]
    xs, _ = sample_demonstrations(mdp, 5, 1.0, 0, states=[15, 15, 0, 3, 3])
    assert xs.tolist() == [15, 15, 0, 3, 3]
    xs, _ = sample_demonstrations(mdp, 50, 1.0, 0, states="uniform")
    assert xs.shape == (50,) and 0 <= xs.min() and xs.max() < 16
    xs, acts = sample_demonstrations(mdp, 3, 1.0, 0, states="uniform")
    assert xs.size == acts.size == 3


@pytest.mark.parametrize(
    ("args", "kwargs", "match"),
    [
        ((10, 1.0, 0), {}, r"n is 10, expected n >= S = 16"),
        ((-1, 1.0, 0), {}, r"n must be an integer >= 0, got -1"),
        ((2.5, 1.0, 0), {}, r"n must be an integer >= 0, got 2.5"),
        ((True, 1.0, 0), {}, r"n must be an integer >= 0, got True"),
        ((16, -1.0, 0), {}, r"eta must be a finite number >= 0, got -1.0"),
        ((16, float("inf"), 0), {}, r"eta must be a finite number .*, got inf"),
        ((16, "hot", 0), {}, r"eta must be a real number"),
        ((16, 1.0, None), {}, r"rng must be a numpy.random.Generator or an int seed"),
        ((16, 1.0, -3), {}, r"rng seed must be >= 0"),
        ((3, 1.0, 0), {"states": "everywhere"}, r"states is 'everywhere'"),
        ((3, 1.0, 0), {"states": [0, 1]}, r"states must be a 1-D array of n = 3 states"),
        ((2, 1.0, 0), {"states": [0, 16]}, r"states\[1\] is 16, expected an integer state"),
        ((2, 1.0, 0), {"states": [0.0, 1.0]}, r"states\[0\] is 0.0"),
        ((16, 1.0, 0), {"Q": np.zeros((16, 4))}, r"Q must have shape \(16, 5\), got \(16, 4\)"),
    ],
)
def test_bad_input(args, kwargs, match):
    with pytest.raises(MDPKitError, match=match):
        sample_demonstrations(worlds.lab("deterministic"), *args, **kwargs)


def test_bad_model_and_q():
    with pytest.raises(MDPKitError, match="mdp must be an mdpkit.MDP"):
        sample_demonstrations(None, 16, 1.0, 0)
    with pytest.raises(MDPKitError, match=r"Q\[0, 1\] is nan"):
        boltzmann_policy([[0.0, np.nan]], 1.0)
    with pytest.raises(MDPKitError, match=r"Q must have shape \(S, A\)"):
        boltzmann_policy([0.0, 1.0], 1.0)


def test_a_sample_too_big_for_memory_is_refused_before_allocating(monkeypatch):
    import mdpkit._validate

    monkeypatch.setattr(mdpkit._validate, "_physical_memory", lambda: 24 * 2**30)
    m = worlds.lab("deterministic")
    with pytest.raises(MDPKitError, match="n = 10_000_000_000 demonstrations need about 642.6 GiB"):
        sample_demonstrations(m, 10**10, 5.0, Q=np.zeros((16, 5)), rng=0)
