"""RockSample (Smith & Simmons 2004) against hand-worked transitions and observations."""

from __future__ import annotations

import math

import numpy as np
import pytest

import mdpkit
from mdpkit.errors import MDPKitError

N, S_, E, W, SAMPLE, CHECK0 = 0, 1, 2, 3, 4, 5


@pytest.fixture(scope="module")
def rs() -> mdpkit.POMDP:
    return mdpkit.worlds.rocksample(4, 4)


def state(x: int, y: int, m: int, n: int = 4, k: int = 4) -> int:
    return (x + n * y) * (1 << k) + m


def nxt(p: mdpkit.POMDP, s: int, a: int) -> dict[int, float]:
    r = p.mdp.P[[s * p.n_actions + a]].tocoo()
    return {int(c): float(v) for c, v in zip(r.col, r.data, strict=True) if v}


def test_sizes(rs):
    assert (rs.n_states, rs.n_actions, rs.n_observations) == (257, 9, 3)
    assert mdpkit.worlds.rocksample(5, 5).n_states == 801
    assert rs.mdp.action_labels[:6] == ("North", "South", "East", "West", "Sample", "Check0")
    # the robot starts at (0, 2) knowing nothing about the rocks
    np.testing.assert_allclose(rs.start[state(0, 2, 0) : state(0, 2, 0) + 16], 1 / 16)


def test_moves_walls_and_the_exit(rs):
    assert nxt(rs, state(1, 2, 5), N) == {state(1, 3, 5): 1.0}
    assert nxt(rs, state(1, 3, 5), N) == {state(1, 3, 5): 1.0}
    assert nxt(rs, state(0, 0, 9), W) == {state(0, 0, 9): 1.0}
    assert nxt(rs, state(3, 2, 9), E) == {256: 1.0} and rs.mdp.r[state(3, 2, 9), E] == 10
    assert rs.mdp.r[state(2, 2, 9), E] == 0
    assert all(nxt(rs, 256, a) == {256: 1.0} for a in range(9))
    assert np.all(rs.mdp.r[256] == 0)


def test_sampling(rs):
    # rock 0 is at (3, 1): good (bit 0 set) -> +10 and it turns bad; bad -> -10, no change
    assert nxt(rs, state(3, 1, 0b1011), SAMPLE) == {state(3, 1, 0b1010): 1.0}
    assert rs.mdp.r[state(3, 1, 0b1011), SAMPLE] == 10
    assert nxt(rs, state(3, 1, 0b1010), SAMPLE) == {state(3, 1, 0b1010): 1.0}
    assert rs.mdp.r[state(3, 1, 0b1010), SAMPLE] == -10
    assert rs.mdp.r[state(0, 0, 0b1111), SAMPLE] == -10  # no rock there


def test_checks_are_noisy_with_distance(rs):
    # from (0, 2) rock 0 at (3, 1) is sqrt(10) away: right with (1 + 2^(-d/20)) / 2
    right = (1 + 2 ** (-math.sqrt(10) / 20)) / 2
    np.testing.assert_allclose(rs.O[state(0, 2, 0b0001), CHECK0], [right, 1 - right, 0])
    np.testing.assert_allclose(rs.O[state(0, 2, 0b0000), CHECK0], [1 - right, right, 0])
    np.testing.assert_allclose(rs.O[state(3, 1, 0b0001), CHECK0], [1, 0, 0])  # on the rock
    assert nxt(rs, state(0, 2, 3), CHECK0) == {state(0, 2, 3): 1.0}
    assert np.all(rs.O[:, :5, 2] == 1.0)


def test_bad_arguments():
    with pytest.raises(MDPKitError, match="n must be an integer >= 1"):
        mdpkit.worlds.rocksample(0, 1)
    with pytest.raises(MDPKitError, match="rocks must be distinct cells"):
        mdpkit.worlds.rocksample(3, 2, rocks=[(0, 0), (0, 0)])
    with pytest.raises(MDPKitError, match=r"rocks\[0\] = \(5, 0\) is outside"):
        mdpkit.worlds.rocksample(3, 1, rocks=[(5, 0)])


def test_other_sizes_are_seeded(tmp_path):
    a, b = mdpkit.worlds.rocksample(3, 2, rng=1), mdpkit.worlds.rocksample(3, 2, rng=1)
    assert abs(a.mdp.P - b.mdp.P).max() == 0
    path = mdpkit.io.write_pomdp(a, tmp_path / "rs.POMDP")
    back = mdpkit.io.read_pomdp(path)
    assert abs(back.mdp.P - a.mdp.P).max() < 1e-12
    np.testing.assert_allclose(back.O, a.O)
    np.testing.assert_allclose(back.mdp.r, a.mdp.r)
