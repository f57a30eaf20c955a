"""Exact finite-horizon value iteration with LP pruning, and the pruning itself."""

from __future__ import annotations

import numpy as np
import pytest

import mdpkit
from mdpkit.errors import MDPKitError, SolverError
from mdpkit.pomdp import (
    blind_lower_bound,
    evaluate_pomdp_policy,
    exact_backup,
    point_backup,
    prune,
    solve_pomdp_exact,
)


def simplex_grid(S: int, n: int) -> np.ndarray:
    """Every belief with coordinates in multiples of ``1/n`` (S = 2 or 3)."""
    if S == 2:
        p = np.linspace(0, 1, n + 1)
        return np.column_stack([p, 1 - p])
    pts = [(i, j, n - i - j) for i in range(n + 1) for j in range(n + 1 - i)]
    return np.array(pts, dtype=float) / n


def test_prune_by_hand():
    W = np.array([[1.0, 0.0], [0.0, 1.0], [0.4, 0.4], [0.6, 0.6], [0.5, 0.5], [0.45, 0.45]])
    np.testing.assert_array_equal(prune(W), [0, 1, 3])
    # [0.45, 0.45] is dominated only by the envelope of two others: the LP finds it
    np.testing.assert_array_equal(prune(W[[0, 1, 5]]), [0, 1])
    np.testing.assert_array_equal(prune(np.zeros((0, 3))), np.zeros(0))
    np.testing.assert_array_equal(prune(np.array([[1.0, 2.0], [1.0, 2.0]])), [0])


@pytest.mark.parametrize("S", [2, 3])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_prune_keeps_the_envelope_and_every_vector_best_somewhere(S, seed):
    rng = np.random.default_rng(seed)
    W = rng.normal(size=(40, S))
    keep = prune(W, tol=1e-10)
    grid = simplex_grid(S, 400 if S == 2 else 60)
    full, kept = (grid @ W.T), (grid @ W[keep].T)
    np.testing.assert_allclose(kept.max(axis=1), full.max(axis=1), atol=1e-9)
    winners = np.unique(full.argmax(axis=1))
    assert set(winners) <= set(keep.tolist())
    assert len(keep) < 40


def test_short_horizons_of_tiger_by_hand(tiger):
    assert solve_pomdp_exact(tiger, horizon=0).value == 0.0
    one = solve_pomdp_exact(tiger, horizon=1)
    assert one.value == pytest.approx(-1.0)  # listen
    np.testing.assert_allclose(one.rule.values(np.array([1.0, 0.0])), 10.0)  # open right
    # two steps: listen twice, -1 - 0.95 (after one listen, opening still loses in expectation)
    two = solve_pomdp_exact(tiger, horizon=2)
    assert two.value == pytest.approx(-1.95)
    assert two.n_vectors == (3, 5) and two.horizon == 2 and two.initial == "zero"


@pytest.mark.parametrize("name", ["tiger", "random"])
def test_the_exact_backup_agrees_with_point_backups(name, tiger, make_random):
    rng = np.random.default_rng(4)
    model = tiger if name == "tiger" else make_random(rng, 4, 3, 3)
    alphas = np.vstack([blind_lower_bound(model), rng.normal(size=(3, model.n_states))])
    exact, _ = exact_backup(model, alphas, tol=1e-12)
    B = rng.dirichlet(np.ones(model.n_states), size=200)
    vecs, _ = point_backup(model, alphas, B)
    np.testing.assert_allclose((B @ exact.T).max(axis=1), np.einsum("ns,ns->n", vecs, B), atol=1e-9)


def test_lower_and_upper_starts_bracket_the_infinite_horizon_value(tiger):
    low = solve_pomdp_exact(tiger, horizon=8, initial="lower")
    up = solve_pomdp_exact(tiger, horizon=8, initial="upper")
    zero = solve_pomdp_exact(tiger, horizon=8)
    # V*(uniform) = 19.3714 (established in test_pointbased.py)
    assert low.value <= 19.3714 <= up.value + up.prune_error
    assert up.value - low.value <= low.tail + up.tail + up.prune_error
    assert zero.tail == pytest.approx(0.95**8 * 100 / 0.05)


def test_a_finite_horizon_policy_is_a_belief_rule(tiger):
    sol = solve_pomdp_exact(tiger, horizon=6)
    ev = evaluate_pomdp_policy(tiger, sol.rule, n_episodes=200, horizon=6, rng=0)
    assert ev.mean == pytest.approx(sol.value, abs=4 * ev.std / np.sqrt(200))


def test_undiscounted_files_allow_finite_horizons_only(data):
    concert = data("concert.POMDP")
    sols = [solve_pomdp_exact(concert, horizon=h) for h in (1, 2, 3)]
    assert all(np.isfinite(s.value) for s in sols) and sols[0].tail == np.inf
    with pytest.raises(MDPKitError, match=r"gamma = 1 is not supported by solve_pomdp_exact"):
        solve_pomdp_exact(concert, horizon=3, initial="lower")


def test_growth_beyond_max_vectors_stops_with_a_clear_error(data):
    with pytest.raises(SolverError, match=r"max_vectors=3"):
        solve_pomdp_exact(data("cheese.95.POMDP"), horizon=5, max_vectors=3)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"horizon": -1}, "horizon must be an integer >= 0, got -1"),
        ({"horizon": 2.0}, "horizon must be an integer >= 0, got 2.0"),
        (
            {"horizon": 2, "initial": "best"},
            "initial must be one of zero, lower, upper; got 'best'",
        ),
        ({"horizon": 2, "tol": -1.0}, "tol must be a finite number >= 0, got -1.0"),
    ],
)
def test_bad_options(tiger, kwargs, message):
    with pytest.raises(MDPKitError, match=message):
        solve_pomdp_exact(tiger, **kwargs)


def test_prune_and_backup_refuse_bad_arrays(tiger):
    with pytest.raises(MDPKitError, match=r"W must be a 2-D array \(K, S\)"):
        prune(np.ones(3))
    with pytest.raises(MDPKitError, match=r"alphas must have shape \(K, 2\) with K >= 1"):
        exact_backup(tiger, np.ones((1, 3)))


def test_public_names_are_exported():
    for name in ("solve_pomdp_exact", "ExactSolution", "solve_pomdp", "belief_update"):
        assert getattr(mdpkit, name).__doc__
