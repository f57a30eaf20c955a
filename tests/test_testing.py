"""The conformance check runs over every kind of model mdpkit builds (src/mdpkit/testing.py)."""

from __future__ import annotations

import pytest

from mdpkit import io, worlds
from mdpkit.testing import check_mdp, random_mdp


def every_model(pomdp_dir):
    for name in worlds.LAB_WORLDS:
        yield name, worlds.lab(name)
    yield "sequential", worlds.sequential(worlds.lab("hard_obstacle"), [9, 14, 9])
    yield "grid", worlds.grid(["..#~", "G..."], 0.5, 0.3, 0.2, gamma=0.9)
    yield "lab_pomdp", worlds.lab_pomdp().mdp
    yield "random", random_mdp(40, 3, 4, 0)
    if pomdp_dir.is_dir():
        for path in sorted(pomdp_dir.glob("*.POMDP")):
            yield path.name, io.read_pomdp(path).mdp


def test_every_buildable_model_passes(pomdp_data):
    names = []
    for name, mdp in every_model(pomdp_data):
        check_mdp(mdp)
        names.append(name)
    assert len(names) == 8 + 14  # 8 built here, 14 shared Cassandra files


def test_gymnasium_models_pass():
    gym = pytest.importorskip("gymnasium")
    for env_id in ("FrozenLake-v1", "CliffWalking-v1"):
        check_mdp(io.from_gymnasium(gym.make(env_id), 0.9))


def test_a_broken_model_is_caught():
    m = worlds.lab("stochastic")
    object.__setattr__(m, "state_labels", ("only one",))
    with pytest.raises(AssertionError, match="1 state labels for 16 states"):
        check_mdp(m)
