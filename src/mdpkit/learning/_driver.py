"""Shared plumbing of the learners: the one set-up, the block loop, checkpoints, the result.

Every learner calls :func:`prepare` (model arrays, sample budget, restarts, checkpoints,
visit counters), builds its own ``advance(u, t0)`` around a compiled kernel, runs it with
:func:`run_blocks` and returns :func:`estimate`. Argument checks go through
:mod:`mdpkit._validate`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from types import ModuleType
from typing import Any

import numpy as np
import scipy.sparse as sp

from mdpkit._compile import work_seconds
from mdpkit._result import Progress, notify, warn_not_converged
from mdpkit._typing import FloatArray, IntArray
from mdpkit._validate import (
    as_generator,
    as_policy,
    choice,
    finite_array,
    integer,
    probability_vector,
    require_discounted,
    require_mdp,
)
from mdpkit._validate import callback as check_callback
from mdpkit.errors import ValidationError
from mdpkit.learning.behavior import UNIFORM, EpsilonGreedy
from mdpkit.learning.result import Estimate, History
from mdpkit.learning.schedules import COUNTERS, StepSize
from mdpkit.model import MDP
from mdpkit.planning.kernels import greedy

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
    """Return the numba kernels; importing them (and numba) waits until a learner first runs."""
    from mdpkit.learning import _kernels

    return _kernels


class Model:
    """The CSR arrays the kernels read (int64 indices, per-row cumulative probabilities)."""

    __slots__ = ("indptr", "indices", "cdf", "r", "S", "A")

    def __init__(self, mdp: MDP) -> None:
        require_mdp(mdp)
        # Writeable copies: numba compiles read-only arrays as a separate type.
        self.indptr = np.array(mdp.P.indptr, dtype=np.int64)
        self.indices = np.array(mdp.P.indices, dtype=np.int64)
        self.cdf = kernels().row_cdf(self.indptr, np.array(mdp.P.data, dtype=np.float64))
        self.r = np.array(mdp.r, dtype=np.float64, order="C")
        self.S, self.A = mdp.n_states, mdp.n_actions


@dataclass(frozen=True)
class Run:
    """What every learner sets up the same way (see :func:`prepare`)."""

    method: str
    model: Model
    kernels: ModuleType
    n_steps: int
    episode: int
    start_cdf: FloatArray
    points: IntArray
    gamma: float
    state_visits: IntArray
    pair_visits: IntArray
    cur: IntArray

    @property
    def arrays(self) -> tuple[IntArray, IntArray, FloatArray, FloatArray, float]:
        """The kernels' ``model = (indptr, indices, cdf, r, gamma)``."""
        m = self.model
        return m.indptr, m.indices, m.cdf, m.r, self.gamma

    @property
    def counters(self) -> tuple[IntArray, IntArray]:
        """The kernels' ``counters = (state_visits, pair_visits)``."""
        return self.state_visits, self.pair_visits

    def walker(self, mode: int, eps: float, pol_cdf: FloatArray) -> tuple[Any, ...]:
        """Return the kernels' ``walker = (cur, episode, start_cdf, mode, eps, pol_cdf)``."""
        return self.cur, self.episode, self.start_cdf, mode, eps, pol_cdf


def prepare(
    mdp: MDP,
    method: str,
    *,
    n_steps: Any,
    episode_length: Any,
    start: Any,
    checkpoints: Any,
    discounted: bool = True,
) -> Run:
    """Check the options every learner shares and build its :class:`Run`.

    ``discounted=False`` skips the ``gamma < 1`` requirement (the sampler needs none).
    """
    require_mdp(mdp)
    if discounted:
        require_discounted(mdp, method)
    n = integer(n_steps, "n_steps")
    model = Model(mdp)
    return Run(
        method=method,
        model=model,
        kernels=kernels(),
        n_steps=n,
        episode=episode(episode_length),
        start_cdf=start_cdf(mdp, start),
        points=checkpoint_counts(checkpoints, n),
        gamma=float(mdp.gamma),
        state_visits=np.zeros(model.S, dtype=np.int64),
        pair_visits=np.zeros(model.S * model.A, dtype=np.int64),
        cur=np.zeros(2, dtype=np.int64),
    )


def episode(value: Any) -> int:
    """Return the episode length as an int (``None``: never restart)."""
    if value is None:
        return int(_NEVER)
    return integer(value, "episode_length")


def start_cdf(mdp: MDP, start: Any) -> FloatArray:
    """Cumulative start distribution; empty means uniform over all states."""
    if start is None:
        return np.zeros(0)
    p = probability_vector(start, "start", mdp.n_states)
    out: FloatArray = _cdf_rows(p[None, :])[0]
    return out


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
    if isinstance(spec, EpsilonGreedy):
        return 0, spec.epsilon, dummy
    if isinstance(spec, str) and spec == UNIFORM:
        return 0, 1.0, dummy
    if isinstance(spec, (str, dict)) or spec is None or np.ndim(spec) == 0:
        shown = repr(spec.item() if isinstance(spec, np.generic) else spec)[:60]
        raise ValidationError(
            f"behavior is {shown}, expected 'uniform', an EpsilonGreedy or a policy array"
        )
    return 1, 1.0, policy_cdf(mdp, spec, "behavior")


