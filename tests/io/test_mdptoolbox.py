"""``from_mdptoolbox``: pymdptoolbox's examples give the same optimum as its PolicyIteration.

The oracle is pymdptoolbox's ``PolicyIteration`` (exact evaluation by a linear solve), never
its ``ValueIteration``, whose stopping rule returns values short of V*. Each optimum is also
checked against an exact linear solve of mdpkit's own policy.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

import mdpkit
from mdpkit.errors import ValidationError
from mdpkit.io import from_mdptoolbox
from mdpkit.planning.kernels import policy_optimal

example = pytest.importorskip("mdptoolbox.example")
toolbox = pytest.importorskip("mdptoolbox.mdp")

# pymdptoolbox's own input check compares sparse matrices with 0, which scipy warns about.
pytestmark = pytest.mark.filterwarnings("ignore::scipy.sparse.SparseEfficiencyWarning")


@pytest.fixture
def seeded_numpy():
    """Seed numpy's global state, which pymdptoolbox's ``rand`` draws from; restore it after."""
    state = np.random.get_state()  # noqa: NPY002
    yield lambda seed: np.random.seed(seed)  # noqa: NPY002
    np.random.set_state(state)  # noqa: NPY002


def _toolbox_pi(P, R, gamma):
    pi = toolbox.PolicyIteration(P, R, gamma)
    pi.run()
    return np.array(pi.V), np.array(pi.policy)


def _check_same_optimum(P, R, gamma):
    V_tb, policy_tb = _toolbox_pi(P, R, gamma)
    m = from_mdptoolbox(P, R, gamma)
    sol = mdpkit.policy_iteration(m)
    np.testing.assert_allclose(sol.V, V_tb, rtol=1e-9, atol=1e-9)
    exact = mdpkit.evaluate_policy(m, sol.policy, method="exact")
    np.testing.assert_allclose(sol.V, exact, rtol=1e-12, atol=1e-12)
    assert policy_optimal(sol.Q, policy_tb).all()
    np.testing.assert_array_equal(sol.policy, policy_tb)
    return m


@pytest.mark.parametrize("gamma", [0.5, 0.9, 0.99])
@pytest.mark.parametrize("sparse", [False, True])
def test_forest(gamma, sparse):
    P, R = example.forest(S=7, r1=4, r2=2, p=0.1, is_sparse=sparse)
    m = _check_same_optimum(P, R, gamma)
    assert (m.n_states, m.n_actions) == (7, 2)


@pytest.mark.parametrize("gamma", [0.5, 0.9, 0.96])
def test_small(gamma):
    P, R = example.small()
    _check_same_optimum(P, R, gamma)


def test_small_hand_values():
    """small() at gamma 0.9, solved by hand: V* = (I - 0.9 P_pi)^{-1} r_pi for pi = (1, 0)."""
    P, R = example.small()
    P_pi = np.array([P[1][0], P[0][1]])
    r_pi = np.array([R[0, 1], R[1, 0]])
    V_star = np.linalg.solve(np.eye(2) - 0.9 * P_pi, r_pi)
    sol = mdpkit.policy_iteration(from_mdptoolbox(P, R, 0.9))
    np.testing.assert_allclose(sol.V, V_star, rtol=1e-12)
    np.testing.assert_array_equal(sol.policy, [1, 0])


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("sparse", [False, True])
def test_rand(seed, sparse, seeded_numpy):
    seeded_numpy(seed)
    P, R = example.rand(12, 3, is_sparse=sparse)
    _check_same_optimum(P, R, 0.9)


def test_transition_reward_is_its_expectation(seeded_numpy):
    seeded_numpy(3)
    P, R = example.rand(6, 2)
    m = from_mdptoolbox(P, R, 0.9)
    for x in range(6):
        for a in range(2):
            assert m.r[x, a] == pytest.approx(float(P[a, x] @ R[a, x]), rel=1e-12)
            np.testing.assert_allclose(m.dense_P()[x, a], P[a, x], rtol=0, atol=0)


def test_state_reward_equals_its_repeated_state_action_form():
    P, R = example.forest(S=4)
    R_state = R[:, 0]
    a = from_mdptoolbox(P, R_state, 0.9)
    b = from_mdptoolbox(P, np.repeat(R_state[:, None], 2, axis=1), 0.9)
    np.testing.assert_array_equal(a.r, b.r)
    assert (a.P != b.P).nnz == 0


def test_dense_and_sparse_inputs_build_the_same_model():
    P, R = example.forest(S=5)
    P_sparse, _ = example.forest(S=5, is_sparse=True)
    a = from_mdptoolbox(P, R, 0.8)
    b = from_mdptoolbox(P_sparse, R, 0.8)
    c = from_mdptoolbox(list(P), R, 0.8)
    for other in (b, c):
        np.testing.assert_array_equal(a.dense_P(), other.dense_P())
        np.testing.assert_array_equal(a.r, other.r)


@pytest.mark.parametrize(
    ("P", "R", "match"),
    [
        (np.ones((2, 3)), np.zeros(3), r"P must have shape \(A, S, S\).*got shape \(2, 3\)"),
        ([np.eye(2), np.eye(3)], np.zeros(2), r"P\[1\] has shape \(3, 3\), expected \(2, 2\)"),
        ([], np.zeros(2), "P has no actions"),
        ([np.eye(2), np.ones(2)], np.zeros(2), r"P\[1\] must be a 2-D"),
        ([np.eye(2)], np.zeros(3), r"R has shape \(3,\), expected \(S,\) = \(2,\)"),
        ([np.eye(2)], [np.eye(2), np.eye(2)], r"R has 2 blocks .* expected 1"),
        ([np.eye(2)], np.array(["a", "b"]), "R must be a numeric array"),
        ([np.full((2, 2), 0.4)], np.zeros(2), r"P\[0, 0, :\] sums to 0\.8.*P\[a\]\[x, y\]"),
    ],
)
def test_bad_input_names_the_argument(P, R, match):
    with pytest.raises(ValidationError, match=match):
        from_mdptoolbox(P, R, 0.9)


def test_sparse_list_of_rewards_matches_dense():
    P = np.array([[[0.5, 0.5], [0.0, 1.0]], [[1.0, 0.0], [0.3, 0.7]]])
    R = np.array([[[1.0, 2.0], [0.0, 3.0]], [[4.0, 0.0], [5.0, 6.0]]])
    dense = from_mdptoolbox(P, R, 0.9)
    sparse = from_mdptoolbox([sp.csr_matrix(p) for p in P], [sp.csr_matrix(q) for q in R], 0.9)
    np.testing.assert_allclose(dense.r, [[1.5, 4.0], [3.0, 0.3 * 5 + 0.7 * 6]])
    np.testing.assert_array_equal(dense.r, sparse.r)
