"""MDP / POMDP validation and accessors (src/mdpkit/model.py)."""

from __future__ import annotations

import re

import numpy as np
import pytest
import scipy.sparse as sp

from mdpkit import MDP, POMDP, MDPKitError, worlds
from mdpkit.testing import check_mdp, random_mdp


def two_state() -> tuple[np.ndarray, np.ndarray]:
    P = np.zeros((2, 2, 2))
    P[0, 0] = [0.5, 0.5]
    P[0, 1] = [0.0, 1.0]
    P[1, 0] = [1.0, 0.0]
    P[1, 1] = [0.0, 1.0]
    r = np.array([[0.0, 1.0], [2.0, 3.0]])
    return P, r


def test_dense_and_sparse_inputs_give_the_same_model():
    P, r = two_state()
    a = MDP(P, r, 0.9)
    b = MDP(sp.csr_array(P.reshape(4, 2)), r, 0.9)
    assert isinstance(a.P, sp.csr_array) and a.P.shape == (4, 2)
    np.testing.assert_array_equal(a.dense_P(), P)
    np.testing.assert_array_equal(b.dense_P(), P)
    np.testing.assert_array_equal(a.transition(1).toarray(), P[:, 1, :])
    check_mdp(a)
    check_mdp(b)


def test_sparse_duplicates_are_summed_and_zeros_dropped():
    P = sp.coo_array(
        ([0.25, 0.25, 0.5, 0.0, 1.0], ([0, 0, 0, 0, 1], [1, 1, 0, 0, 1])), shape=(2, 2)
    )
    m = MDP(P, np.zeros((2, 1)), 0.5)
    np.testing.assert_array_equal(m.dense_P()[0, 0], [0.5, 0.5])
    assert m.nnz == 3


def test_model_is_immutable():
    P, r = two_state()
    m = MDP(P, r, 0.9)
    with pytest.raises(ValueError):
        m.r[0, 0] = 5
    with pytest.raises(ValueError):
        m.P.data[0] = 0.3
    with pytest.raises(AttributeError):
        m.gamma = 0.5  # type: ignore[misc]
    r[0, 0] = 99.0  # the model owns a copy
    assert m.r[0, 0] == 0.0


def test_with_reward_broadcasts_state_rewards_and_keeps_the_rest():
    m = worlds.lab("stochastic")
    m2 = m.with_reward(np.arange(16.0))
    assert m2.r.shape == (16, 5)
    np.testing.assert_array_equal(m2.r[:, 3], np.arange(16.0))
    assert m2.P is m.P and m2.geometry is m.geometry and m2.state_labels == m.state_labels
    assert m.r[15, 4] == 1.0  # original untouched
    assert m.with_gamma(0.5).gamma == 0.5


def test_labels_default_and_custom():
    P, r = two_state()
    m = MDP(P, r, 0.9, state_labels=["left", "right"], action_labels=["stay", "go"])
    assert m.state_labels == ("left", "right") and m.action_labels == ("stay", "go")
    assert MDP(P, r, 0.9).action_labels == ("a0", "a1")


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda P, r: (P[:, :, :1], r), r"dense P must have shape \(S, A, S\)"),
        (lambda P, r: (P[0], r), r"dense P must have shape"),
        (lambda P, r: (P, r[:, :1]), r"r must have shape \(S, A\) = \(2, 2\)"),
        (lambda P, r: (_set(P, (1, 0, 1), -0.1), r), r"P\[1, 0, 1\] is -0.1, expected >= 0"),
        (lambda P, r: (_set(P, (0, 1, 0), np.nan), r), r"P\[0, 1, 0\] is nan, expected a finite"),
        (lambda P, r: (_set(P, (0, 1, 0), np.inf), r), r"P\[0, 1, 0\] is inf"),
        (
            lambda P, r: (_set(P, (1, 1, 0), 0.15), r),
            r"P\[1, 1, :\] sums to 1.15, expected 1 \(tolerance 1e-09\)",
        ),
        (lambda P, r: (P, _set(r, (1, 0), np.nan)), r"r\[1, 0\] is nan"),
        (lambda P, r: (P, r.astype(str)), r"r must be a real numeric array"),
        (lambda P, r: (P.astype(str), r), r"P must be a numeric array"),
    ],
)
def test_validation_errors_name_field_and_index(mutate, message):
    P, r = two_state()
    P2, r2 = mutate(P.copy(), r.copy())
    with pytest.raises(MDPKitError, match=message):
        MDP(P2, r2, 0.9)


