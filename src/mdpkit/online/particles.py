r"""Particle beliefs: a weighted set of hidden states, updated from the simulator.

A belief is approximated by ``N`` states :math:`s_i` with weights :math:`w_i`
(:math:`\sum_i w_i = 1`): :math:`b(s) \approx \sum_i w_i [s_i = s]`.

After action ``a`` and observation ``z`` the update (:func:`update_particles`) is

* ``"rejection"`` (the default; POMCP's scheme): draw :math:`s \sim b`, step the simulator
  to :math:`(s', z')`, keep :math:`s'` when :math:`z' = z`; repeat until ``N`` particles are
  kept or ``max_tries`` draws were made. The kept particles are an exact sample of
  :math:`b'` (equal weights).
* ``"importance"`` (sequential importance resampling): step every particle,
  :math:`s_i' \sim T(s_i, a, \cdot)`, weight :math:`w_i' \propto w_i\, O(z \mid s_i, a, s_i')`
  (the simulator's ``observation_probability``), and resample when the effective sample
  size :math:`1 / \sum_i w_i'^2` falls below ``N / 2``.

**Particle deprivation.** When rejection keeps fewer than ``N`` particles (an unlikely
observation), the set is *reinvigorated*: the missing particles are drawn again from the
kept ones (weights equal), so the set keeps ``N`` entries. When rejection keeps none, the
update falls back to importance sampling if the simulator gives observation
probabilities; if no particle at all is consistent with ``z``, :class:`ParticleDeprivation`
is raised (the belief can no longer be represented).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from mdpkit._typing import FloatArray, IntArray
from mdpkit._validate import as_generator, choice, integer
from mdpkit.errors import MDPKitError
from mdpkit.online._builtin import sim_step
from mdpkit.online._tree import variant

__all__ = ["ParticleBelief", "ParticleDeprivation", "initial_particles", "update_particles"]


class ParticleDeprivation(MDPKitError):
    """No particle of the belief is consistent with the observation received."""


@dataclass(frozen=True, eq=False)
class ParticleBelief:
    """A weighted particle set: ``states (N,)`` int64 and ``weights (N,)`` summing to 1."""

    states: IntArray
    weights: FloatArray

    def __post_init__(self) -> None:
        """Store read-only copies."""
        s = np.array(self.states, dtype=np.int64)
        w = np.array(self.weights, dtype=np.float64)
        s.flags.writeable = False
        w.flags.writeable = False
        object.__setattr__(self, "states", s)
        object.__setattr__(self, "weights", w)

    @property
    def n_particles(self) -> int:
        """Number of particles ``N``."""
        return int(self.states.shape[0])

    def histogram(self, n_states: int) -> FloatArray:
        """The belief as a dense vector of length ``n_states`` (explicit models)."""
        out = np.bincount(self.states, weights=self.weights, minlength=n_states)
        return np.asarray(out, dtype=np.float64)

    def sample(self, n: int, rng: Any) -> IntArray:
        """``n`` states drawn with replacement in proportion to the weights."""
        gen = as_generator(rng)
        idx = _draw(np.cumsum(self.weights), gen.random(integer(n, "n")))
        out: IntArray = self.states[idx]
        return out


def _draw(cum: FloatArray, u: FloatArray) -> IntArray:
    idx: IntArray = np.minimum(np.searchsorted(cum, u * cum[-1], side="right"), cum.shape[0] - 1)
    return idx


def initial_particles(sim: Any, n_particles: int, rng: Any) -> ParticleBelief:
    """``n_particles`` draws from the simulator's initial distribution, equal weights."""
    from mdpkit.online.generative import sample_states

    n = integer(n_particles, "n_particles")
    return ParticleBelief(sample_states(sim, n, rng), np.full(n, 1.0 / n))


@njit(cache=True)
def _rejection(
    kind: int, params: Any, states: Any, cum: Any, a: int, z: int, n: int, max_tries: int, u: Any
) -> tuple[Any, int]:
    out = np.empty(n, dtype=np.int64)
    kept = 0
    total = cum[-1]
    for t in range(max_tries):
        i = np.searchsorted(cum, u[2 * t] * total, side="right")
        i = min(i, states.shape[0] - 1)
        s2, z2, _, _ = sim_step(kind, params, states[i], a, u[2 * t + 1])
        if z2 == z:
            out[kept] = s2
            kept += 1
            if kept == n:
                break
    return out, kept


def _importance(
    sim: Any, belief: ParticleBelief, a: int, z: int, gen: np.random.Generator
) -> ParticleBelief:
    n = belief.n_particles
    u = gen.random(n)
    nxt = np.empty(n, dtype=np.int64)
    w = np.empty(n)
    for i in range(n):
        s = int(belief.states[i])
        y, _, _, _ = sim.step(sim.params, s, a, float(u[i]))
        nxt[i] = y
        w[i] = belief.weights[i] * sim.observation_probability(sim.params, s, a, int(y), z)
    total = w.sum()
    if not total > 0:
        raise ParticleDeprivation(
            f"no particle is consistent with observation {z} after action {a}: the "
            f"{n}-particle belief cannot be updated (particle deprivation)"
        )
    w /= total
    if 1.0 / float(np.sum(w**2)) < n / 2:
        idx = _draw(np.cumsum(w), gen.random(n))
        return ParticleBelief(nxt[idx], np.full(n, 1.0 / n))
    return ParticleBelief(nxt, w)


def update_particles(
    sim: Any,
    belief: ParticleBelief,
    action: int,
    observation: int,
    rng: Any,
    *,
    method: str = "rejection",
    n_particles: int | None = None,
    max_tries: int | None = None,
) -> ParticleBelief:
    """The particle belief after ``action`` and ``observation`` (see the module notes).

    Parameters
    ----------
    sim : simulator
        From :func:`~mdpkit.online.as_simulator` (or a model it accepts).
    belief : ParticleBelief
    action, observation : int
    rng : numpy.random.Generator or int
    method : "rejection" or "importance"
    n_particles : int, optional
        Size of the new set (default: the size of ``belief``).
    max_tries : int, optional
        Rejection draws before reinvigorating (default ``50 * n_particles``).

    Returns
    -------
    ParticleBelief

    Raises
    ------
    ParticleDeprivation
        If no particle is consistent with the observation.
    """
    from mdpkit.online.generative import CompiledSimulator, as_simulator

    sim = as_simulator(sim)
    gen = as_generator(rng)
    how = choice(method, "method", ("rejection", "importance"))
    n = belief.n_particles if n_particles is None else integer(n_particles, "n_particles")
    a, z = int(action), int(observation)
    if how == "importance":
        return _importance(sim, belief, a, z, gen)
    tries = 50 * n if max_tries is None else integer(max_tries, "max_tries")
    cum = np.cumsum(belief.weights)
    u = gen.random(2 * tries)
    kind = sim.kind if isinstance(sim, CompiledSimulator) else -1
    fn = variant(_rejection, sim, gen)
    out, kept = fn(kind, sim.params, belief.states, cum, a, z, n, tries, u)
    if kept == n:
        return ParticleBelief(out, np.full(n, 1.0 / n))
    if kept > 0:
        fill = out[gen.integers(kept, size=n - kept)]
        return ParticleBelief(np.concatenate([out[:kept], fill]), np.full(n, 1.0 / n))
    try:
        return _importance(sim, belief, a, z, gen)
    except ParticleDeprivation:
        raise
    except MDPKitError as err:
        raise ParticleDeprivation(
            f"no particle is consistent with observation {z} after action {a} in "
            f"{tries} rejection draws, and importance sampling is unavailable ({err})"
        ) from None
