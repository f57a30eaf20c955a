"""
Q-learning curves
=================

:func:`mdpkit.q_learning` learns ``Q`` from sampled transitions under a behaviour policy
(uniformly random by default). Given the exact ``Q*`` as ``reference``, its
``history.error`` records ``max |Q - Q*|`` at checkpoints, which
:func:`mdpkit.plot.learning_curve` draws. Randomness comes only from ``rng``: the same seed
gives the same curve.
"""

import mdpkit
from mdpkit import plot, worlds

m = worlds.lab("stochastic")
star = mdpkit.policy_iteration(m)

runs = {}
for behavior in ("uniform", mdpkit.EpsilonGreedy(0.2)):
    est = mdpkit.q_learning(
        m, n_steps=200_000, rng=0, behavior=behavior, reference=star.Q, checkpoints=40
    )
    name = behavior if isinstance(behavior, str) else "epsilon-greedy (0.2)"
    runs[name] = est
    print(f"{name:22s} final max |Q - Q*| = {est.history.error[-1]:.3f}")

fig = plot.learning_curve(runs, title="Q-learning on the stochastic lab world")
