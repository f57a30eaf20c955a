"""Tag (Pineau, Gordon & Thrun 2003) against hand-worked transitions and observations."""

from __future__ import annotations

import numpy as np
import pytest

import mdpkit
from mdpkit.worlds.tag import TAG_ACTIONS, TAG_CELLS

C = 29
NORTH, SOUTH, EAST, WEST, TAG = range(5)


@pytest.fixture(scope="module")
def tag() -> mdpkit.POMDP:
    return mdpkit.worlds.tag()


def row(p: mdpkit.POMDP, x: int, a: int) -> dict[int, float]:
    r = p.mdp.P[[x * p.n_actions + a]].tocoo()
    return {int(c): float(v) for c, v in zip(r.col, r.data, strict=True) if v}


def test_sizes_and_map(tag):
    assert (tag.n_states, tag.n_actions, tag.n_observations) == (870, 5, 30)
    assert len(TAG_CELLS) == 29 and len(set(TAG_CELLS)) == 29
    assert TAG_CELLS[20:23] == ((5, 2), (6, 2), (7, 2)) and TAG_CELLS[28] == (7, 4)
    assert tag.mdp.action_labels == TAG_ACTIONS and tag.gamma == 0.95
    np.testing.assert_allclose(tag.start[: C * C], 1 / 841)
    assert tag.start[C * C :].sum() == 0


def test_opponent_in_a_corner_mostly_stays(tag):
    # robot at cell 0 = (0, 0), opponent at cell 9 = (9, 0): east is a wall (0.4 stays),
    # same row, so north (cell 19) and south (a wall) get 0.2 each; staying 0.2
    assert row(tag, 0 * C + 9, EAST) == pytest.approx({1 * C + 9: 0.8, 1 * C + 19: 0.2})
    assert tag.mdp.r[0 * C + 9, EAST] == -1.0


def test_opponent_moves_away_on_both_axes(tag):
    # robot at cell 5 = (5, 0), opponent at cell 24 = (6, 3): away is east (cell 25) and
    # north (cell 27); the robot goes north to cell 15 = (5, 1)
    assert row(tag, 5 * C + 24, NORTH) == pytest.approx(
        {15 * C + 24: 0.2, 15 * C + 25: 0.4, 15 * C + 27: 0.4}
    )
    # walls stop the robot: south from the bottom row, west from cell 10 = (0, 1)
    assert set(row(tag, 5 * C + 24, SOUTH)) == {5 * C + 24, 5 * C + 25, 5 * C + 27}
    assert {y // C for y in row(tag, 10 * C + 3, WEST)} == {10}
    # north from cell 4 = (4, 1) is a wall (the block is above columns 5-7 only)
    assert {y // C for y in row(tag, 14 * C + 0, NORTH)} == {14}


def test_tag_rewards_and_the_tagged_states(tag):
    same = 7 * C + 7
    assert row(tag, same, TAG) == {C * C + 7: 1.0} and tag.mdp.r[same, TAG] == 10.0
    assert tag.mdp.r[7 * C + 8, TAG] == -10.0
    assert {y // C for y in row(tag, 7 * C + 8, TAG)} == {7}  # the robot stays
    for a in range(5):
        assert row(tag, C * C + 3, a) == {C * C + 3: 1.0} and tag.mdp.r[C * C + 3, a] == 0


def test_observations_are_the_robot_cell_or_same(tag):
    O = tag.O
    assert O[1 * C + 9, NORTH, 1] == 1.0
    assert O[5 * C + 5, TAG, 29] == 1.0 and O[C * C + 12, EAST, 29] == 1.0
    assert np.all(O.max(axis=2) == 1.0)


def test_writes_as_a_cassandra_file_that_reads_back(tag, tmp_path):
    path = mdpkit.io.write_pomdp(tag, tmp_path / "tag.POMDP")
    back = mdpkit.io.read_pomdp(path)
    assert abs(back.mdp.P - tag.mdp.P).max() < 1e-12
    np.testing.assert_allclose(back.O, tag.O)
    np.testing.assert_allclose(back.mdp.r, tag.mdp.r)
    np.testing.assert_allclose(back.start, tag.start)
