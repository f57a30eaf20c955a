"""
The sequential-task scaling study
=================================

:func:`mdpkit.worlds.sequential` builds the task "visit these goals in order, then stop" on
top of a world: a task with ``L`` goals has ``L * S`` states. :func:`mdpkit.scaling.scaling_study`
draws random goal sequences of every length up to ``max_goals``, solves each task and records
how long it took (assignment 1.3 (f) of the lab).
"""

import mdpkit
from mdpkit import plot, worlds
from mdpkit.scaling import scaling_study

base = worlds.lab("deterministic")
task = worlds.sequential(base, [9, 15])  # visit state 10, then state 16 (labels are 1-based)
sol = mdpkit.solve(task)
print(task)
print(f"{task.n_states} states, solved by {sol.method} in {sol.iterations} iterations")

# %%
# A small study (six lengths, three sequences each) keeps this example fast; the
# command ``mdpkit scaling --max-goals 20`` runs a larger one.
result = scaling_study(base, max_goals=6, repeats=3, rng=0)
fig = plot.scaling_curve(result)
