"""Shared plumbing of the learners: input checks, the block loop, checkpoints."""

from __future__ import annotations

import time
from collections.abc import Callable
from types import ModuleType
from typing import Any

import numpy as np

from mdpkit._typing import FloatArray, IntArray
from mdpkit._result import Progress, notify
from mdpkit._validate import as_generator, integer
from mdpkit._validate import callback as check_callback
from mdpkit.errors import ValidationError
from mdpkit.learning.behavior import UNIFORM, EpsilonGreedy
from mdpkit.learning.schedules import COUNTERS, StepSize
from mdpkit.model import MDP
from mdpkit._validate import require_discounted
from mdpkit._validate import as_policy

#: Samples whose uniforms (3 each) are drawn from the Generator at once. The blocks
#: concatenate to one stream, so results do not depend on this size.
BLOCK = 1 << 16

#: Default episode length: the walker restarts from the start distribution this often.
EPISODE_LENGTH = 10

#: Default number of (log-spaced) checkpoints in the history.
CHECKPOINTS = 50

#: Sentinel episode length meaning "never restart".
_NEVER = np.iinfo(np.int64).max


def kernels() -> ModuleType:
    """The numba kernels; importing them (and numba) waits until a learner first runs."""
    from mdpkit.learning import _kernels

    return _kernels


class Model:
    """The CSR arrays the kernels read (int64 indices, per-row cumulative probabilities)."""

    __slots__ = ("indptr", "indices", "cdf", "r", "S", "A")

    def __init__(self, mdp: MDP) -> None:
        if not isinstance(mdp, MDP):
            raise ValidationError(f"mdp must be an mdpkit.MDP, got {type(mdp).__name__}")
        # Writeable copies: numba compiles read-only arrays as a separate type.
        self.indptr = np.array(mdp.P.indptr, dtype=np.int64)
        self.indices = np.array(mdp.P.indices, dtype=np.int64)
        self.cdf = kernels().row_cdf(self.indptr, np.array(mdp.P.data, dtype=np.float64))
        self.r = np.array(mdp.r, dtype=np.float64, order="C")
        self.S, self.A = mdp.n_states, mdp.n_actions


def show(value: Any) -> str:
    """``repr`` of a value, numpy scalars shown as plain Python numbers."""
    return repr(value.item() if isinstance(value, np.generic) else value)


def check_discounted(mdp: MDP, name: str) -> None:
    if not isinstance(mdp, MDP):
        raise ValidationError(f"mdp must be an mdpkit.MDP, got {type(mdp).__name__}")
    require_discounted(mdp, name)


def check_count(value: Any, name: str, minimum: int = 1) -> int:
    """``value`` as an int ``>= minimum`` (see :func:`mdpkit._validate.integer`)."""
    return integer(value, name, minimum=minimum)


