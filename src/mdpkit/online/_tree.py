"""Shared pieces of the online planners: budgets, the plan record, the random source."""

from __future__ import annotations

import math
import types
import weakref
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit
from numba.core.registry import CPUDispatcher

from mdpkit._typing import FloatArray
from mdpkit._validate import choice, integer, positive
from mdpkit.errors import MDPKitError, ValidationError

__all__ = [
    "Budget",
    "OnlinePlanner",
    "PlanStep",
    "budget",
    "raise_bad_step",
    "seed_kernels",
    "variant",
]

#: Status codes of the compiled kernels.
OK, BAD_STEP, FULL = 0, 1, 2


_HOOKS = ("sim_step", "sim_initial", "sim_default", "sim_upper", "sim_obs_prob", "rand")
_CUSTOM: weakref.WeakKeyDictionary[Any, dict[Any, Any]] = weakref.WeakKeyDictionary()


def _rebuild(kernel: Any, hooks: dict[str, Any], compile_: bool, memo: dict[Any, Any]) -> Any:
    """``kernel`` with the simulator hooks it (or a kernel it calls) names replaced."""
    if kernel in memo:
        return memo[kernel]
    fn = kernel.py_func
    scope = dict(fn.__globals__)
    for name in fn.__code__.co_names:
        if name in hooks:
            scope[name] = hooks[name]
        elif isinstance(fn.__globals__.get(name), CPUDispatcher):
            scope[name] = _rebuild(fn.__globals__[name], hooks, compile_, memo)
    out = types.FunctionType(fn.__code__, scope, fn.__name__, fn.__defaults__, fn.__closure__)
    memo[kernel] = njit(out) if compile_ else out
    return memo[kernel]


def variant(kernel: Any, sim: Any, gen: np.random.Generator) -> Any:
    """The version of a search kernel that runs ``sim``.

    Built-in compiled simulators: ``kernel`` itself (cached on disk; numba's generator
    seeded from ``gen``). A user's compiled kernels: ``kernel`` recompiled around them,
    once per simulator and process. A Python simulator: ``kernel`` as plain Python, calling
    the simulator's methods and drawing from ``gen``.
    """
    from mdpkit.online.generative import CompiledSimulator

    if isinstance(sim, CompiledSimulator):
        seed_kernels(gen)
        if sim.kind >= 0:
            return kernel
        memo = _CUSTOM.setdefault(sim, {})
        if kernel not in memo:
            _rebuild(kernel, _compiled_hooks(sim), True, memo)
        return memo[kernel]
    hooks = {
        "sim_step": lambda kind, params, s, a, u: sim.step(params, s, a, u),
        "sim_initial": lambda kind, params, u: sim.initial(params, u),
        "sim_default": lambda kind, params, s, u: sim.default_action(params, s, u),
        "sim_upper": lambda kind, params, s: sim.upper(params, s),
        "sim_obs_prob": lambda kind, params, s, a, y, z: sim.observation_probability(
            params, s, a, y, z
        ),
        "rand": gen.random,
    }
    return _rebuild(kernel, hooks, False, {})


def _compiled_hooks(sim: Any) -> dict[str, Any]:
    step, initial, default, upper, obs = (
        sim.step,
        sim.initial,
        sim.default_action,
        sim.upper,
        sim.observation_probability,
    )

    @njit
    def h_step(kind: int, params: Any, s: int, a: int, u: float) -> Any:
        return step(params, s, a, u)

    @njit
    def h_initial(kind: int, params: Any, u: float) -> Any:
        return initial(params, u)

    @njit
    def h_default(kind: int, params: Any, s: int, u: float) -> Any:
        return default(params, s, u)

    @njit
    def h_upper(kind: int, params: Any, s: int) -> Any:
        return upper(params, s)

    @njit
    def h_obs(kind: int, params: Any, s: int, a: int, y: int, z: int) -> Any:
        return obs(params, s, a, y, z)

    return {
        "sim_step": h_step,
        "sim_initial": h_initial,
        "sim_default": h_default,
        "sim_upper": h_upper,
        "sim_obs_prob": h_obs,
        "rand": rand,
    }


@njit(cache=True)
def _seed(seed: int) -> None:
    np.random.seed(seed)  # noqa: NPY002 - numba's own generator, seeded from the caller's rng


