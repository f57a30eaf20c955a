"""
FrozenLake from Gymnasium
=========================

Gymnasium's toy-text environments publish their model as ``env.unwrapped.P``.
:func:`mdpkit.io.from_gymnasium` reads it into an :class:`mdpkit.MDP` (terminating
transitions go to one extra absorbing state labelled ``"terminal"``), which mdpkit then
solves exactly. :class:`mdpkit.envs.MDPEnv` goes the other way, wrapping any mdpkit model as
a Gymnasium environment.
"""

import gymnasium as gym
import matplotlib.pyplot as plt
import numpy as np

import mdpkit
from mdpkit.io import from_gymnasium

env = gym.make("FrozenLake-v1", map_name="4x4", is_slippery=True)
m = from_gymnasium(env, gamma=0.99)
print(m)
sol = mdpkit.solve(m)
print("P(reach the goal) from the start, optimally:", round(float(sol.V[0]), 4))

# %%
# Check the solution by playing it in the real environment.
rng = np.random.default_rng(0)
wins = 0
n_episodes = 500
for _ in range(n_episodes):
    obs, _ = env.reset(seed=int(rng.integers(2**31)))
    done = False
    while not done:
        obs, reward, terminated, truncated, _ = env.step(int(sol.policy[obs]))
        done = terminated or truncated
    wins += reward > 0
print(f"won {wins} of {n_episodes} episodes ({wins / n_episodes:.0%})")

# %%
# The optimal values and actions on the 4x4 map (the extra terminal state is not drawn).
desc = env.unwrapped.desc.astype(str)
V = sol.V[:16].reshape(4, 4)
arrows = np.array(["<", "v", ">", "^"])[sol.policy[:16]].reshape(4, 4)
fig, ax = plt.subplots(figsize=(4.5, 4.5))
ax.imshow(V, cmap="viridis")
for i in range(4):
    for j in range(4):
        tile = desc[i, j]
        text = tile if tile in "HG" else f"{arrows[i, j]}\n{V[i, j]:.2f}"
        ax.text(j, i, text, ha="center", va="center", color="w")
ax.set_xticks([])
ax.set_yticks([])
ax.set_title("FrozenLake 4x4: V* and the optimal action")
fig.tight_layout()