def _set(a, idx, v):
    a = a.astype(float)
    a[idx] = v
    return a


def test_sparse_validation_errors():
    with pytest.raises(MDPKitError, match=r"rows must be S\*A"):
        MDP(sp.csr_array(np.ones((3, 2)) / 2), np.zeros((1, 1)), 0.9)
    bad = sp.csr_array(np.array([[0.5, 0.5], [0.2, 0.7]]))
    with pytest.raises(MDPKitError, match=r"P\[1, 0, :\] sums to 0.9"):
        MDP(bad, np.zeros((2, 1)), 0.9)
    neg = sp.csr_array(np.array([[1.5, -0.5], [0.0, 1.0]]))
    with pytest.raises(MDPKitError, match=r"P\[0, 0, 1\] is -0.5"):
        MDP(neg, np.zeros((2, 1)), 0.9)
    empty_row = sp.csr_array(np.array([[1.0, 0.0], [0.0, 0.0]]))
    with pytest.raises(MDPKitError, match=r"P\[1, 0, :\] sums to 0"):
        MDP(empty_row, np.zeros((2, 1)), 0.9)


@pytest.mark.parametrize("gamma", [-0.1, 1.01, float("nan"), "high", None])
def test_gamma_out_of_range(gamma):
    P, r = two_state()
    with pytest.raises(MDPKitError, match="gamma"):
        MDP(P, r, gamma)


def test_gamma_one_is_stored_but_refused_by_infinite_horizon_methods():
    import mdpkit

    P, r = two_state()
    m = MDP(P, r, 1.0)
    for fn in (mdpkit.value_iteration, mdpkit.policy_iteration):
        with pytest.raises(MDPKitError, match="gamma = 1 is not supported by"):
            fn(m)
    with pytest.raises(MDPKitError, match="evaluate_policy"):
        mdpkit.evaluate_policy(m, [0, 0])


def test_label_length_errors():
    P, r = two_state()
    with pytest.raises(MDPKitError, match="state_labels has 3 entries, expected 2"):
        MDP(P, r, 0.9, state_labels=["a", "b", "c"])
    with pytest.raises(MDPKitError, match="action_labels has 1 entries, expected 2"):
        MDP(P, r, 0.9, action_labels=["a"])


def test_transition_rejects_bad_action():
    P, r = two_state()
    with pytest.raises(MDPKitError, match=r"action = 2 is not an action \(valid 0..1\)"):
        MDP(P, r, 0.9).transition(2)


def test_step_matches_the_transition_probabilities():
    m = worlds.lab("stochastic")
    n = 200_000
    for x, a in [(0, 1), (5, 0), (15, 4)]:
        y, rew = m.step(np.full(n, x), np.full(n, a), 7)
        freq = np.bincount(y, minlength=16) / n
        np.testing.assert_allclose(freq, m.dense_P()[x, a], atol=4e-3)
        assert np.all(rew == m.r[x, a])


def test_step_scalar_form_and_reproducibility():
    m = random_mdp(50, 3, 4, 0)
    y, rew = m.step(3, 2, 11)
    assert isinstance(y, int) and isinstance(rew, float)
    assert m.dense_P()[3, 2, y] > 0 and rew == m.r[3, 2]
    xs = np.arange(50).repeat(3)
    acts = np.tile(np.arange(3), 50)
    y1, _ = m.step(xs, acts, np.random.default_rng(5))
    y2, _ = m.step(xs, acts, np.random.default_rng(5))
    np.testing.assert_array_equal(y1, y2)
    assert np.all(m.dense_P()[xs, acts, y1] > 0)


