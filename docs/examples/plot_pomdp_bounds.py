"""
A Cassandra POMDP solved with bounds
====================================

Cassandra's ``.POMDP`` text format is what pomdp-solve and most POMDP benchmarks use.
:func:`mdpkit.io.parse_pomdp` reads it from a string (:func:`mdpkit.io.read_pomdp` from a
file). Below is the classic tiger problem, written out in full: a tiger is behind the left
or the right door; listening costs 1 and is right 85 % of the time; opening the tiger's door
costs 100, the other door pays 10.

:func:`mdpkit.solve_pomdp` is a point-based solver: its ``value`` is a lower bound on the
optimal value at the start belief and ``upper`` an upper bound; it stops when the gap is
within ``rtol`` / ``atol`` or after ``max_seconds``.
"""

import matplotlib.pyplot as plt
import numpy as np

import mdpkit
from mdpkit.io import parse_pomdp

TIGER = """
discount: 0.95
values: reward
states: tiger-left tiger-right
actions: listen open-left open-right
observations: hear-left hear-right
start: uniform

T: listen
identity
T: open-left
uniform
T: open-right
uniform

O: listen
0.85 0.15
0.15 0.85
O: open-left
uniform
O: open-right
uniform

R: listen : * : * : * -1
R: open-left : tiger-left : * : * -100
R: open-left : tiger-right : * : * 10
R: open-right : tiger-left : * : * 10
R: open-right : tiger-right : * : * -100
"""

tiger = parse_pomdp(TIGER)
res = mdpkit.solve_pomdp(tiger, rtol=1e-3, max_seconds=10, rng=0)
print(f"lower bound {res.value:.3f} <= V*(b0) <= upper bound {res.upper:.3f}")
print(f"{len(res.alphas)} alpha vectors, converged: {res.converged}")

# %%
# The value function is the upper envelope of the alpha vectors; over the belief
# ``b = (p, 1 - p)`` each vector is a line (grey). Listening is best near the middle,
# opening a door once the belief is confident enough. At the start belief the two bounds
# are a few hundredths apart.
p = np.linspace(0, 1, 201)
beliefs = np.stack([p, 1 - p], axis=1)
alphas = np.asarray(res.alphas)
fig, ax = plt.subplots(figsize=(6, 3.8))
envelope = (beliefs @ alphas.T).max(axis=1)
for alpha in alphas:
    ax.plot(p, beliefs @ alpha, color="0.8", lw=0.8)
ax.plot(p, envelope, color="C0", lw=2, label="lower bound: the alpha vectors' envelope")
ax.plot([0.5], [res.upper], "v", color="C3", label=f"upper bound at b0 ({res.upper:.2f})")
ax.plot([0.5], [res.value], "^", color="C0", label=f"lower bound at b0 ({res.value:.2f})")
ax.set_xlabel("P(tiger-left)")
ax.set_ylabel("value")
ax.set_ylim(envelope.min() - 3, envelope.max() + 3)
ax.legend(loc="upper center", fontsize="small")
fig.tight_layout()
