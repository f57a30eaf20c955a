"""from_gymnasium refuses malformed tables instead of coercing them (src/mdpkit/io/gym.py)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from mdpkit import MDPKitError
from mdpkit.io.gym import from_gymnasium


def fake_env(table, n_states=2, n_actions=1):
    return SimpleNamespace(
        P=table,
        observation_space=SimpleNamespace(n=n_states),
        action_space=SimpleNamespace(n=n_actions),
    )


GOOD = {0: {0: [(1.0, 1, 0.0, False)]}, 1: {0: [(1.0, 1, 1.0, True)]}}


def test_a_well_formed_table_converts():
    m = from_gymnasium(fake_env(GOOD), 0.9)
    assert m.n_states == 3 and m.state_labels[-1] == "terminal"
    np.testing.assert_array_equal(m.r[:, 0], [0.0, 1.0, 0.0])


@pytest.mark.parametrize(
    ("entry", "match"),
    [
        ((1.0, 1.5, 0.0, False), r"P\[0\]\[0\]\[0\] has next state 1.5, expected an integer"),
        ((1.0, np.float64(1.0), 0.0, False), "has next state 1.0, expected an integer"),
        ((1.0, "1", 0.0, False), "has next state '1', expected an integer"),
        ((1.0, True, 0.0, False), "has next state True, expected an integer"),
        ((1.0, 7, 0.0, False), r"goes to state 7, outside 0\.\.1"),
        ((1 + 0j, 1, 0.0, False), "probability must be a real number"),
        ((1.5, 1, 0.0, False), "probability must be a finite number >= 0 and <= 1"),
        ((1.0, 1, float("nan"), False), "reward must be a finite number"),
        ((1.0, 1, "0", False), "reward must be a real number"),
        ((1.0, 1), r"is \(1.0, 1\), expected \(probability, next_state, reward, terminated\)"),
    ],
)
def test_malformed_entries_are_refused(entry, match):
    table = {0: {0: [entry]}, 1: GOOD[1]}
    with pytest.raises(MDPKitError, match=match):
        from_gymnasium(fake_env(table), 0.9)


def test_numpy_integer_next_states_are_accepted():
    table = {0: {0: [(np.float32(1.0), np.int64(1), np.int32(2), False)]}, 1: GOOD[1]}
    m = from_gymnasium(fake_env(table), 0.9)
    assert m.r[0, 0] == 2.0 and m.dense_P()[0, 0, 1] == 1.0


def test_a_state_count_beyond_the_table_is_refused_before_allocating():
    with pytest.raises(MDPKitError, match="has 2 entries for the 1_000_000_000_000 states"):
        from_gymnasium(fake_env(GOOD, n_states=10**12), 0.9)


def test_a_model_too_big_for_memory_is_refused(monkeypatch):
    import mdpkit._validate

    monkeypatch.setattr(mdpkit._validate, "_physical_memory", lambda: 10)
    with pytest.raises(MDPKitError, match="2 states x 1 actions need about 0.0 GiB, more than"):
        from_gymnasium(fake_env(GOOD), 0.9)
