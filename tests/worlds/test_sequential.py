"""Task-augmented MDPs for "visit goals in order, then stop" (src/mdpkit/worlds/sequential.py)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mdpkit import MDP, MDPKitError, evaluate_policy, policy_iteration, value_iteration, worlds
from mdpkit.model import ROW_SUM_TOL
from mdpkit.testing import check_mdp, random_mdp

N, S_, E, W, NOOP = range(5)
GAMMA = 0.95
STOP = 1 / (1 - GAMMA)  # value of stopping at the last goal forever


def det() -> MDP:
    return worlds.lab("deterministic")


def next_state(m: MDP, s: int, a: int) -> int:
    """The successor of a deterministic transition (asserts it is deterministic)."""
    row = m.P[[s * m.n_actions + a]]
    assert row.nnz == 1 and row.data[0] == 1.0
    return int(row.indices[0])


def greedy_path(m: MDP, policy: np.ndarray, start: int, n_steps: int) -> list[int]:
    path = [start]
    for _ in range(n_steps):
        path.append(next_state(m, path[-1], int(policy[path[-1]])))
    return path


def reference_model(base: MDP, goals: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """The augmented (P, r) written out with loops, straight from LAB.md's words."""
    S, A = base.n_states, base.n_actions
    k = len(goals)
    dense = base.dense_P()
    P = np.zeros((k * S, A, k * S))
    r = np.zeros((k * S, A))
    puddles = [base.geometry.state_at(i, j) for i, j in base.geometry.cells_of("~")]
    for i in range(k):
        for x in range(S):
            if x in puddles:
                r[i * S + x, :] = base.r[x, :]
            for a in range(A):
                for y in range(S):
                    j = i + 1 if i < k - 1 and y == goals[i] else i
                    P[i * S + x, a, j * S + y] += dense[x, a, y]
    r[(k - 1) * S + goals[-1], NOOP] += 1.0
    return P, r


# ------------------------------------------------------------------ the lab's [10, 16] task
def test_lab_task_10_then_16_has_32_states_and_stochastic_rows():
    m = worlds.sequential(det(), [9, 15])
    check_mdp(m)
    assert (m.n_states, m.n_actions, m.gamma) == (32, 5, GAMMA)
    sums = m.P.sum(axis=1)
    assert sums.shape == (32 * 5,)
    assert np.all(np.abs(sums - 1.0) <= ROW_SUM_TOL)
    assert m.nnz == 2 * det().nnz
    expected_r = np.zeros((32, 5))
    expected_r[16 + 15, NOOP] = 1.0
    np.testing.assert_array_equal(m.r, expected_r)


def test_lab_task_labels_and_geometry():
    m = worlds.sequential(det(), [9, 15])
    assert m.state_labels[0] == "1|g1"
    assert m.state_labels[9] == "10|g1"
    assert m.state_labels[16 + 15] == "16|g2"
    assert m.action_labels == det().action_labels
    geo = m.geometry
    assert geo.n_stages == 2 and geo.n_cells == 16
    assert geo.stage_titles == ("to goal 10", "to goal 16")
    assert geo.stage_goals == (9, 15)
    assert geo.layout == det().geometry.layout