def test_step_accepts_column_vectors_and_empty_batches():
    m = worlds.lab("stochastic")
    y, rew = m.step(np.zeros((4, 1), int), np.ones((4, 1), int), 0)
    assert y.shape == (4, 1) and rew.shape == (4, 1)
    y, rew = m.step([], [], 0)
    assert y.shape == (0,) and rew.shape == (0,)


def test_step_errors():
    m = worlds.lab("deterministic")
    with pytest.raises(MDPKitError, match="arrays of equal shape"):
        m.step(np.array([0, 1]), np.array([0]), 0)
    with pytest.raises(MDPKitError, match=r"x must hold integers in 0..15"):
        m.step(16, 0, 0)
    with pytest.raises(MDPKitError, match=r"a must hold integers in 0..4"):
        m.step(0, 5, 0)
    with pytest.raises(MDPKitError, match="rng must be a numpy.random.Generator or an int seed"):
        m.step(0, 0, None)


def pomdp_parts():
    mdp = worlds.lab("stochastic")
    O = np.zeros((16, 5, 2))
    O[:, :, 0] = 1
    O[15, :, :] = [0, 1]
    return mdp, O


def test_pomdp_validates_and_defaults():
    mdp, O = pomdp_parts()
    pm = POMDP(mdp, O, observation_labels=["None", "Goal"])
    assert pm.n_observations == 2 and pm.n_states == 16 and pm.gamma == 0.95
    np.testing.assert_allclose(pm.start, np.full(16, 1 / 16))
    with pytest.raises(MDPKitError, match=r"O must have shape \(S, A, Z\) = \(16, 5, Z\)"):
        POMDP(mdp, O[:, :3])
    bad = O.copy()
    bad[3, 2] = [0.5, 0.4]
    with pytest.raises(MDPKitError, match=r"O\[3, 2, :\] sums to 0.9"):
        POMDP(mdp, bad)
    neg = O.copy()
    neg[1, 1] = [1.5, -0.5]
    with pytest.raises(MDPKitError, match=r"O\[1, 1, 1\] is -0.5"):
        POMDP(mdp, neg)
    with pytest.raises(MDPKitError, match=r"start sums to 0.5"):
        POMDP(mdp, O, start=np.full(16, 1 / 32))
    with pytest.raises(MDPKitError, match=r"start must have shape \(16,\)"):
        POMDP(mdp, O, start=[1.0])
    with pytest.raises(MDPKitError, match="observation_labels has 1 entries"):
        POMDP(mdp, O, observation_labels=["x"])
    with pytest.raises(MDPKitError, match="mdp must be an mdpkit.MDP"):
        POMDP("not a model", O)


# ------------------------------------------------------------- no silent coercion (issue 10)
@pytest.mark.parametrize("gamma", [True, False, np.True_, "0.9", 0.9 + 0j, np.array("0.9")])
def test_gamma_must_be_a_real_number(gamma):
    P, r = two_state()
    with pytest.raises(MDPKitError, match="gamma must be a real number"):
        MDP(P, r, gamma)


def test_numpy_gamma_is_accepted():
    P, r = two_state()
    assert MDP(P, r, np.float32(0.5)).gamma == 0.5
    assert MDP(P, r, np.array(0.25)).gamma == 0.25


def test_complex_transitions_are_refused_dense_and_sparse():
    P, r = two_state()
    with pytest.raises(MDPKitError, match="P must be a numeric array of real numbers"):
        MDP(P.astype(complex), r, 0.9)
    with pytest.raises(MDPKitError, match="P must be a numeric array of real numbers"):
        MDP(sp.csr_array(P.reshape(4, 2).astype(complex)), r, 0.9)


