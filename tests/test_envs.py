"""Gymnasium interop: from_gymnasium and MDPEnv (src/mdpkit/io/gym.py, envs.py)."""

from __future__ import annotations

import numpy as np
import pytest

import mdpkit
from mdpkit import MDPKitError, worlds
from mdpkit.io.gym import from_gymnasium

gym = pytest.importorskip("gymnasium")


def test_frozen_lake_converts_entry_by_entry():
    env = gym.make("FrozenLake-v1")
    m = from_gymnasium(env, 0.95)
    table = env.unwrapped.P
    assert m.n_states == 17 and m.n_actions == 4 and m.state_labels[-1] == "terminal"
    P = m.dense_P()
    for s in range(16):
        for a in range(4):
            expected = np.zeros(17)
            reward = 0.0
            for p, y, rew, done in table[s][a]:
                expected[16 if done else y] += p
                reward += p * rew
            np.testing.assert_allclose(P[s, a], expected)
            assert m.r[s, a] == pytest.approx(reward)
    np.testing.assert_array_equal(P[16, :, 16], 1.0)
    assert np.all(m.r[16] == 0)


def test_optimal_value_matches_simulation_in_gymnasium_itself():
    env = gym.make("FrozenLake-v1")
    gamma = 0.95
    sol = mdpkit.policy_iteration(from_gymnasium(env, gamma))
    returns = []
    for episode in range(3000):
        s, _ = env.reset(seed=episode)
        total, discount = 0.0, 1.0
        for _ in range(200):
            s, rew, terminated, truncated, _ = env.step(int(sol.policy[s]))
            total += discount * rew
            discount *= gamma
            if terminated or truncated:
                break
        returns.append(total)
    mean, se = np.mean(returns), np.std(returns) / np.sqrt(len(returns))
    assert abs(mean - sol.V[0]) < 4 * se + 0.01


def test_cliff_walking_reward_expectation():
    m = from_gymnasium(gym.make("CliffWalking-v1"), 0.9)
    sol = mdpkit.policy_iteration(m)
    assert sol.V[36] == pytest.approx(-sum(0.9**k for k in range(13)), rel=1e-9)


def test_from_gymnasium_errors():
    with pytest.raises(MDPKitError, match="no transition table"):
        from_gymnasium(object(), 0.9)
    env = gym.make("FrozenLake-v1")
    original = env.unwrapped.P
    broken = {s: dict(v) for s, v in original.items()}
    broken[3][2] = [(1.0, 99, 0.0, False)]
    env.unwrapped.P = broken
    with pytest.raises(MDPKitError, match=r"P\[3\]\[2\]\[0\] goes to state 99"):
        from_gymnasium(env, 0.9)
    broken[3][2] = [(1.0, 2)]
    with pytest.raises(MDPKitError, match=r"expected \(probability, next_state, reward"):
        from_gymnasium(env, 0.9)
    broken[3][2] = original[3][2]
    del broken[4]
    with pytest.raises(MDPKitError, match="no entry for state 4"):
        from_gymnasium(env, 0.9)


def test_mdp_env_follows_the_model_and_the_seed():
    from gymnasium.utils.env_checker import check_env

    from mdpkit.envs import MDPEnv

    m = worlds.lab("stochastic")
    env = MDPEnv(m, horizon=20, terminal_states=[15])
    check_env(env, skip_render_check=True)
    s0, _ = env.reset(seed=3)
    path = [s0]
    for _ in range(5):
        y, rew, term, trunc, _ = env.step(1)
        assert m.dense_P()[path[-1], 1, y] > 0 and rew == m.r[path[-1], 1]
        path.append(y)
    env2 = MDPEnv(m)
    env2.reset(seed=3)
    assert [env2.step(1)[0] for _ in range(5)] == path[1:]
    counts = np.zeros(16)
    env3 = MDPEnv(m, start=np.eye(16)[5])
    env3.reset(seed=0)
    for _ in range(20_000):
        env3.reset()
        counts[env3.step(0)[0]] += 1
    np.testing.assert_allclose(counts / 20_000, m.dense_P()[5, 0], atol=0.01)
    with pytest.raises(MDPKitError, match="action must be an integer in 0..4, got 7"):
        env.step(7)
    with pytest.raises(MDPKitError, match="start sums to 16, expected 1"):
        MDPEnv(m, start=np.ones(16))
    with pytest.raises(MDPKitError, match="horizon must be an integer >= 1, got 0"):
        MDPEnv(m, horizon=0)
    with pytest.raises(MDPKitError, match="horizon must be an integer >= 1, got 2.5"):
        MDPEnv(m, horizon=2.5)
    with pytest.raises(MDPKitError, match=r"terminal_states\[0\] must be an integer in 0..15"):
        MDPEnv(m, terminal_states=[16])
    with pytest.raises(MDPKitError, match="terminal_states must be a sequence"):
        MDPEnv(m, terminal_states=3)


def test_env_refuses_a_start_with_nan():
    """Issue 12: ``MDPEnv(m, start=[nan, ...])`` was accepted."""
    from mdpkit.envs import MDPEnv

    m = worlds.lab("deterministic")
    start = np.r_[np.nan, np.full(15, 1 / 15)]
    with pytest.raises(MDPKitError, match=r"start\[0\] is nan, expected a finite number"):
        MDPEnv(m, start=start)
    with pytest.raises(MDPKitError, match=r"start must have shape \(16,\), got \(3,\)"):
        MDPEnv(m, start=[0.5, 0.5, 0.0])
    with pytest.raises(MDPKitError, match="mdp must be an mdpkit.MDP, got dict"):
        MDPEnv({})
