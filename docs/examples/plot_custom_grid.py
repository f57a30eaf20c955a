"""
A custom grid world from an ASCII map
=====================================

:func:`mdpkit.worlds.grid` turns a list of strings into an :class:`mdpkit.MDP`: ``.`` is a
free cell, ``#`` an obstacle, ``~`` a puddle (every action taken there earns
``puddle_reward``) and ``G`` a goal (``NoOp`` there earns ``goal_reward``). Each move
succeeds with probability ``success``, stays put with probability ``fail`` and slips to a
free neighbouring cell with probability ``slip``.
"""

import matplotlib.pyplot as plt

import mdpkit
from mdpkit import plot, worlds

layout = [
    "......",
    ".##.~.",
    ".#..~.",
    "...#.G",
]
m = worlds.grid(layout, success=0.8, fail=0.1, slip=0.1, gamma=0.95)
print(m)

# %%
# Solve it exactly. :func:`mdpkit.solve` picks policy iteration for a model this small; the
# solution carries the optimal values ``V`` (S,), the Q-values ``Q`` (S, A) and the policy.
sol = mdpkit.solve(m)
print(f"{sol.method}: {sol.iterations} iterations, Bellman residual {sol.residual:.1e}")

fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), layout="constrained")
plot.values(m, sol.V, ax=axes[0], title="optimal values V*")
plot.policy(m, sol.policy, ax=axes[1], title="optimal policy")
