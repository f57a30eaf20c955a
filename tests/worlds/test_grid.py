"""Grid worlds and the four lab worlds (src/mdpkit/worlds/grid.py, lab.py)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mdpkit
from mdpkit import MDPKitError, worlds
from mdpkit.testing import check_mdp
from mdpkit.worlds.grid import grid

N, S, E, W, NOOP = range(5)


def label_of(row: int, col: int, n_rows: int = 4) -> int:
    """Column-major lab label on an obstacle-free grid (1-based)."""
    return col * n_rows + row + 1


def test_every_world_passes_the_conformance_check(lab_world):
    name, m = lab_world
    check_mdp(m)
    assert m.gamma == 0.95
    assert m.action_labels == ("N", "S", "E", "W", "NoOp")


def test_lab_sizes_and_rewards():
    sizes = {"deterministic": 16, "stochastic": 16, "hard_obstacle": 15, "soft_obstacle": 16}
    for name, n in sizes.items():
        m = worlds.lab(name)
        assert m.n_states == n
        goal = n - 1
        expected = np.zeros((n, 5))
        expected[goal, NOOP] = 1.0
        if name == "soft_obstacle":
            expected[9, :] = -1.0
        np.testing.assert_array_equal(m.r, expected)
        assert m.state_labels == tuple(str(i) for i in range(1, n + 1))


def test_deterministic_transitions_entry_by_entry():
    P = worlds.lab("deterministic").dense_P()
    expected = np.zeros((16, 5, 16))
    for col in range(4):
        for row in range(4):
            x = label_of(row, col) - 1
            moves = {
                N: (max(row - 1, 0), col),
                S: (min(row + 1, 3), col),
                E: (row, min(col + 1, 3)),
                W: (row, max(col - 1, 0)),
                NOOP: (row, col),
            }
            for a, (i, j) in moves.items():
                expected[x, a, label_of(i, j) - 1] = 1.0
    np.testing.assert_array_equal(P, expected)
    # spot checks against the handout's figure: from state 1, S -> 2 and E -> 5
    assert P[0, S, 1] == 1 and P[0, E, 4] == 1 and P[0, N, 0] == 1 and P[15, S, 15] == 1


def test_stochastic_corner_cell_by_hand():
    P = worlds.lab("stochastic").dense_P()
    # state 1 (top-left): free neighbours 2 (south) and 5 (east) -> slip 0.1 each
    row_s = np.zeros(16)
    row_s[[0, 1, 4]] = [0.15, 0.65 + 0.10, 0.10]
    np.testing.assert_allclose(P[0, S], row_s)
    row_n = np.zeros(16)
    row_n[[0, 1, 4]] = [0.65 + 0.15, 0.10, 0.10]  # blocked north: intended move stays
    np.testing.assert_allclose(P[0, N], row_n)
    np.testing.assert_allclose(P[0, NOOP], np.eye(16)[0])


def test_stochastic_edge_cell_by_hand():
    P = worlds.lab("stochastic").dense_P()
    # state 2 (left edge, row 1): free neighbours 1, 3, 6 -> slip 0.2/3 each
    third = 0.2 / 3
    row_e = np.zeros(16)
    row_e[[0, 1, 2, 5]] = [third, 0.15, third, 0.65 + third]
    np.testing.assert_allclose(P[1, E], row_e)
    row_w = np.zeros(16)
    row_w[[0, 1, 2, 5]] = [third, 0.65 + 0.15, third, third]
    np.testing.assert_allclose(P[1, W], row_w)


def test_stochastic_interior_cell_by_hand():
    P = worlds.lab("stochastic").dense_P()
    # state 6 (row 1, col 1): neighbours 5 (N), 7 (S), 10 (E), 2 (W) -> slip 0.05 each
    row_n = np.zeros(16)
    row_n[[4, 5, 6, 9, 1]] = [0.65 + 0.05, 0.15, 0.05, 0.05, 0.05]
    np.testing.assert_allclose(P[5, N], row_n)


def test_obstacle_is_not_a_state_and_blocks_moves():
    m = worlds.lab("hard_obstacle")
    P = m.dense_P()
    # state 6 (row 1, col 1) has the obstacle to its east: neighbours 5, 7, 2 only
    third = 0.2 / 3
    row_e = np.zeros(15)
    row_e[[1, 4, 5, 6]] = [third, third, 0.65 + 0.15, third]
    np.testing.assert_allclose(P[5, E], row_e)
    # state 9 is (row 0, col 2); south of it is the obstacle, so S stays put
    assert m.geometry.cells[8].tolist() == [0, 2]
    assert P[8, S, 8] == pytest.approx(0.8)
    # numbering skips the obstacle: state 10 is (row 2, col 2), state 12 is (row 0, col 3)
    assert m.geometry.cells[9].tolist() == [2, 2] and m.geometry.cells[11].tolist() == [0, 3]


def test_custom_noise_and_layout():
    m = worlds.grid(["..#", "G.."], success=0.5, fail=0.5, slip=0.0, gamma=0.9)
    check_mdp(m)
    assert m.n_states == 5 and m.gamma == 0.9
    assert m.r[1, NOOP] == 1.0  # G is at (1, 0): state 2
    np.testing.assert_allclose(m.dense_P()[0, S], np.eye(5)[[0, 1]].T @ [0.5, 0.5])
    single = worlds.grid(["G"])
    assert single.n_states == 1
    np.testing.assert_allclose(single.dense_P()[0, N], [1.0])  # no neighbour: slip stays


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"layout": []}, "layout is empty"),
        ({"layout": ["..", "."]}, "layout row 1 has 1 cells, row 0 has 2"),
        ({"layout": [".x"]}, r"layout\[0\]\[1\] is 'x'"),
        ({"layout": ["##"]}, "layout has no free cell"),
        ({"layout": [".G"], "success": 0.5}, r"success \+ fail \+ slip = 0.85"),
        (
            {"layout": [".G"], "slip": -0.2, "success": 1.0},
            "slip must be a finite number >= 0 and <= 1, got -0.2",
        ),
    ],
)
def test_grid_errors(kwargs, message):
    with pytest.raises(MDPKitError, match=message):
        worlds.grid(**kwargs)


def test_unknown_lab_world_lists_the_valid_ones():
    with pytest.raises(
        MDPKitError,
        match="unknown world 'maze'; valid worlds: deterministic, "
        "stochastic, hard_obstacle, soft_obstacle",
    ):
        worlds.lab("maze")


def _intended(m, x, a):
    P = m.dense_P()
    return int(np.argmax(P[x, a]))  # the intended move carries the largest mass


def test_optimal_policies_are_what_the_handout_expects(lab_world):
    name, m = lab_world
    sol = mdpkit.policy_iteration(m)
    goal = m.n_states - 1
    assert sol.policy[goal] == NOOP
    for x in range(m.n_states):
        if x == goal:
            continue
        a = int(sol.policy[x])
        assert a != NOOP, f"{name}: NoOp chosen away from the goal at state {x + 1}"
        y = _intended(m, x, a)
        assert y != x, f"{name}: state {x + 1} bumps into a wall or obstacle"
        assert sol.V[y] > sol.V[x], f"{name}: state {x + 1} does not head toward the goal"
    # the greedy path along intended moves reaches the goal from state 1
    x, steps = 0, 0
    while x != goal and steps < m.n_states:
        x = _intended(m, x, int(sol.policy[x]))
        steps += 1
    assert x == goal
    if name == "deterministic":
        assert steps == 6  # Manhattan distance from the top-left corner
    if name == "soft_obstacle":
        # around the puddle: no state other than the puddle moves into it
        for x in range(m.n_states):
            if x != 9:
                assert _intended(m, x, int(sol.policy[x])) != 9


def test_deterministic_values_are_discounted_distances():
    m = worlds.lab("deterministic")
    V = mdpkit.policy_iteration(m).V
    for x, (i, j) in enumerate(m.geometry.cells):
        d = (3 - i) + (3 - j)
        assert V[x] == pytest.approx(0.95**d / (1 - 0.95), rel=1e-12)


# ------------------------------------------------------------ refusals before building (10.9)
@pytest.mark.parametrize("layout", [42, None, [1, 2], ("..", 3), {"a": 1}, np.array([".."])])
def test_a_layout_that_is_not_a_list_of_strings_is_refused(layout):
    with pytest.raises(MDPKitError, match="layout must be a list of strings"):
        grid(layout)


@pytest.mark.parametrize("name", ["success", "fail", "slip", "gamma", "goal_reward"])
def test_non_numbers_are_mdpkit_errors(name):
    with pytest.raises(MDPKitError, match=name):
        grid(["..", ".G"], **{name: "a"})


def test_a_layout_beyond_the_memory_limit_is_refused_before_it_is_built():
    import time

    from mdpkit.worlds.grid import BYTES_PER_STATE, DEFAULT_MAX_BYTES

    begin = time.perf_counter()
    with pytest.raises(MDPKitError, match=r"layout has 9000000 free cells: its model needs"):
        grid(["." * 3000] * 3000)
    assert time.perf_counter() - begin < 30  # refused from the layout alone (84 s to build)
    assert DEFAULT_MAX_BYTES // BYTES_PER_STATE > 1_000_000
    with pytest.raises(MDPKitError, match="more than max_bytes"):
        grid(["...."] * 4, max_bytes=15 * BYTES_PER_STATE)
    assert grid(["...."] * 4, max_bytes=16 * BYTES_PER_STATE).n_states == 16


def reference_grid_P(rows, success, fail, slip):
    """The noise model of LAB.md cell by cell, with plain Python loops (an independent reading)."""
    cells = [(i, j) for j in range(len(rows[0])) for i in range(len(rows)) if rows[i][j] != "#"]
    index = {c: k for k, c in enumerate(cells)}
    S = len(cells)
    P = np.zeros((S, 5, S))
    moves = [(-1, 0), (1, 0), (0, 1), (0, -1)]

    def go(x, d):
        c = (cells[x][0] + d[0], cells[x][1] + d[1])
        return index.get(c, x)

    for x in range(S):
        nbs = [y for y in (go(x, d) for d in moves) if y != x]
        for a, d in enumerate(moves):
            P[x, a, go(x, d)] += success
            P[x, a, x] += fail
            for y in nbs:
                P[x, a, y] += slip / len(nbs)
            if not nbs:
                P[x, a, x] += slip
        P[x, 4, x] = 1.0
    return P


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 6), st.integers(1, 6), st.integers(0, 2**32 - 1))
def test_vectorised_build_matches_a_cell_by_cell_reading(h, w, seed):
    rng = np.random.default_rng(seed)
    rows = ["".join(rng.choice(list(".#G~"), w, p=[0.5, 0.25, 0.1, 0.15])) for _ in range(h)]
    if all(c == "#" for r in rows for c in r):
        rows[0] = "." + rows[0][1:]
    m = grid(rows, 0.6, 0.1, 0.3)
    np.testing.assert_allclose(m.dense_P(), reference_grid_P(rows, 0.6, 0.1, 0.3), atol=1e-15)
