"""The conformance checks run over every kind of model mdpkit builds (src/mdpkit/testing.py)."""

from __future__ import annotations

import numpy as np
import pytest

from mdpkit import MDP, POMDP, MDPKitError, io, worlds
from mdpkit.testing import (
    builtin_models,
    check_all,
    check_determinism,
    check_mdp,
    check_pomdp,
    check_sampling,
    random_mdp,
)


def test_every_builtin_model_passes_every_check_without_data_files():
    names = []
    for name, model in builtin_models():
        check_all(model, rng=len(names))
        names.append(name)
    assert names[:8] == [*worlds.LAB_WORLDS, "sequential", "grid", "lab_pomdp", "random"]


def test_every_shared_cassandra_file_passes(pomdp_data):
    if not pomdp_data.is_dir():
        pytest.skip("the shared POMDP data folder is not available")
    paths = sorted(pomdp_data.glob("*.POMDP"))
    assert len(paths) == 14
    for path in paths:
        pomdp = io.read_pomdp(path)
        check_pomdp(pomdp)
        check_sampling(pomdp.mdp, rng=0, max_pairs=16, n_samples=2000)


def test_gymnasium_models_pass():
    gym = pytest.importorskip("gymnasium")
    for env_id in ("FrozenLake-v1", "CliffWalking-v1"):
        check_all(io.from_gymnasium(gym.make(env_id), 0.9))


def test_a_broken_model_is_caught():
    m = worlds.lab("stochastic")
    object.__setattr__(m, "state_labels", ("only one",))
    with pytest.raises(AssertionError, match="1 state labels for 16 states"):
        check_mdp(m)


def test_a_broken_pomdp_is_caught():
    p = worlds.lab_pomdp()
    object.__setattr__(p, "observation_labels", ("a",))
    with pytest.raises(AssertionError, match="1 observation labels for 2 observations"):
        check_pomdp(p)
    q = worlds.lab_pomdp()
    obs = np.array(q.O)
    obs[0, 0] = [0.5, 0.6]
    object.__setattr__(q, "O", obs)
    with pytest.raises(AssertionError, match="a row of O does not sum to 1"):
        check_pomdp(q)


def _with_step(mdp: MDP, step) -> MDP:
    object.__setattr__(mdp, "step", step)
    return mdp


def test_sampling_check_catches_a_biased_sampler():
    m = worlds.lab("stochastic")
    honest = m.step

    def biased(x, a, rng):
        y, reward = honest(x, a, rng)
        flip = rng.random(np.shape(y)) < 0.05
        return np.where(flip, np.asarray(x), y), reward

    with pytest.raises(AssertionError, match=r"step\(\d+, \d+\) sampled state \d+ with frequency"):
        check_sampling(_with_step(m, biased), rng=0)


def test_sampling_check_catches_an_impossible_successor_and_a_wrong_reward():
    m = worlds.lab("deterministic")
    honest = m.step

    def off_by_one(x, a, rng):
        y, reward = honest(x, a, rng)
        return (y + 1) % 16, reward

    with pytest.raises(AssertionError, match=r"where P\[0, 0, y\] = 0"):
        check_sampling(_with_step(m, off_by_one), rng=0)
    m2 = worlds.lab("deterministic")
    honest2 = m2.step
    with pytest.raises(AssertionError, match=r"reward other than r\[x, a\]"):
        check_sampling(_with_step(m2, lambda x, a, rng: (honest2(x, a, rng)[0], 0.5)), rng=0)


@pytest.mark.parametrize("seed", range(20))
def test_sampling_check_accepts_a_correct_sampler(seed):
    """The stated tolerance (6 sigma + 1/n) gives no false alarm over many seeds and models."""
    check_sampling(random_mdp(30, 3, 5, seed), rng=seed, n_samples=1000)


def test_determinism_check_catches_hidden_global_state():
    m = worlds.lab("stochastic")
    honest = m.step
    hidden = np.random.default_rng(123)

    def leaky(x, a, rng):
        return honest(x, a, hidden)

    with pytest.raises(AssertionError, match="two runs with seed 0 gave different step sequences"):
        check_determinism(_with_step(m, leaky), 0)


def test_checks_refuse_what_is_not_a_model():
    with pytest.raises(MDPKitError, match="mdp must be an mdpkit.MDP, got dict"):
        check_mdp({})
    with pytest.raises(MDPKitError, match="pomdp must be an mdpkit.POMDP, got MDP"):
        check_pomdp(worlds.lab("stochastic"))
    with pytest.raises(MDPKitError, match="n_samples must be an integer >= 1, got 0"):
        check_sampling(worlds.lab("stochastic"), n_samples=0)
    with pytest.raises(MDPKitError, match="n_states must be an integer >= 1, got 2.5"):
        random_mdp(2.5, 2, 2, 0)
    assert isinstance(worlds.lab_pomdp(), POMDP)
