"""
Inverse RL: LP against maximum likelihood
=========================================

:func:`mdpkit.lp_irl` recovers a state reward ``r`` (S,) under which a given policy is
optimal (Ng & Russell's linear program, problem (13) of the handout);
:func:`mdpkit.ml_irl` recovers a state-action reward ``r`` (S, A) from sampled
demonstrations of a softmax demonstrator, in closed form. See the user guide page on
inverse RL for what each can and cannot express.
"""

import mdpkit
from mdpkit import plot, worlds

m = worlds.lab("soft_obstacle")
sol = mdpkit.solve(m)

r_lp = mdpkit.lp_irl(m, sol.policy)
demos = mdpkit.sample_demonstrations(m, 3200, eta=10.0, rng=0)
r_ml = mdpkit.ml_irl(m, demos, eta=10.0)

for name, r in (("LP IRL", r_lp), ("ML IRL", r_ml)):
    rebuilt = mdpkit.solve(m.with_reward(r))
    agree = (rebuilt.policy == sol.policy).mean()
    print(f"{name}: reward shape {r.shape}, policy agrees in {agree:.0%} of states")

# %%
# LP IRL: the true reward, the recovered one, and the policy it induces. Dark arrows are the
# chosen actions, light ones ties; an orange frame marks a state whose chosen action is not
# optimal for the true reward (the puddle tie described in the user guide).
fig = plot.irl_comparison(m, r_lp, title="LP IRL (state reward)")

# %%
# ML IRL returns a state-action reward, so it can also say which action to take at the goal.
fig = plot.irl_comparison(m, r_ml, title="ML IRL (state-action reward)")
