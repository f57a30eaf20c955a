r"""AR-DESPOT: anytime regularised search over determinized sparse trees (Ye et al. 2017).

``K`` scenarios are drawn at each step: scenario :math:`\phi` is a start state
:math:`s_\phi \sim b` and a stream of uniforms :math:`u_{\phi,0}, u_{\phi,1}, \dots`, so that
the simulator step at depth :math:`\Delta` is the deterministic
:math:`(s', z, r) = \mathrm{step}(s, a, u_{\phi,\Delta})`. The DESPOT is the tree of all
executions of all scenarios under all policies: a node :math:`b` holds the scenarios
:math:`\Phi_b` consistent with its history. The search maximises the regularised weighted
discounted utility of a policy tree :math:`\pi`,

.. math::

    \nu_\pi(b) = \frac{|\Phi_b|}{K} \gamma^{\Delta(b)} \hat V_\pi(b) - \lambda |\pi|,

keeping at every node a lower bound :math:`\ell(b)` and an upper bound :math:`\mu(b)`. At a
new node, :math:`\ell_0(b) = \frac1K\sum_{\phi\in\Phi_b}\gamma^{\Delta}V_{\pi_0,\phi}` (the
default policy :math:`\pi_0` run on each scenario) and
:math:`\mu(b) = \max\{\ell_0(b), \frac1K\sum_{\phi}\gamma^{\Delta}U(s_\phi)\}` (``U``: the
simulator's upper bound, e.g. the MDP value). A trial descends from the root by
:math:`a^* = \arg\max_a \mu(b, a)` and the child of largest excess uncertainty
:math:`E(b') = \mu(b') - \ell(b') - \frac{|\Phi_{b'}|}{K}\xi\,(\mu(b_0) - \ell(b_0))`, stopping
when it is not positive or at depth ``max_depth``, then backs up

.. math::

    \mu(b) = \max\{\ell_0(b), \max_a \rho(b, a) + \textstyle\sum_{b'} \mu(b')\},\quad
    \rho(b, a) = \frac1K \sum_{\phi\in\Phi_b} \gamma^{\Delta} r(s_\phi, a) - \lambda,

and the same for :math:`\ell`. After the budget (or when :math:`\mu(b_0) = \ell(b_0)`), the
action of largest lower bound at the root is taken.

References
----------
N. Ye, A. Somani, D. Hsu and W. S. Lee, "DESPOT: online POMDP planning with
regularization", JAIR 58, 2017.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from mdpkit._validate import integer, nonnegative, probability
from mdpkit.errors import ValidationError
from mdpkit.online._builtin import sim_default, sim_step, sim_upper
from mdpkit.online._tree import (
    BAD_STEP,
    FULL,
    OK,
    OnlinePlanner,
    PlanStep,
    bad_step,
    chunk_size,
    raise_bad_step,
    variant,
)

__all__ = ["DESPOT"]


@njit(cache=True)
def _rollout(
    kind: int,
    params: Any,
    s: int,
    phi: int,
    d: int,
    D: int,
    gamma: float,
    U: Any,
    V: Any,
    n_obs: int,
    info: Any,
) -> tuple[float, int]:
    """Discounted value (from depth ``d``) of the default policy on scenario ``phi``."""
    total = 0.0
    disc = 1.0
    while d < D:
        a = sim_default(kind, params, s, V[phi, d])
        s2, z, r, done = sim_step(kind, params, s, a, U[phi, d])
        if bad_step(s2, z, r, n_obs):
            info[0], info[1], info[2], info[3], info[4] = s, a, s2, z, r
            return 0.0, BAD_STEP
        total += disc * r
        disc *= gamma
        d += 1
        if done:
            break
        s = s2
    return total, OK


@njit(cache=True)
def _init_node(
    kind: int,
    params: Any,
    node: int,
    depth_: int,
    pool_id: Any,
    pool_s: Any,
    start: int,
    count: int,
    dims: Any,
    fl: Any,
    depth: Any,
    pstart: Any,
    pcount: Any,
    expanded: Any,
    l0: Any,
    lo: Any,
    mu: Any,
    U: Any,
    V: Any,
    info: Any,
) -> int:
    """Set the bounds of a new node holding ``pool[start : start + count]``."""
    D, K, n_obs = dims[0], dims[1], dims[2]
    gamma = fl[0]
    depth[node] = depth_
    pstart[node] = start
    pcount[node] = count
    expanded[node] = False
    if depth_ >= D:
        l0[node] = 0.0
        lo[node] = 0.0
        mu[node] = 0.0
        return OK
    w = gamma**depth_ / K
    low = 0.0
    up = 0.0
    for j in range(start, start + count):
        v, status = _rollout(
            kind, params, pool_s[j], pool_id[j], depth_, D, gamma, U, V, n_obs, info
        )
        if status != OK:
            return status
        low += v
        up += sim_upper(kind, params, pool_s[j])
    l0[node] = w * low
    lo[node] = w * low
    mu[node] = max(w * low, w * up)
    return OK


@njit(cache=True)
def _trials(
    kind: int,
    params: Any,
    n_trials: int,
    dims: Any,
    fl: Any,
    depth: Any,
    pstart: Any,
    pcount: Any,
    expanded: Any,
    l0: Any,
    lo: Any,
    mu: Any,
    sibling: Any,
    node_obs: Any,
    rho: Any,
    lo_a: Any,
    mu_a: Any,
    first_child: Any,
    pool_id: Any,
    pool_s: Any,
    counts: Any,
    U: Any,
    V: Any,
    info: Any,
) -> tuple[int, int]:
    """Run up to ``n_trials`` trials; ``counts = [n_nodes, pool_used]``; ``(done, status)``."""
    D, K, n_obs, A = dims[0], dims[1], dims[2], dims[3]
    gamma, lam, xi = fl[0], fl[1], fl[2]
    cap_n, cap_p = depth.shape[0], pool_id.shape[0]
    path = np.empty(D + 1, dtype=np.int64)
    for trial in range(n_trials):
        if mu[0] - lo[0] <= 1e-10 * (1.0 + abs(lo[0])):
            return trial, OK
        b = 0
        npath = 0
        status = OK
        while depth[b] < D:
            if not expanded[b]:
                need = A * pcount[b]
                if counts[0] + need > cap_n or counts[1] + need > cap_p:
                    status = FULL
                    break
                w = gamma ** depth[b] / K
                s2s = np.empty(pcount[b], dtype=np.int64)
                zs = np.empty(pcount[b], dtype=np.int64)
                ok = np.empty(pcount[b], dtype=np.bool_)
                for a in range(A):
                    ha = b * A + a
                    first_child[ha] = -1
                    total = 0.0
                    for j in range(pcount[b]):
                        p = pstart[b] + j
                        s2, z, r, done = sim_step(
                            kind, params, pool_s[p], a, U[pool_id[p], depth[b]]
                        )
                        if bad_step(s2, z, r, n_obs):
                            info[0], info[1], info[2], info[3], info[4] = pool_s[p], a, s2, z, r
                            return trial, BAD_STEP
                        total += r
                        s2s[j] = s2
                        zs[j] = z
                        ok[j] = not done
                    rho[ha] = w * total - lam
                    order = np.argsort(zs, kind="mergesort")
                    j = 0
                    while j < pcount[b]:
                        if not ok[order[j]]:
                            j += 1
                            continue
                        z = zs[order[j]]
                        start = counts[1]
                        while j < pcount[b] and zs[order[j]] == z:
                            if ok[order[j]]:
                                p = pstart[b] + order[j]
                                pool_id[counts[1]] = pool_id[p]
                                pool_s[counts[1]] = s2s[order[j]]
                                counts[1] += 1
                            j += 1
                        node = counts[0]
                        counts[0] += 1
                        node_obs[node] = z
                        sibling[node] = first_child[ha]
                        first_child[ha] = node
                        st = _init_node(
                            kind,
                            params,
                            node,
                            depth[b] + 1,
                            pool_id,
                            pool_s,
                            start,
                            counts[1] - start,
                            dims,
                            fl,
                            depth,
                            pstart,
                            pcount,
                            expanded,
                            l0,
                            lo,
                            mu,
                            U,
                            V,
                            info,
                        )
                        if st != OK:
                            return trial, st
                    lsum = rho[ha]
                    usum = rho[ha]
                    c = first_child[ha]
                    while c >= 0:
                        lsum += lo[c]
                        usum += mu[c]
                        c = sibling[c]
                    lo_a[ha] = lsum
                    mu_a[ha] = usum
                expanded[b] = True
            astar = 0
            for a in range(1, A):
                if mu_a[b * A + a] > mu_a[b * A + astar]:
                    astar = a
            path[npath] = b
            npath += 1
            root_gap = mu[0] - lo[0]
            best = -1
            best_e = 0.0
            c = first_child[b * A + astar]
            while c >= 0:
                e = mu[c] - lo[c] - pcount[c] / K * xi * root_gap
                if e > best_e:
                    best_e = e
                    best = c
                c = sibling[c]
            if best < 0:
                break
            b = best
        for i in range(npath - 1, -1, -1):
            n = path[i]
            lbest = l0[n]
            ubest = l0[n]
            for a in range(A):
                ha = n * A + a
                lsum = rho[ha]
                usum = rho[ha]
                c = first_child[ha]
                while c >= 0:
                    lsum += lo[c]
                    usum += mu[c]
                    c = sibling[c]
                lo_a[ha] = lsum
                mu_a[ha] = usum
                lbest = max(lbest, lsum)
                ubest = max(ubest, usum)
            lo[n] = lbest
            mu[n] = ubest
        if status == FULL:
            return trial, FULL
    return n_trials, OK


@dataclass(frozen=True)
class DESPOT(OnlinePlanner):
    """Anytime regularised DESPOT (AR-DESPOT) with particle beliefs.

    Parameters
    ----------
    n_simulations : int or None
        Trials per step (default 500); with ``seconds`` too, the first reached stops.
    seconds : float or None
        Wall-clock budget per step.
    n_scenarios : int
        ``K`` (default 500, as the paper).
    max_depth : int
        ``D`` (default 90).
    regularization : float
        ``lambda``, the penalty per policy-tree node (default 0.01).
    xi : float
        Target gap fraction of the excess uncertainty (default 0.95).
    n_particles : int
        Size of the particle belief between steps.
    belief_update : "rejection" or "importance"
    """

    n_simulations: int | None = 500
    seconds: float | None = None
    n_scenarios: int = 500
    max_depth: int = 90
    regularization: float = 0.01
    xi: float = 0.95
    n_particles: int = 1000
    belief_update: str = "rejection"
    name: str = "despot"

    def __post_init__(self) -> None:
        """Check the configuration."""
        self._check_shared()
        integer(self.n_scenarios, "n_scenarios")
        integer(self.max_depth, "max_depth")
        nonnegative(self.regularization, "regularization")
        probability(self.xi, "xi")

    def plan(
        self,
        sim: Any,
        belief: Any,
        rng: np.random.Generator,
        *,
        n_simulations: int | None = None,
        seconds: float | None = None,
    ) -> PlanStep:
        """Build the DESPOT of ``belief`` within the budget and take its best action.

        Cost per trial ``O(D)`` node visits; expanding a node costs
        ``O(A |Phi_b| D)`` simulator steps (the default-policy rollouts of its children).
        """
        from mdpkit.online.generative import CompiledSimulator

        bud = self._budget(n_simulations, seconds)
        t0 = time.perf_counter()
        A, K, D = sim.n_actions, self.n_scenarios, self.max_depth
        n_obs = sim.n_observations or 0
        trials = variant(_trials, sim, rng)
        init = variant(_init_node, sim, rng)
        kind = sim.kind if isinstance(sim, CompiledSimulator) else -1
        phi_states = belief.sample(K, rng)
        U = rng.random((K, D + 1))
        V = rng.random((K, D + 1))
        dims = np.array([D, K, n_obs, A], dtype=np.int64)
        fl = np.array([sim.discount, self.regularization, self.xi])
        cap_n, cap_p = 64 + 4 * A * K, 4 * A * K + K
        depth = np.zeros(cap_n, np.int64)
        pstart = np.zeros(cap_n, np.int64)
        pcount = np.zeros(cap_n, np.int64)
        expanded = np.zeros(cap_n, np.bool_)
        l0, lo, mu = np.zeros(cap_n), np.zeros(cap_n), np.zeros(cap_n)
        sibling = np.full(cap_n, -1, np.int64)
        node_obs = np.full(cap_n, -1, np.int64)
        rho, lo_a, mu_a = np.zeros(cap_n * A), np.zeros(cap_n * A), np.zeros(cap_n * A)
        first_child = np.full(cap_n * A, -1, np.int64)
        pool_id = np.zeros(cap_p, np.int64)
        pool_s = np.zeros(cap_p, np.int64)
        pool_id[:K] = np.arange(K)
        pool_s[:K] = phi_states
        counts = np.array([1, K], dtype=np.int64)
        info = np.zeros(5)
        for s in phi_states[: min(K, 64)]:
            if not np.isfinite(sim.upper(sim.params, int(s))):
                raise ValidationError(
                    "DESPOT needs a finite upper bound; the simulator's is not finite "
                    "(an explicit model needs gamma < 1)"
                )
        st = init(
            kind,
            sim.params,
            0,
            0,
            pool_id,
            pool_s,
            0,
            K,
            dims,
            fl,
            depth,
            pstart,
            pcount,
            expanded,
            l0,
            lo,
            mu,
            U,
            V,
            info,
        )
        if st == BAD_STEP:
            raise_bad_step(info, n_obs)
        done = 0
        chunk = 16 if bud.seconds is not None or bud.n_simulations is None else bud.n_simulations
        while True:
            want = chunk if bud.n_simulations is None else min(chunk, bud.n_simulations - done)
            if want <= 0:
                break
            ran, status = trials(
                kind,
                sim.params,
                want,
                dims,
                fl,
                depth,
                pstart,
                pcount,
                expanded,
                l0,
                lo,
                mu,
                sibling,
                node_obs,
                rho,
                lo_a,
                mu_a,
                first_child,
                pool_id,
                pool_s,
                counts,
                U,
                V,
                info,
            )
            done += ran
            if status == BAD_STEP:
                raise_bad_step(info, n_obs)
            if status == FULL:
                grow_n = max(depth.shape[0], A * K)
                grow_p = max(pool_id.shape[0], A * K)
                depth, pstart, pcount = (
                    np.concatenate([x, np.zeros(grow_n, np.int64)]) for x in (depth, pstart, pcount)
                )
                expanded = np.concatenate([expanded, np.zeros(grow_n, np.bool_)])
                l0, lo, mu = (np.concatenate([x, np.zeros(grow_n)]) for x in (l0, lo, mu))
                sibling, node_obs = (
                    np.concatenate([x, np.full(grow_n, -1, np.int64)]) for x in (sibling, node_obs)
                )
                rho, lo_a, mu_a = (
                    np.concatenate([x, np.zeros(grow_n * A)]) for x in (rho, lo_a, mu_a)
                )
                first_child = np.concatenate([first_child, np.full(grow_n * A, -1, np.int64)])
                pool_id, pool_s = (
                    np.concatenate([x, np.zeros(grow_p, np.int64)]) for x in (pool_id, pool_s)
                )
            elif ran < want:
                break  # the bounds met at the root
            if bud.seconds is not None:
                elapsed = time.perf_counter() - t0
                if elapsed >= bud.seconds:
                    break
                chunk = chunk_size(done, elapsed, bud.seconds - elapsed, chunk)
        values = np.where(np.full(A, bool(expanded[0])), lo_a[:A], -np.inf)
        if not expanded[0]:
            action = int(sim.default_action(sim.params, int(phi_states[0]), float(V[0, 0])))
        else:
            action = int(np.argmax(values))
        return PlanStep(action, done, time.perf_counter() - t0, values)