def check_real(value: Any, name: str, low: float, high: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
        raise ValidationError(f"{name} must be a number, got {show(value)}")
    v = float(value)
    if not np.isfinite(v) or not low <= v <= high:
        raise ValidationError(f"{name} is {show(value)}, expected {low:g} <= {name} <= {high:g}")
    return v


def episode(value: Any) -> int:
    if value is None:
        return int(_NEVER)
    return check_count(value, "episode_length")


def start_cdf(mdp: MDP, start: Any) -> FloatArray:
    """Cumulative start distribution; empty means uniform over all states."""
    if start is None:
        return np.zeros(0)
    S = mdp.n_states
    p = np.asarray(start, dtype=np.float64) if np.ndim(start) else None
    if p is None or p.shape != (S,):
        raise ValidationError(f"start must be None or a distribution of shape ({S},)")
    bad = ~np.isfinite(p) | (p < 0)
    if bad.any():
        x = int(np.flatnonzero(bad)[0])
        raise ValidationError(f"start[{x}] is {show(p[x])}, expected a probability >= 0")
    if abs(p.sum() - 1.0) > 1e-9:
        raise ValidationError(f"start sums to {p.sum():.10g}, expected 1 (tolerance 1e-09)")
    return _cdf_rows(p[None, :])[0]


def _cdf_rows(p: FloatArray) -> FloatArray:
    """Row-wise cumulative probabilities; from the last positive entry on, exactly 1."""
    c = np.cumsum(p, axis=1)
    last = p.shape[1] - 1 - np.argmax(p[:, ::-1] > 0, axis=1)
    c[np.arange(p.shape[1])[None, :] >= last[:, None]] = 1.0
    return np.ascontiguousarray(c)


def policy_cdf(mdp: MDP, policy: Any, name: str = "policy") -> FloatArray:
    """``(S, A)`` cumulative action probabilities of a deterministic or stochastic policy."""
    pol = as_policy(mdp, policy, name)
    probs: FloatArray = np.zeros((mdp.n_states, mdp.n_actions))
    if pol.ndim == 1:
        probs[np.arange(mdp.n_states), pol] = 1.0
    else:
        probs[:] = pol
    return _cdf_rows(probs)


def behavior(mdp: MDP, spec: Any) -> tuple[int, float, FloatArray]:
    """``(mode, epsilon, policy_cdf)`` for the kernels' action rule."""
    dummy = np.zeros((1, mdp.n_actions))
    if isinstance(spec, str):
        if spec != UNIFORM:
            raise ValidationError(
                f"behavior is {spec!r}, expected 'uniform', an EpsilonGreedy or a policy array"
            )
        return 0, 1.0, dummy
    if isinstance(spec, EpsilonGreedy):
        return 0, spec.epsilon, dummy
    if spec is None or isinstance(spec, (int, float)):
        raise ValidationError(
            f"behavior is {show(spec)}, expected 'uniform', an EpsilonGreedy or a policy array"
        )
    return 1, 1.0, policy_cdf(mdp, spec, "behavior")


def step_size(spec: Any, default: StepSize, allowed: tuple[str, ...]) -> tuple[int, StepSize]:
    """``(counter code, schedule)``; the code indexes :data:`COUNTERS`."""
    s = default if spec is None else spec
    if not isinstance(s, StepSize):
        raise ValidationError(
            f"step_size must be a StepSize (see mdpkit.learning.schedules), got {spec!r}"
        )
    if s.by not in allowed:
        raise ValidationError(
            f"step_size counts by {s.by!r}, expected one of {', '.join(map(repr, allowed))}"
        )
    return COUNTERS.index(s.by), s


def checkpoints(spec: Any, n_steps: int) -> IntArray:
    """Increasing sample counts at which the history is recorded.

    An int ``k`` gives ``min(k, n_steps)`` distinct, roughly log-spaced counts from 1 to
    ``n_steps``.
    """
    if isinstance(spec, (int, np.integer)) and not isinstance(spec, bool):
        k = min(check_count(spec, "checkpoints"), n_steps)
        if k == 1:
            return np.array([n_steps], dtype=np.int64)
        i = np.arange(k)
        pts = np.round(np.geomspace(1, n_steps, k)).astype(np.int64)
        pts = np.maximum.accumulate(pts - i) + i
        return np.minimum(pts, n_steps - i[::-1])
    arr = np.asarray(spec)
    if arr.ndim != 1 or arr.size == 0 or not np.issubdtype(arr.dtype, np.integer):
        raise ValidationError("checkpoints must be a count or a 1-D array of sample counts")
    pts = arr.astype(np.int64)
    bad = (pts < 1) | (pts > n_steps)
    if bad.any():
        j = int(np.flatnonzero(bad)[0])
        raise ValidationError(f"checkpoints[{j}] is {pts[j]}, expected 1..n_steps={n_steps}")
    if np.any(np.diff(pts) <= 0):
        j = int(np.flatnonzero(np.diff(pts) <= 0)[0]) + 1
        raise ValidationError(f"checkpoints[{j}] is {pts[j]}, expected strictly increasing")
    return pts


def initial(value: Any, shape: tuple[int, ...], name: str) -> FloatArray:
    if value is None:
        return np.zeros(shape)
    arr = np.array(value, dtype=np.float64)
    if arr.shape != shape:
        raise ValidationError(f"{name} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        idx = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
        raise ValidationError(f"{name}{list(idx)} is not finite")
    return np.ascontiguousarray(arr)


def reference(value: Any, shapes: tuple[tuple[int, ...], ...]) -> FloatArray | None:
    if value is None:
        return None
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape not in shapes:
        raise ValidationError(
            f"reference must have shape {' or '.join(map(str, shapes))}, got {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValidationError("reference holds non-finite values")
    return arr


def recorder(
    est: FloatArray, ref: FloatArray | None, n_points: int
) -> tuple[FloatArray | None, FloatArray | None, Callable[[int], None]]:
    """``(errors, snapshots, record)``: ``record(k)`` stores checkpoint ``k`` of ``est``.

    With a reference, ``errors[k] = max |est - ref|`` (``max_a est`` when ``ref`` has one
    dimension fewer, i.e. a ``V`` reference for a ``Q`` estimate); otherwise
    ``snapshots[k]`` is a copy of ``est``.
    """
    if ref is None:
        snaps = np.empty((n_points, *est.shape))

        def keep(k: int) -> None:
            snaps[k] = est

        return None, snaps, keep
    err = np.empty(n_points)
    target = ref
    reduce = target.ndim < est.ndim

    def compare(k: int) -> None:
        err[k] = np.max(np.abs((est.max(axis=1) if reduce else est) - target))

    return err, None, compare


def run_blocks(
    n_steps: int,
    rng: Any,
    points: IntArray,
    advance: Callable[[FloatArray, int], None],
    record: Callable[[int], None],
    callback: Callable[[Progress], Any] | None,
    *,
    method: str = "learning",
) -> float:
    """Drive ``advance(u, t0)`` over ``n_steps`` samples; ``record(k)`` at checkpoint ``k``.

    Uniforms are drawn ``BLOCK`` samples at a time whatever the checkpoints, so a run's
    samples depend only on ``rng`` (and a shorter run is a prefix of a longer one).
    Returns the wall-clock seconds.
    """
    gen = as_generator(rng)
    check_callback(callback)
    begin = time.perf_counter()
    buf = np.empty((min(BLOCK, n_steps), 3))
    done = 0
    k = 0
    n_points = points.shape[0]
    while done < n_steps:
        c = min(BLOCK, n_steps - done)
        u = buf[:c]
        gen.random(out=u)
        s = 0
        while s < c:
            e = c if k >= n_points else min(c, int(points[k]) - done)
            advance(u[s:e], done + s)
            s = e
            while k < n_points and points[k] == done + s:
                record(k)
                k += 1
        done += c
        if notify(callback, Progress(method, done, n_steps, seconds=time.perf_counter() - begin)):
            break
    return time.perf_counter() - begin


def readonly(*arrays: Any) -> None:
    for a in arrays:
        if isinstance(a, np.ndarray):
            a.flags.writeable = False
