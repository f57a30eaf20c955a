r"""Generative POMDPs: a model known only through a simulator.

A generative model answers one question: from hidden state ``s``, after action ``a``, what
happens next? :class:`GenerativePOMDP` is the protocol (Python objects, any integer
states); :class:`CompiledSimulator` is the compiled form the planners run entirely in numba.
Every explicit :class:`~mdpkit.POMDP` is both, through :func:`as_simulator`.

Writing a compiled simulator
----------------------------
A :class:`CompiledSimulator` holds ``params`` (a tuple of numpy arrays) and numba
``@njit`` kernels that receive ``params`` first and one uniform random number ``u`` in
``[0, 1)`` last, so that a step is a deterministic function of ``(s, a, u)``:

* ``step(params, s, a, u) -> (next_state, observation, reward, done)``, types
  ``(int64, int64, float64, bool)``;
* ``initial(params, u) -> int64``: a draw from the initial distribution;
* ``default_action(params, s, u) -> int64``: the rollout / default policy;
* ``upper(params, s) -> float64``: an upper bound on the optimal value from state ``s``;
* ``observation_probability(params, s, a, next_state, z) -> float64``: ``P(z | s, a, s')``,
  used by importance-sampling belief updates.

A step that needs several random numbers splits ``u`` (e.g. pick the first outcome ``i``
by inverse CDF, then ``u' = (u - c_{i-1}) / p_i`` is again uniform). Encode a structured
state as one integer (e.g. position and bit flags, as :func:`mdpkit.worlds.rocksample`).
The built-in simulators in :mod:`mdpkit.worlds` are written this way.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numba import njit

from mdpkit._validate import as_generator
from mdpkit.errors import MDPKitError, ValidationError
from mdpkit.model import POMDP

__all__ = [
    "CompiledSimulator",
    "GenerativePOMDP",
    "PythonSimulator",
    "as_simulator",
]


@runtime_checkable
class GenerativePOMDP(Protocol):
    """The generative-model protocol: what a simulator written in Python provides.

    Required: ``n_actions`` (int), ``discount`` (float in (0, 1]),
    ``step(state, action, rng) -> (next_state, observation, reward, done)`` and
    ``initial_state(rng) -> state``. States and observations are non-negative integers
    (encode structured ones as integers), actions ``0 .. n_actions - 1``, ``rng`` a
    ``numpy.random.Generator``.

    Optional attributes the planners use when present: ``legal_actions(state)`` (a
    sequence of actions; the random rollout picks among them), ``n_observations`` (checked
    as a range), ``reward_range`` (``(lo, hi)``: the UCB scale and a trivial upper bound),
    ``upper_bound(state)`` (DESPOT's upper bound) and
    ``observation_probability(state, action, next_state, observation)`` (importance-sampling
    belief updates).
    """

    n_actions: int
    discount: float

    def step(
        self, state: int, action: int, rng: np.random.Generator
    ) -> tuple[int, int, float, bool]:
        """Sample ``(next_state, observation, reward, done)`` after ``action`` in ``state``."""

    def initial_state(self, rng: np.random.Generator) -> int:
        """Sample a state from the initial distribution."""


@dataclass(frozen=True, eq=False)
class CompiledSimulator:
    """A simulator whose kernels are numba functions (see the module notes).

    Attributes
    ----------
    name : str
    n_actions, n_observations : int
    discount : float
    params : tuple of arrays
        Passed as the first argument of every kernel.
    kind : int
        :data:`CUSTOM` for a user's kernels (compiled once per process); the built-in
        simulators have their own codes, and their search kernels are cached on disk.
    step, initial, default_action, upper, observation_probability : numba dispatchers
    reward_range : (float, float)
        Lowest and highest one-step reward.
    action_labels : tuple of str
    goal : callable or None
        ``goal(state) -> bool`` for the success rate (default: success is ``done``).
    """

    name: str
    n_actions: int
    n_observations: int
    discount: float
    params: tuple[Any, ...]
    kind: int
    step: Any
    initial: Any
    default_action: Any
    upper: Any
    observation_probability: Any
    reward_range: tuple[float, float]
    action_labels: tuple[str, ...] = ()
    goal: Callable[[int], bool] | None = field(default=None)

    def sample(
        self, state: int, action: int, rng: np.random.Generator
    ) -> tuple[int, int, float, bool]:
        """One checked step with a uniform drawn from ``rng`` (:func:`check_step`)."""
        out = self.step(self.params, int(state), int(action), float(rng.random()))
        s2, z, r, done = out
        return check_step(
            (int(s2), int(z), float(r), bool(done)), state, action, self.n_observations
        )

    def initial_state(self, rng: np.random.Generator) -> int:
        """A draw from the initial distribution."""
        return int(self.initial(self.params, float(rng.random())))


#: Kinds of compiled simulators: a user's, and the built-in ones (``params`` in the
#: layout of :func:`pack`).
CUSTOM, EXPLICIT, ROCKSAMPLE, TAG = -1, 0, 1, 2
_N_INT, _N_FLOAT = 5, 5


def pack(ints: tuple[Any, ...], floats: tuple[Any, ...]) -> tuple[Any, ...]:
    """The built-in simulators' ``params``: 5 int64 arrays then 5 float64 arrays (1-D).

    One layout for every built-in kind lets one compiled search serve them all.
    """
    i = [np.ascontiguousarray(a, dtype=np.int64).reshape(-1) for a in ints]
    f = [np.ascontiguousarray(a, dtype=np.float64).reshape(-1) for a in floats]
    i += [np.zeros(0, np.int64)] * (_N_INT - len(i))
    f += [np.zeros(0)] * (_N_FLOAT - len(f))
    return tuple(i + f)


# ---------------------------------------------------------------- explicit models


@njit(cache=True)
def _find(cdf: Any, lo: int, hi: int, u: float) -> Any:
    """Smallest ``i`` in ``lo..hi-2`` with ``u < cdf[i]``, else ``hi - 1`` (inverse CDF)."""
    top = hi - 1
    while lo < top:
        mid = (lo + top) // 2
        if u < cdf[mid]:
            top = mid
        else:
            lo = mid + 1
    return lo


@njit(cache=True)
def _explicit_step(params: Any, s: int, a: int, u: float) -> tuple[int, int, float, bool]:
    indptr, indices, dims, obsx = params[0], params[1], params[2], params[3]
    tcdf, r, ocdf = params[5], params[6], params[7]
    A, Z = dims[0], dims[1]
    row = s * A + a
    lo, hi = indptr[row], indptr[row + 1]
    i = _find(tcdf, lo, hi, u)
    below = tcdf[i - 1] if i > lo else 0.0
    width = tcdf[i] - below
    u = (u - below) / width if width > 0 else 0.5
    u = min(max(u, 0.0), 1.0 - 1e-16)
    y = indices[i]
    base = (y * A + a) * Z
    z = _find(ocdf, base, base + Z, u) - base
    if obsx.shape[0] > 0:
        z = obsx[y] * Z + z
    return y, z, r[s * A + a], False


@njit(cache=True)
def _explicit_initial(params: Any, u: float) -> Any:
    scdf = params[8]
    return _find(scdf, 0, scdf.shape[0], u)


@njit(cache=True)
def _explicit_default(params: Any, s: int, u: float) -> Any:
    return params[4][0]


@njit(cache=True)
def _explicit_upper(params: Any, s: int) -> Any:
    V = params[9]
    return V[s]


@njit(cache=True)
def _explicit_obs_prob(params: Any, s: int, a: int, y: int, z: int) -> Any:
    ocdf, dims, obsx = params[7], params[2], params[3]
    A, Z = dims[0], dims[1]
    if obsx.shape[0] > 0:
        if z // Z != obsx[y]:
            return 0.0
        z = z % Z
    base = (y * A + a) * Z
    return ocdf[base + z] - (ocdf[base + z - 1] if z > 0 else 0.0)


def _explicit(pomdp: POMDP) -> CompiledSimulator:
    """The compiled sampler of an explicit POMDP: inverse CDF over ``P`` rows, then ``O``.

    Its default policy repeats the best blind action (the constant action of highest value
    at the start belief: a lower bound that needs no belief); its upper bound is ``V*``.
    """
    from mdpkit.planning import evaluate_policy, value_iteration

    mdp = pomdp.mdp
    S, A, Z = pomdp.n_states, pomdp.n_actions, pomdp.n_observations
    P = mdp.P
    tcdf = np.empty(P.data.shape[0])
    for row in range(S * A):
        lo, hi = P.indptr[row], P.indptr[row + 1]
        tcdf[lo:hi] = np.cumsum(P.data[lo:hi])
    ocdf = np.cumsum(pomdp.O, axis=2)
    scdf = np.cumsum(pomdp.start / pomdp.start.sum())
    obsx = (
        np.asarray(pomdp.observed, dtype=np.int64)
        if pomdp.observed is not None
        else np.zeros(0, np.int64)
    )
    n_obs = Z * (int(obsx.max()) + 1) if obsx.size else Z
    if mdp.gamma < 1:
        V = np.asarray(value_iteration(mdp).V, dtype=np.float64)
        blind = [float(pomdp.start @ evaluate_policy(mdp, np.full(S, a))) for a in range(A)]
    else:
        V = np.full(S, np.inf)
        blind = [float(pomdp.start @ mdp.r[:, a]) for a in range(A)]
    params = pack(
        (
            np.asarray(P.indptr, dtype=np.int64),
            np.asarray(P.indices, dtype=np.int64),
            np.array([A, Z], dtype=np.int64),
            obsx,
            np.array([int(np.argmax(blind))]),
        ),
        (tcdf, np.asarray(mdp.r, dtype=np.float64).reshape(-1), ocdf.reshape(-1), scdf, V),
    )
    from mdpkit.pomdp.evaluate import default_goal_states

    goals = frozenset(default_goal_states(pomdp))
    return CompiledSimulator(
        name="explicit",
        kind=EXPLICIT,
        n_actions=A,
        n_observations=n_obs,
        discount=float(mdp.gamma),
        params=params,
        step=_explicit_step,
        initial=_explicit_initial,
        default_action=_explicit_default,
        upper=_explicit_upper,
        observation_probability=_explicit_obs_prob,
        reward_range=(float(mdp.r.min()), float(mdp.r.max())),
        action_labels=tuple(mdp.action_labels),
        goal=(lambda s: s in goals) if goals else None,
    )


# ---------------------------------------------------------------- Python simulators


@dataclass(frozen=True, eq=False)
class PythonSimulator:
    """A :class:`GenerativePOMDP` written in Python, wrapped for the planners' slower path.

    The planners call the same search code uncompiled; each step draws from a generator
    seeded by the step's uniform ``u``, so a step is a deterministic function of
    ``(s, a, u)`` as for compiled kernels (DESPOT's scenarios need this). Every output is
    checked (:meth:`checked_step`).
    """

    model: Any
    n_actions: int
    n_observations: int | None
    discount: float
    reward_range: tuple[float, float] | None
    name: str = "python"
    goal: Callable[[int], bool] | None = None

    @property
    def params(self) -> tuple[Any, ...]:
        """No parameters: the Python kernels close over :attr:`model`."""
        return ()

    def checked_step(
        self, state: int, action: int, rng: np.random.Generator
    ) -> tuple[int, int, float, bool]:
        """Call ``model.step`` and check its outputs (:class:`~mdpkit.MDPKitError` naming them)."""
        out = self.model.step(state, action, rng)
        return check_step(out, state, action, self.n_observations)

    def sample(
        self, state: int, action: int, rng: np.random.Generator
    ) -> tuple[int, int, float, bool]:
        """One checked step (the environment step of :func:`~mdpkit.run_online`)."""
        return self.checked_step(state, action, rng)

    def initial_state(self, rng: np.random.Generator) -> int:
        """A checked draw from the model's initial distribution."""
        s = self.model.initial_state(rng)
        if not _is_index(s):
            raise MDPKitError(
                f"simulator initial_state returned {s!r}, expected an integer state >= 0"
            )
        return int(s)

    # the kernels of the uncompiled search: same signatures as the compiled ones
    def step(self, params: Any, s: int, a: int, u: float) -> tuple[int, int, float, bool]:
        """``step(params, s, a, u)``: a deterministic step seeded by ``u``."""
        return self.checked_step(int(s), int(a), np.random.default_rng(int(u * 2**53)))

    def default_action(self, params: Any, s: int, u: float) -> int:
        """Uniform over ``legal_actions(s)`` when the model has it, else over all actions."""
        legal = getattr(self.model, "legal_actions", None)
        if legal is None:
            return min(int(u * self.n_actions), self.n_actions - 1)
        acts: Sequence[int] = legal(int(s))
        if len(acts) == 0:
            raise MDPKitError(f"simulator legal_actions({int(s)}) returned no action")
        a = acts[min(int(u * len(acts)), len(acts) - 1)]
        if not _is_index(a) or a >= self.n_actions:
            raise MDPKitError(
                f"simulator legal_actions({int(s)}) returned action {a!r}, "
                f"expected 0..{self.n_actions - 1}"
            )
        return int(a)

    def upper(self, params: Any, s: int) -> float:
        """``model.upper_bound(s)``, else ``max(hi, 0) / (1 - discount)`` from ``reward_range``."""
        ub = getattr(self.model, "upper_bound", None)
        if ub is not None:
            return float(ub(int(s)))
        if self.reward_range is None or self.discount >= 1:
            raise ValidationError(
                "DESPOT needs an upper bound: give the simulator upper_bound(state) or "
                "reward_range (with discount < 1)"
            )
        return max(self.reward_range[1], 0.0) / (1.0 - self.discount)

    def observation_probability(self, params: Any, s: int, a: int, y: int, z: int) -> float:
        """``model.observation_probability(s, a, y, z)``."""
        fn = getattr(self.model, "observation_probability", None)
        if fn is None:
            raise ValidationError(
                "importance-sampling belief updates need the simulator's "
                "observation_probability(state, action, next_state, observation)"
            )
        return float(fn(int(s), int(a), int(y), int(z)))


def _is_index(v: Any) -> bool:
    return bool(isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_)) and v >= 0)


