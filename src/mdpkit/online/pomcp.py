r"""POMCP: Monte-Carlo tree search over action-observation histories (Silver & Veness 2010).

Each simulation draws a state :math:`s \sim b` from the particle belief and descends the
search tree of histories :math:`h`. At a history node the action maximises the UCB1 score

.. math::

    Q(h, a) + c \sqrt{\frac{\ln N(h)}{N(h, a)}}

(untried actions first, lowest index first); the simulator gives :math:`(s', z, r)` and the
descent follows the child :math:`haz`. The first history not yet in the tree is added (one
node per simulation) and its value estimated by a rollout of the default policy up to
``max_depth``; the discounted return is then backed up along the path,
:math:`Q(h, a) \leftarrow Q(h, a) + (G - Q(h, a)) / N(h, a)`. After the budget, the action
with the highest :math:`Q` at the root is taken. The search loop is compiled (numba) for
compiled simulators, so a simulation costs a few hundred nanoseconds per step.

References
----------
D. Silver and J. Veness, "Monte-Carlo planning in large POMDPs", NIPS 2010.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from mdpkit._validate import choice, integer, nonnegative
from mdpkit.online._builtin import sim_default, sim_step
from mdpkit.online._tree import (
    BAD_STEP,
    FULL,
    OK,
    OnlinePlanner,
    PlanStep,
    bad_step,
    chunk_size,
    raise_bad_step,
    rand,
    root_values,
    variant,
)

__all__ = ["POMCP"]


@njit(cache=True)
def _rollout(
    kind: int,
    params: Any,
    s: int,
    depth: int,
    max_depth: int,
    gamma: float,
    A: int,
    random_rollout: bool,
    n_obs: int,
    info: Any,
) -> tuple[float, int]:
    """Discounted return of the default policy from ``s`` at ``depth`` (status second)."""
    total = 0.0
    disc = 1.0
    while depth < max_depth:
        if random_rollout:
            a = min(int(rand() * A), A - 1)
        else:
            a = sim_default(kind, params, s, rand())
        s2, z, r, done = sim_step(kind, params, s, a, rand())
        if bad_step(s2, z, r, n_obs):
            info[0], info[1], info[2], info[3], info[4] = s, a, s2, z, r
            return 0.0, BAD_STEP
        total += disc * r
        disc *= gamma
        depth += 1
        if done:
            break
        s = s2
    return total, OK


@njit(cache=True)
def _search(
    kind: int,
    params: Any,
    states: Any,
    cum: Any,
    node_visits: Any,
    first_child: Any,
    sibling: Any,
    node_obs: Any,
    ha_visits: Any,
    q: Any,
    n_nodes: int,
    n_sims: int,
    max_depth: int,
    gamma: float,
    c: float,
    A: int,
    random_rollout: bool,
    n_obs: int,
    info: Any,
) -> tuple[int, int, int]:
    """Run up to ``n_sims`` simulations on the tree; returns ``(n_nodes, done, status)``."""
    cap = node_visits.shape[0]
    path_ha = np.empty(max_depth, dtype=np.int64)
    path_r = np.empty(max_depth)
    total_w = cum[-1]
    for sim in range(n_sims):
        if n_nodes >= cap:
            return n_nodes, sim, FULL
        i = min(np.searchsorted(cum, rand() * total_w, side="right"), states.shape[0] - 1)
        s = states[i]
        h = 0
        d = 0
        tail = 0.0
        while d < max_depth:
            base = h * A
            a = -1
            best = -np.inf
            logn = np.log(max(node_visits[h], 1))
            for b in range(A):
                n = ha_visits[base + b]
                if n == 0:
                    a = b
                    break
                v = q[base + b] + c * np.sqrt(logn / n)
                if v > best:
                    best = v
                    a = b
            s2, z, r, done = sim_step(kind, params, s, a, rand())
            if bad_step(s2, z, r, n_obs):
                info[0], info[1], info[2], info[3], info[4] = s, a, s2, z, r
                return n_nodes, sim, BAD_STEP
            path_ha[d] = base + a
            path_r[d] = r
            d += 1
            if done:
                break
            child = first_child[base + a]
            while child >= 0 and node_obs[child] != z:
                child = sibling[child]
            if child < 0:
                child = n_nodes
                n_nodes += 1
                node_obs[child] = z
                sibling[child] = first_child[base + a]
                first_child[base + a] = child
                node_visits[child] = 0
                for b in range(A):
                    first_child[child * A + b] = -1
                    ha_visits[child * A + b] = 0
                    q[child * A + b] = 0.0
                tail, status = _rollout(
                    kind,
                    params,
                    s2,
                    d,
                    max_depth,
                    gamma,
                    A,
                    random_rollout,
                    n_obs,
                    info,
                )
                if status != OK:
                    return n_nodes, sim, status
                break
            h = child
            s = s2
        g = tail
        for j in range(d - 1, -1, -1):
            g = path_r[j] + gamma * g
            ha = path_ha[j]
            ha_visits[ha] += 1
            q[ha] += (g - q[ha]) / ha_visits[ha]
            node_visits[ha // A] += 1
    return n_nodes, n_sims, OK


@dataclass(frozen=True)
class POMCP(OnlinePlanner):
    """Partially observable Monte-Carlo planning (PO-UCT with particle beliefs).

    Parameters
    ----------
    n_simulations : int or None
        Simulations per step (default 1000); with ``seconds`` too, the first reached stops.
    seconds : float or None
        Wall-clock budget per step.
    max_depth : int
        Depth of the tree plus rollout (default 90: :math:`0.95^{90} < 0.01`).
    exploration : float or None
        The UCB constant ``c``; default the simulator's reward span ``hi - lo``.
    rollout : "default" or "random"
        The simulator's default policy or uniform random actions.
    n_particles : int
        Size of the particle belief between steps.
    belief_update : "rejection" or "importance"
        See :mod:`mdpkit.online.particles`.

    Examples
    --------
    >>> import mdpkit
    >>> ev = mdpkit.run_online(mdpkit.worlds.rocksample(4, 4, generative=True),
    ...                        POMCP(n_particles=200), n_episodes=2, horizon=20,
    ...                        n_simulations=200, rng=0)
    >>> ev.n_episodes
    2
    """

    n_simulations: int | None = 1000
    seconds: float | None = None
    max_depth: int = 90
    exploration: float | None = None
    rollout: str = "default"
    n_particles: int = 1000
    belief_update: str = "rejection"
    name: str = "pomcp"

    def __post_init__(self) -> None:
        """Check the configuration."""
        self._check_shared()
        integer(self.max_depth, "max_depth")
        choice(self.rollout, "rollout", ("default", "random"))
        if self.exploration is not None:
            nonnegative(self.exploration, "exploration")

    def plan(
        self,
        sim: Any,
        belief: Any,
        rng: np.random.Generator,
        *,
        n_simulations: int | None = None,
        seconds: float | None = None,
    ) -> PlanStep:
        """Search from ``belief`` (a :class:`~mdpkit.online.ParticleBelief`) and pick an action.

        Cost ``O(n_simulations * max_depth)`` simulator steps.
        """
        from mdpkit.online.generative import CompiledSimulator, reward_span

        bud = self._budget(n_simulations, seconds)
        t0 = time.perf_counter()
        A = sim.n_actions
        n_obs = sim.n_observations or 0
        c = reward_span(sim) if self.exploration is None else float(self.exploration)
        fn = variant(_search, sim, rng)
        kind = sim.kind if isinstance(sim, CompiledSimulator) else -1
        cap = 1024 if bud.n_simulations is None else bud.n_simulations + 2
        node_visits = np.zeros(cap, dtype=np.int64)
        first_child = np.full(cap * A, -1, dtype=np.int64)
        sibling = np.full(cap, -1, dtype=np.int64)
        node_obs = np.full(cap, -1, dtype=np.int64)
        ha_visits = np.zeros(cap * A, dtype=np.int64)
        q = np.zeros(cap * A)
        info = np.zeros(5)
        cum = np.cumsum(belief.weights)
        n_nodes, done = 1, 0
        chunk = 64 if bud.seconds is not None or bud.n_simulations is None else bud.n_simulations
        while True:
            want = chunk
            if bud.n_simulations is not None:
                want = min(want, bud.n_simulations - done)
            if want <= 0:
                break
            n_nodes, ran, status = fn(
                kind,
                sim.params,
                belief.states,
                cum,
                node_visits,
                first_child,
                sibling,
                node_obs,
                ha_visits,
                q,
                n_nodes,
                want,
                self.max_depth,
                sim.discount,
                c,
                A,
                self.rollout == "random",
                n_obs,
                info,
            )
            done += ran
            if status == BAD_STEP:
                raise_bad_step(info, n_obs)
            if status == FULL:
                grow = node_visits.shape[0]
                node_visits = np.concatenate([node_visits, np.zeros(grow, np.int64)])
                first_child = np.concatenate([first_child, np.full(grow * A, -1, np.int64)])
                sibling = np.concatenate([sibling, np.full(grow, -1, np.int64)])
                node_obs = np.concatenate([node_obs, np.full(grow, -1, np.int64)])
                ha_visits = np.concatenate([ha_visits, np.zeros(grow * A, np.int64)])
                q = np.concatenate([q, np.zeros(grow * A)])
            if bud.seconds is not None:
                elapsed = time.perf_counter() - t0
                if elapsed >= bud.seconds:
                    break
                chunk = chunk_size(done, elapsed, bud.seconds - elapsed, chunk)
        values = root_values(q, ha_visits, A)
        if done == 0 or not np.isfinite(values).any():
            s = int(belief.states[int(np.argmax(belief.weights))])
            action = int(sim.default_action(sim.params, s, float(rng.random())))
        else:
            action = int(np.argmax(values))
        return PlanStep(action, done, time.perf_counter() - t0, values)