@njit(cache=True)
def rand() -> float:
    """A uniform in ``[0, 1)`` from numba's generator (seeded by :func:`seed_kernels`)."""
    return np.random.random()  # noqa: NPY002 - numba's own generator (see seed_kernels)


def seed_kernels(gen: np.random.Generator) -> None:
    """Seed numba's generator from ``gen`` (so a compiled search is reproducible)."""
    _seed(int(gen.integers(2**31 - 1)))


@njit(cache=True)
def bad_step(s2: int, z: int, r: float, n_obs: int) -> bool:
    """Whether a simulator output is out of range (state or observation) or not finite."""
    return s2 < 0 or z < 0 or (n_obs > 0 and z >= n_obs) or not math.isfinite(r)


def raise_bad_step(info: Any, n_obs: int) -> None:
    """Raise the :class:`~mdpkit.MDPKitError` of a bad compiled step ``(s, a, s2, z, r)``."""
    s, a, s2, z = (int(v) for v in info[:4])
    r = float(info[4])
    where = f"simulator step(state={s}, action={a})"
    if s2 < 0:
        raise MDPKitError(f"{where} returned next_state {s2}, expected a state >= 0")
    if z < 0 or (n_obs > 0 and z >= n_obs):
        raise MDPKitError(f"{where} returned observation {z}, expected 0..{n_obs - 1}")
    raise MDPKitError(f"{where} returned reward {r!r}, expected a finite number")


@dataclass(frozen=True)
class Budget:
    """Per-step planning budget: stop at ``n_simulations`` or after ``seconds``, first reached."""

    n_simulations: int | None
    seconds: float | None


def budget(n_simulations: Any, seconds: Any) -> Budget:
    """Check a budget; at least one of the two must be given."""
    if n_simulations is None and seconds is None:
        raise ValidationError("give n_simulations or seconds (a budget per step)")
    n = None if n_simulations is None else integer(n_simulations, "n_simulations")
    t = None if seconds is None else positive(seconds, "seconds")
    return Budget(n, t)


@dataclass(frozen=True)
class PlanStep:
    """One planning call: the action chosen, the work done and the root action values.

    Attributes
    ----------
    action : int
    simulations : int
        Simulations (POMCP) or trials (DESPOT) run.
    seconds : float
        Wall time of the call.
    values : (A,) float array
        Root action values (POMCP: mean return; DESPOT: lower bound), ``-inf`` if unvisited.
    """

    action: int
    simulations: int
    seconds: float
    values: FloatArray


class OnlinePlanner:
    """Base of the online planners: a frozen configuration with :meth:`plan`.

    Subclasses set ``name``, ``n_simulations``, ``seconds``, ``n_particles`` and
    ``belief_update`` and implement :meth:`plan`.
    """

    name: str = "online"
    n_simulations: int | None
    seconds: float | None
    n_particles: int
    belief_update: str

    def plan(
        self,
        sim: Any,
        belief: Any,
        rng: np.random.Generator,
        *,
        n_simulations: int | None = None,
        seconds: float | None = None,
    ) -> PlanStep:  # pragma: no cover - abstract
        """Choose the action at ``belief`` within the budget (the planner's own by default)."""
        raise NotImplementedError

    def _check_shared(self) -> None:
        """Check the fields every planner has: particles, belief update and budget."""
        integer(self.n_particles, "n_particles")
        choice(self.belief_update, "belief_update", ("rejection", "importance"))
        if self.seconds is not None:
            positive(self.seconds, "seconds")
        if self.n_simulations is not None:
            integer(self.n_simulations, "n_simulations")

    def _budget(self, n_simulations: int | None, seconds: float | None) -> Budget:
        if n_simulations is None and seconds is None:
            return budget(self.n_simulations, self.seconds)
        return budget(n_simulations, seconds)


def chunk_size(done: int, elapsed: float, remaining: float, current: int) -> int:
    """Simulations to run before the next clock check: about a tenth of what is left, >= 1."""
    if done == 0 or elapsed <= 0:
        return current
    rate = done / elapsed
    return max(1, min(4 * current, int(rate * remaining / 4) + 1))


def root_values(q: FloatArray, visits: Any, A: int) -> FloatArray:
    """Root action values, ``-inf`` where no simulation went."""
    out: FloatArray = np.where(np.asarray(visits[:A]) > 0, q[:A], -np.inf)
    return out