def test_optimal_policy_goes_to_10_first_then_to_16_step_by_step():
    m = worlds.sequential(det(), [9, 15])
    sol = value_iteration(m)
    path = greedy_path(m, sol.policy, start=0, n_steps=8)
    stages = [s // 16 for s in path]
    cells = [s % 16 + 1 for s in path]  # lab labels
    col = [(c - 1) // 4 for c in cells]
    row = [(c - 1) % 4 for c in cells]

    def dist(t: int, goal: int) -> int:
        return abs(row[t] - (goal - 1) % 4) + abs(col[t] - (goal - 1) // 4)

    # three steps to 10 (Manhattan distance from 1), each one closer, still in stage 0 ...
    for t in range(3):
        assert stages[t] == 0 and dist(t + 1, 10) == dist(t, 10) - 1
    # ... arriving in 10 moves on to stage 1 ...
    assert cells[3] == 10 and stages[3] == 1
    assert 16 not in cells[:3]
    # ... then three steps to 16, each one closer ...
    for t in range(3, 6):
        assert stages[t + 1] == 1 and dist(t + 1, 16) == dist(t, 16) - 1
    # ... and stop there.
    assert path[6:] == [16 + 15] * 3
    assert sol.policy[16 + 15] == NOOP
    assert sol.V[0] == pytest.approx(GAMMA**6 * STOP, abs=1e-7)


def test_robot_standing_on_16_in_stage_0_first_goes_to_10():
    m = worlds.sequential(det(), [9, 15])
    sol = value_iteration(m)
    path = greedy_path(m, sol.policy, start=15, n_steps=3)
    assert path[-1] == 16 + 9
    assert sol.V[15] == pytest.approx(GAMMA**6 * STOP, abs=1e-7)


def test_starting_on_the_first_goal_moves_on_at_the_first_step():
    m = worlds.sequential(det(), [9, 15])
    for a in range(5):
        y = next_state(m, 9, a)
        stays = a == NOOP or det().P[[9 * 5 + a]].indices[0] == 9
        assert y == (16 + 9 if stays else y % 16)
        assert y // 16 == (1 if stays else 0)


def test_last_stage_never_changes():
    m = worlds.sequential(worlds.lab("stochastic"), [9, 15, 3])
    coo = m.P.tocoo()
    last = coo.row // 5 >= 32
    assert np.all(coo.col[last] >= 32)


# ------------------------------------------------------------------ against other models
def test_first_stage_values_match_a_hand_built_two_stage_model():
    base = worlds.grid(["..", ".~", ".."], 0.7, 0.1, 0.2)
    goals = [4, 0]
    m = worlds.sequential(base, goals)
    P, r = reference_model(base, goals)
    np.testing.assert_allclose(m.dense_P(), P, atol=1e-15)
    np.testing.assert_array_equal(m.r, r)
    ref = MDP(P, r, base.gamma)
    V = policy_iteration(m).V
    V_ref = policy_iteration(ref).V
    np.testing.assert_allclose(V[: base.n_states], V_ref[: base.n_states], atol=1e-9)
    np.testing.assert_allclose(V, V_ref, atol=1e-9)


def test_deterministic_corridor_closed_form():
    # one row of three cells, 0 | 1 | 2: go right to 2, then back to 0
    base = worlds.grid(["..."], 1.0, 0.0, 0.0)
    V = policy_iteration(worlds.sequential(base, [2, 0])).V
    g = GAMMA
    np.testing.assert_allclose(V[3:], [STOP, g * STOP, g**2 * STOP], atol=1e-9)
    # stage 0: from 2 a stay advances; from 1 a step east advances
    np.testing.assert_allclose(V[:3], [g**4 * STOP, g**3 * STOP, g**3 * STOP], atol=1e-9)


@pytest.mark.parametrize("name", worlds.LAB_WORLDS)
def test_three_goal_task_vi_equals_pi(name):
    base = worlds.lab(name)
    m = worlds.sequential(base, [3, 12, 9])
    vi = value_iteration(m)
    pi = policy_iteration(m)
    np.testing.assert_allclose(vi.V, pi.V, atol=1e-7)
    np.testing.assert_allclose(evaluate_policy(m, vi.policy), pi.V, atol=1e-7)
    np.testing.assert_allclose(evaluate_policy(m, pi.policy), vi.V, atol=1e-7)


def test_one_goal_at_the_lab_goal_is_the_lab_world(lab_world):
    name, base = lab_world
    m = worlds.sequential(base, [base.n_states - 1])
    assert (m.P != base.P).nnz == 0
    np.testing.assert_array_equal(m.r, base.r)
    assert m.geometry.stage_titles == (f"to goal {base.n_states}",)


def test_later_stages_are_the_shorter_task():
    base = worlds.lab("stochastic")
    long = policy_iteration(worlds.sequential(base, [3, 12, 9])).V
    short = policy_iteration(worlds.sequential(base, [12, 9])).V
    np.testing.assert_allclose(long[16:], short, atol=1e-9)


# ------------------------------------------------------------------ repeated goals
def test_return_to_a_goal_10_16_10():
    m = worlds.sequential(det(), [9, 15, 9])
    sol = value_iteration(m)
    path = greedy_path(m, sol.policy, start=0, n_steps=11)
    cells = [s % 16 + 1 for s in path]
    stages = [s // 16 for s in path]
    assert cells.index(10) < cells.index(16)
    assert cells[3] == 10 and stages[3] == 1
    assert cells[6] == 16 and stages[6] == 2
    assert path[9:] == [32 + 9] * 3  # back at 10, stopped
    assert sol.V[0] == pytest.approx(GAMMA**9 * STOP, abs=1e-7)


def test_consecutive_equal_goals_cost_one_step_spent_in_the_goal():
    # [10, 10, 16]: arriving in 10 is the first visit, the next step that stays the second
    twice = value_iteration(worlds.sequential(det(), [9, 9, 15])).V
    once = value_iteration(worlds.sequential(det(), [9, 15])).V
    np.testing.assert_allclose(twice[:16], GAMMA * once[:16], atol=1e-7)
    np.testing.assert_allclose(twice[16:], once, atol=1e-7)
    m = worlds.sequential(det(), [9, 9, 15])
    assert next_state(m, 16 + 9, NOOP) == 32 + 9
    assert next_state(m, 16 + 9, N) == 16 + 8


def test_same_goal_twice_at_the_end_is_arrive_then_stop():
    # [10, 10]: arriving in 10 is the first visit and the rewarded stop there the second
    twice = value_iteration(worlds.sequential(det(), [9, 9])).V
    once = value_iteration(worlds.sequential(det(), [9])).V
    others = np.arange(16) != 9
    np.testing.assert_allclose(twice[:16][others], once[others], atol=1e-7)
    assert twice[9] == pytest.approx(GAMMA * STOP, abs=1e-7)
    np.testing.assert_allclose(twice[16:], once, atol=1e-7)


# ------------------------------------------------------------------ rewards
def test_puddle_penalty_is_kept_in_every_stage():
    base = worlds.lab("soft_obstacle")
    m = worlds.sequential(base, [0, 15, 4])
    for stage in range(3):
        np.testing.assert_array_equal(m.r[stage * 16 + 9], [-1.0] * 5)
    expected = np.zeros((48, 5))
    expected[[9, 25, 41], :] = -1.0
    expected[32 + 4, NOOP] = 1.0
    np.testing.assert_array_equal(m.r, expected)


def test_goal_reward_cell_reward_and_stop_action_options():
    m = worlds.sequential(det(), [2, 5], goal_reward=3.0, cell_reward=np.full(16, -0.1))
    assert m.r[16 + 5, NOOP] == pytest.approx(2.9)
    assert np.count_nonzero(m.r != -0.1) == 1
    m = worlds.sequential(det(), [2, 5], stop_action=W)
    assert m.r[16 + 5, W] == 1.0 and m.r.sum() == 1.0
    full = np.zeros((16, 5))
    full[7, N] = 2.0
    m = worlds.sequential(det(), [1], cell_reward=full)
    assert m.r[7, N] == 2.0


def test_base_goal_reward_is_not_kept():
    m = worlds.sequential(det(), [4])
    assert m.r[15, NOOP] == 0.0 and m.r[4, NOOP] == 1.0


# ------------------------------------------------------------------ any world
def test_hard_obstacle_world_goals_are_its_15_states():
    base = worlds.lab("hard_obstacle")
    m = worlds.sequential(base, [9, 14])
    check_mdp(m)
    assert m.n_states == 30
    assert m.geometry.stage_titles == ("to goal 10", "to goal 15")


def test_model_without_geometry_or_noop():
    base = random_mdp(7, 3, 3, rng=0)
    m = worlds.sequential(base, [1, 6, 1], stop_action=2)
    check_mdp(m)
    assert m.geometry is None
    assert m.state_labels[7] == "0|g2"
    assert m.r[14 + 1, 2] == 1.0 and m.r.sum() == 1.0


def test_big_task_is_built_sparse():
    # a dense (k*S, A, k*S) array here would need 324 GB
    base = worlds.grid(["." * 60] * 60, 0.65, 0.15, 0.2)
    goals = list(range(0, 3600, 144))  # 25 goals
    m = worlds.sequential(base, goals)
    assert m.n_states == 90_000 and m.nnz == 25 * base.nnz


@settings(max_examples=25, deadline=None)
@given(
    layout=st.sampled_from([["...", ".#."], ["..", "~.", ".."], ["....", "#..#"], ["."]]),
    noisy=st.booleans(),
    data=st.data(),
)
def test_matches_the_reference_construction(layout, noisy, data):
    base = worlds.grid(layout) if noisy else worlds.grid(layout, 1.0, 0.0, 0.0)
    S = base.n_states
    goals = data.draw(st.lists(st.integers(0, S - 1), min_size=1, max_size=4))
    m = worlds.sequential(base, goals)
    check_mdp(m)
    P, r = reference_model(base, goals)
    np.testing.assert_allclose(m.dense_P(), P, atol=1e-15)
    np.testing.assert_array_equal(m.r, r)


# ------------------------------------------------------------------ errors
@pytest.mark.parametrize(
    ("goals", "match"),
    [
        ([], r"goals is empty"),
        ([9, 16], r"goals\[1\] = 16 is not a state \(valid 0\.\.15\)"),
        ([-1], r"goals\[0\] = -1 is not a state \(valid 0\.\.15\)"),
        ([9, 1.5], r"goals\[1\] = 1\.5 is not a state index \(an integer in 0\.\.15\)"),
        ([True], r"goals\[0\] = True is not a state index"),
        (["10"], r"goals\[0\] = '10' is not a state index"),
        ("10", r"goals must be a sequence of state indices, got str"),
        (10, r"goals must be a sequence of state indices, got int"),
    ],
)
def test_bad_goals(goals, match):
    with pytest.raises(MDPKitError, match=match):
        worlds.sequential(det(), goals)


def test_goal_where_the_obstacle_is():
    # hard_obstacle has 15 states: index 15 (label 16) does not exist
    with pytest.raises(MDPKitError, match=r"goals\[2\] = 15 is not a state \(valid 0\.\.14\)"):
        worlds.sequential(worlds.lab("hard_obstacle"), [9, 14, 15])


def test_numpy_goals_are_accepted():
    m = worlds.sequential(det(), np.array([9, 15]))
    assert m.n_states == 32


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"goal_reward": float("nan")}, r"goal_reward must be a finite number, got nan"),
        ({"goal_reward": "big"}, r"goal_reward must be a real number, got 'big'"),
        ({"cell_reward": np.zeros(15)}, r"cell_reward must have shape \(S, A\) = \(16, 5\)"),
        ({"cell_reward": np.full((16, 5), np.inf)}, r"cell_reward\[0, 0\] is inf"),
        ({"cell_reward": ["a"] * 16}, r"cell_reward must be a real numeric array"),
        ({"stop_action": 5}, r"stop_action = 5 is not an action \(valid 0\.\.4\)"),
        ({"stop_action": True}, r"stop_action = True is not an action index"),
    ],
)
def test_bad_options(kwargs, match):
    with pytest.raises(MDPKitError, match=match):
        worlds.sequential(det(), [9, 15], **kwargs)


def test_world_must_be_an_mdp():
    with pytest.raises(MDPKitError, match=r"world must be an mdpkit\.MDP, got list"):
        worlds.sequential([[0.0]], [0])


def test_world_without_noop_needs_stop_action():
    with pytest.raises(MDPKitError, match=r"no action labelled 'NoOp'.*pass stop_action="):
        worlds.sequential(random_mdp(4, 2, 2, rng=1), [0])
