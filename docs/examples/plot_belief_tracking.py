r"""
Belief tracking in the lab POMDP
================================

:func:`mdpkit.worlds.lab_pomdp` is the goal-sensor POMDP of assignment 1.4: the robot moves
on the stochastic lab world but only senses whether it is at the goal. The belief ``b`` (S,)
is updated after each action ``a`` and observation ``z`` by Bayes' rule,

.. math:: b'(y) \propto O[y, a, z] \sum_x b(x) P[x, a, y],

which :func:`mdpkit.belief_update` computes. :func:`mdpkit.pomdp.simulate_episode` runs one
episode of a belief rule (here QMDP) and keeps every belief, and
:func:`mdpkit.plot.belief_episode` draws them on the grid.
"""

import numpy as np

import mdpkit
from mdpkit import plot, worlds
from mdpkit.pomdp import simulate_episode

pomdp = worlds.lab_pomdp()
b = pomdp.start
b = mdpkit.belief_update(pomdp, b, a=0, z=0)  # move N, do not see the goal
print("belief after one step sums to", round(float(b.sum()), 12))

rule = mdpkit.qmdp_policy(pomdp)
trace = simulate_episode(pomdp, rule, horizon=12, rng=np.random.default_rng(3))
fig = plot.belief_episode(pomdp, trace, max_panels=8, title="QMDP: beliefs along one episode")

# %%
# Monte-Carlo evaluation of the two belief rules of the handout.
for name, r in (("MLS", mdpkit.mls_policy(pomdp)), ("QMDP", rule)):
    ev = mdpkit.evaluate_pomdp_policy(pomdp, r, n_episodes=300, horizon=50, rng=0)
    print(f"{name:5s} mean return {ev.mean:6.2f} (std {ev.std:.2f}), goal {ev.success_rate:.0%}")