def check_step(
    out: Any, state: int, action: int, n_observations: int | None
) -> tuple[int, int, float, bool]:
    """Check one simulator output ``(next_state, observation, reward, done)``.

    Raises
    ------
    MDPKitError
        Naming the step ``step(state, action)`` and the bad field.
    """
    where = f"simulator step(state={state}, action={action})"
    if not isinstance(out, tuple) or len(out) != 4:
        raise MDPKitError(
            f"{where} returned {out!r}, expected (next_state, observation, reward, done)"
        )
    s2, z, r, done = out
    if not _is_index(s2):
        raise MDPKitError(f"{where} returned next_state {s2!r}, expected an integer state >= 0")
    if not _is_index(z) or (n_observations is not None and z >= n_observations):
        top = "" if n_observations is None else f" in 0..{n_observations - 1}"
        raise MDPKitError(f"{where} returned observation {z!r}, expected an integer{top}")
    if not isinstance(r, (int, float, np.integer, np.floating)) or not math.isfinite(float(r)):
        raise MDPKitError(f"{where} returned reward {r!r}, expected a finite number")
    return int(s2), int(z), float(r), bool(done)


def as_simulator(model: Any) -> CompiledSimulator | PythonSimulator:
    """The simulator the planners run: compiled for explicit POMDPs and built-in worlds.

    Parameters
    ----------
    model : POMDP, CompiledSimulator or GenerativePOMDP
        An explicit POMDP is sampled from ``P`` and ``O`` (inverse CDF, compiled; its upper
        bound is the MDP value ``V*``); a Python :class:`GenerativePOMDP` runs on the
        slower uncompiled path.

    Raises
    ------
    ValidationError
        If ``model`` is none of these.
    """
    if isinstance(model, (CompiledSimulator, PythonSimulator)):
        return model
    if isinstance(model, POMDP):
        return _explicit(model)
    if isinstance(model, GenerativePOMDP):
        n_actions = model.n_actions
        if not _is_index(n_actions) or n_actions < 1:
            raise ValidationError(f"simulator n_actions is {n_actions!r}, expected an int >= 1")
        gamma = float(model.discount)
        if not 0 < gamma <= 1:
            raise ValidationError(f"simulator discount is {gamma!r}, expected 0 < discount <= 1")
        n_obs = getattr(model, "n_observations", None)
        rr = getattr(model, "reward_range", None)
        return PythonSimulator(
            model=model,
            n_actions=int(n_actions),
            n_observations=None if n_obs is None else int(n_obs),
            discount=gamma,
            reward_range=None if rr is None else (float(rr[0]), float(rr[1])),
            goal=getattr(model, "goal", None),
        )
    raise ValidationError(
        "model must be a POMDP, a CompiledSimulator or a GenerativePOMDP (step, "
        f"initial_state, n_actions, discount), got {type(model).__name__}"
    )


def sample_states(sim: CompiledSimulator | PythonSimulator, n: int, rng: Any) -> Any:
    """``n`` draws from the simulator's initial distribution, as an int64 array."""
    gen = as_generator(rng)
    return np.array([sim.initial_state(gen) for _ in range(n)], dtype=np.int64)


def reward_span(sim: CompiledSimulator | PythonSimulator) -> float:
    """``hi - lo`` of the one-step rewards (1 when unknown): POMCP's default UCB scale."""
    rr = sim.reward_range
    if rr is None or not rr[1] > rr[0]:
        return 1.0
    return float(rr[1] - rr[0])