def test_complex_observations_and_start_are_refused():
    m = MDP(*two_state(), 0.9)
    O = np.full((2, 2, 2), 0.5)
    with pytest.raises(MDPKitError, match="O must be a numeric array of real numbers"):
        POMDP(m, O.astype(complex))
    with pytest.raises(MDPKitError, match="start must be a numeric array of real numbers"):
        POMDP(m, O, start=np.array([0.5, 0.5], dtype=complex))


def test_complex_policies_are_refused():
    from mdpkit import evaluate_policy

    m = MDP(*two_state(), 0.9)
    with pytest.raises(MDPKitError, match="policy must be a real numeric array, got dtype complex"):
        evaluate_policy(m, np.array([0, 1], dtype=complex))
    with pytest.raises(MDPKitError, match="policy must be a real numeric array, got dtype complex"):
        evaluate_policy(m, np.full((2, 2), 0.5, dtype=complex))


# ----------------------------------------------------------------- geometry (issue 10.5)
@pytest.mark.parametrize(
    ("fields", "match"),
    [
        ({"layout": "..G"}, "grid layout must be a non-empty list of rows"),
        ({"layout": ("..", ".")}, "rows must be non-empty and of equal length"),
        ({"layout": ("..", ".x")}, "grid layout holds 'x'"),
        ({"cells": np.array([[0.0, 0.0]])}, "grid cells must be an integer array"),
        ({"cells": np.array([0, 0])}, r"grid cells must have shape \(S, 2\)"),
        ({"cells": np.array([[0, 0], [5, 0]])}, r"grid cells\[1\] is \[5, 0\], outside"),
        ({"cells": np.array([[0, 0], [0, 1]]), "layout": (".#", "..")}, "is an obstacle"),
        ({"cells": np.array([[0, 0], [0, 0]])}, "grid cells repeat a cell"),
        ({"n_stages": 0}, "n_stages must be an integer >= 1"),
        ({"n_stages": 2, "stage_titles": ("a",)}, "stage_titles must be 2 strings"),
        ({"n_stages": 2, "stage_goals": (0, 2)}, r"stage_goals\[1\] is 2"),
        ({"stage_goals": (0, 1)}, "stage_goals has 2 entries, expected 1"),
    ],
)
def test_grid_geometry_is_checked_when_made(fields, match):
    from mdpkit.model import Grid

    base = {"layout": ("..", ".."), "cells": np.array([[0, 0], [1, 0]])}
    with pytest.raises(MDPKitError, match=match):
        Grid(**{**base, **fields})


def test_grid_geometry_is_canonical_and_read_only():
    from mdpkit.model import Grid

    g = Grid(layout=["..", ".."], cells=[[0, 0], [1, 0]], stage_goals=(np.int64(1),))
    assert g.layout == ("..", "..") and g.cells.dtype == np.int64
    assert not g.cells.flags.writeable and g.stage_goals == (1,)


@pytest.mark.parametrize(
    ("P", "r", "match"),
    [
        ([[[1.0, 0.0], [0.0, 1.0]], [[1.0, 0.0]]], np.zeros((2, 2)), "P is a ragged list"),
        ([[[1.0, 0.0], [1.0]], [[1.0, 0.0], [0.0, 1.0]]], np.zeros((2, 2)), "P is a ragged"),
        (two_state()[0], [[0.0, 1.0], [2.0]], "r is a ragged list"),
    ],
)
def test_ragged_nested_lists_are_refused(P, r, match):
    with pytest.raises(MDPKitError, match=match):
        MDP(P, r, 0.9)


@pytest.mark.parametrize("unit", ["timedelta64[s]", "timedelta64[ns]", "datetime64[s]"])
def test_time_arrays_are_refused(unit):
    P, r = two_state()
    with pytest.raises(
        MDPKitError, match=re.escape(f"P must be a numeric array of real numbers, got dtype {unit}")
    ):
        MDP(P.astype(unit), r, 0.9)
    with pytest.raises(
        MDPKitError, match=re.escape(f"r must be a real numeric array, got dtype {unit}")
    ):
        MDP(P, r.astype(unit), 0.9)
