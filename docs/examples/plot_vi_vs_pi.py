"""
Value iteration against policy iteration
========================================

Both planners reach the same optimum; they get there differently. Value iteration applies
the Bellman operator until the sweep-to-sweep change is small enough to guarantee
``max |V - V*| <= tol``; policy iteration alternates an exact evaluation (a sparse LU
solve) with a greedy improvement and stops when the policy is stable, usually after a handful
of steps. The ``callback`` receives a :class:`mdpkit.Progress` record after every
iteration.
"""

import matplotlib.pyplot as plt
import numpy as np

import mdpkit
from mdpkit import worlds

m = worlds.lab("stochastic")
exact = mdpkit.policy_iteration(m)

vi_error = []


def record_vi(info):
    """Keep the error of each value-iteration sweep."""
    vi_error.append(np.max(np.abs(info.value - exact.V)))


pi_error = []


def record_pi(info):
    """Keep the error of each policy-iteration step."""
    pi_error.append(np.max(np.abs(info.value - exact.V)))


vi = mdpkit.value_iteration(m, tol=1e-8, callback=record_vi)
pi = mdpkit.policy_iteration(m, callback=record_pi)
print(f"value iteration : {vi.iterations:4d} sweeps, {vi.seconds * 1e3:.1f} ms")
print(f"policy iteration: {pi.iterations:4d} steps,  {pi.seconds * 1e3:.1f} ms")
print("same policy:", bool(np.array_equal(vi.policy, pi.policy)))
print("max |V_vi - V_pi| =", float(np.max(np.abs(vi.V - pi.V))))

# %%
# The error against the exact optimum, iteration by iteration: value iteration converges
# geometrically at rate ``gamma``, policy iteration reaches machine precision in a few steps.
fig, ax = plt.subplots(figsize=(6, 3.6))
ax.semilogy(np.maximum(vi_error, 1e-16), label="value iteration")
ax.semilogy(np.maximum(pi_error, 1e-16), "o-", label="policy iteration")
ax.set_xlabel("iteration")
ax.set_ylabel(r"$\max_x |V(x) - V^*(x)|$")
ax.legend()
fig.tight_layout()
