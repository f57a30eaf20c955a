"""``MDP.step`` (src/mdpkit/model.py): the handout's ``MDPStep(M, X, A)`` for scalars and arrays."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from mdpkit import MDP, ValidationError, worlds


def test_scalar_form_returns_python_numbers():
    m = worlds.lab("stochastic")
    y, r = m.step(15, 4, 0)
    assert (y, r) == (15, 1.0) and type(y) is int and type(r) is float
    y, r = m.step(np.int64(3), np.int64(1), np.random.default_rng(0))
    assert isinstance(y, int) and 0 <= y < 16


def test_array_form_returns_arrays_and_rewards():
    m = worlds.lab("soft_obstacle")
    xs = np.arange(16).repeat(5)
    acts = np.tile(np.arange(5), 16)
    ys, rs = m.step(xs, acts, 1)
    assert ys.shape == rs.shape == (80,) and ys.dtype == np.int64
    np.testing.assert_array_equal(rs, m.r[xs, acts])
    dense = m.dense_P()
    assert np.all(dense[xs, acts, ys] > 0)


def test_scalar_and_one_element_array_draw_the_same_sample():
    m = worlds.lab("stochastic")
    for seed in range(20):
        y, _ = m.step(5, 2, seed)
        ys, _ = m.step(np.array([5]), np.array([2]), seed)
        assert ys.tolist() == [y]


@pytest.mark.parametrize("name", ["stochastic", "hard_obstacle"])
def test_frequencies_match_P_in_one_mixed_batch(name):
    """One call over a batch mixing every pair: each pair's successors follow P (chi-square)."""
    m = worlds.lab(name)
    S, A = m.n_states, m.n_actions
    xs = np.tile(np.arange(S).repeat(A), 4000)
    acts = np.tile(np.tile(np.arange(A), S), 4000)
    ys, _ = m.step(xs, acts, 7)
    dense = m.dense_P()
    counts = np.zeros((S, A, S))
    np.add.at(counts, (xs, acts, ys), 1)
    for x in range(S):
        for a in range(A):
            p = dense[x, a]
            assert np.all(counts[x, a][p == 0] == 0)
            if (p > 0).sum() > 1:
                pval = stats.chisquare(counts[x, a][p > 0], 4000 * p[p > 0]).pvalue
                assert pval > 1e-4, (x, a, pval)


def test_rows_with_tiny_probabilities_on_a_sparse_model():
    P = np.zeros((3, 2, 3))
    P[:, 0, 0] = 1.0
    P[:, 1] = [0.001, 0.009, 0.99]
    m = MDP(P, np.zeros((3, 2)), 0.9)
    ys, _ = m.step(np.ones(200_000, dtype=int), np.ones(200_000, dtype=int), 3)
    freq = np.bincount(ys, minlength=3) / ys.size
    np.testing.assert_allclose(freq, [0.001, 0.009, 0.99], atol=5e-4)


def test_same_seed_same_samples_other_seed_other_samples():
    m = worlds.lab("stochastic")
    xs = np.zeros(1000, dtype=int)
    acts = np.full(1000, 2)
    a, _ = m.step(xs, acts, 11)
    b, _ = m.step(xs, acts, np.random.default_rng(11))
    c, _ = m.step(xs, acts, 12)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_empty_integer_batch():
    ys, rs = worlds.lab("deterministic").step(np.array([], int), np.array([], int), 0)
    assert ys.shape == rs.shape == (0,)


@pytest.mark.parametrize(
    "x, a, msg",
    [
        ([0, 1], [0], r"x and a must be scalars or arrays of equal shape, got shapes \(2,\)"),
        ([[0, 1]], [[1], [2]], "arrays of equal shape"),
        ([16], [0], r"x must hold integers in 0..15, got \[16\]"),
        ([-1], [0], r"x must hold integers in 0..15, got \[-1\]"),
        ([0], [5], r"a must hold integers in 0..4, got \[5\]"),
        ([0.5], [1], "x must hold integers in 0..15, got float64"),
    ],
)
def test_bad_states_and_actions(x, a, msg):
    with pytest.raises(ValidationError, match=msg):
        worlds.lab("deterministic").step(np.array(x), np.array(a), 0)


def test_rng_is_required():
    with pytest.raises(ValidationError, match="rng must be a numpy.random.Generator or an int"):
        worlds.lab("deterministic").step(0, 0, None)