def step_size(spec: Any, default: StepSize, allowed: tuple[str, ...]) -> tuple[int, StepSize]:
    """``(counter code, schedule)``; the code indexes :data:`COUNTERS`."""
    s = default if spec is None else spec
    if not isinstance(s, StepSize):
        raise ValidationError(
            f"step_size must be a StepSize (see mdpkit.learning.schedules), got {spec!r}"
        )
    choice(s.by, "step_size.by", allowed)
    return COUNTERS.index(s.by), s


def checkpoint_counts(spec: Any, n_steps: int) -> IntArray:
    """Increasing sample counts at which the history is recorded.

    An int ``k`` in ``1..n_steps`` gives ``k`` distinct, roughly log-spaced counts from 1 to
    ``n_steps``; a larger ``k`` is refused, except the default :data:`CHECKPOINTS`, which
    gives ``min(CHECKPOINTS, n_steps)``.
    """
    if isinstance(spec, (int, np.integer)) and not isinstance(spec, bool):
        if spec == CHECKPOINTS:
            k = min(CHECKPOINTS, n_steps)
        else:
            k = integer(spec, "checkpoints", maximum=n_steps)
        if k == 1:
            return np.array([n_steps], dtype=np.int64)
        i = np.arange(k)
        pts = np.round(np.geomspace(1, n_steps, k)).astype(np.int64)
        pts = np.maximum.accumulate(pts - i) + i
        return np.asarray(np.minimum(pts, n_steps - i[::-1]))
    arr = np.asarray(spec)
    if arr.ndim != 1 or arr.size == 0 or not np.issubdtype(arr.dtype, np.integer):
        raise ValidationError(
            f"checkpoints must be a count or a 1-D array of sample counts, got {spec!r:.60}"
        )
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
    """Return the initial estimate: zeros, or a finite float64 copy of ``value`` of ``shape``."""
    if value is None:
        return np.zeros(shape)
    return np.ascontiguousarray(finite_array(value, name, shape))


def reference(value: Any, shapes: tuple[tuple[int, ...], ...]) -> FloatArray | None:
    """Return the exact answer the history compares with, of one of ``shapes``, or None."""
    if value is None:
        return None
    arr = finite_array(value, "reference")
    if arr.shape not in shapes:
        raise ValidationError(
            f"reference must have shape {' or '.join(map(str, shapes))}, got {arr.shape}"
        )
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
    run: Run,
    rng: Any,
    advance: Callable[[FloatArray, int], None],
    record: Callable[[int], None],
    *,
    callback: Callable[[Progress], Any] | None = None,
) -> tuple[float, int]:
    """Drive ``advance(u, t0)`` over the run's samples; ``record(k)`` at checkpoint ``k``.

    Uniforms are drawn ``BLOCK`` samples at a time whatever the checkpoints, so a run's
    samples depend only on ``rng`` (and a shorter run is a prefix of a longer one). After
    each block, ``callback(Progress(...))``; ``True`` stops the run. Returns
    ``(seconds, samples done)``.
    """
    gen = as_generator(rng)
    check_callback(callback)
    n_steps, points = run.n_steps, run.points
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
        info = Progress(
            method=run.method, iteration=done, total=n_steps, seconds=time.perf_counter() - begin
        )
        if notify(callback, info):
            break
    return work_seconds(begin), done


def estimate(
    run: Run,
    *,
    V: FloatArray | None = None,
    Q: FloatArray | None = None,
    curve: tuple[FloatArray | None, FloatArray | None, FloatArray | None],
    timing: tuple[float, int],
    P: sp.csr_array | None = None,
    r: FloatArray | None = None,
) -> Estimate:
    """Return the :class:`Estimate` of a finished run.

    ``curve`` is ``(errors, snapshots, p_row_error)`` as recorded at the checkpoints and
    ``timing`` is what :func:`run_blocks` returned. With ``Q``, ``V = max_a Q`` and the
    policy is greedy in ``Q`` (lowest index among ties). A run stopped by its callback before
    ``n_steps`` samples keeps the checkpoints it reached, has ``converged=False`` and warns.
    """
    seconds, done = timing
    m = run.model
    points = run.points
    kept = int(np.searchsorted(points, done, side="right"))
    err, snaps, row_err = (None if c is None else c[:kept] for c in curve)
    policy = None
    if Q is not None:
        V = Q.max(axis=1)
        policy = greedy(Q)
    if V is None:
        raise TypeError("estimate() needs V or Q")
    finished = done >= run.n_steps
    if finished:
        message = f"processed all {done} samples"
    else:
        message = f"stopped by the callback after {done} of {run.n_steps} samples"
        warn_not_converged(run.method, message, stacklevel=4)
    history = History(steps=points[:kept], error=err, estimates=snaps, p_row_error=row_err)
    return Estimate(
        method=run.method,
        V=V,
        Q=Q,
        policy=policy,
        P=P,
        r=r,
        visits=run.pair_visits.reshape(m.S, m.A),
        history=history,
        n_steps=done,
        seconds=seconds,
        converged=finished,
        message=message,
        iterations=done,
    )
