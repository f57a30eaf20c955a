"""Shared pieces of the sweep-based planners: CSR views, the non-finite check, the span loop."""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager, nullcontext
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, NamedTuple, TypeVar

import numpy as np

from mdpkit._compile import work_seconds
from mdpkit._result import Progress, notify, warn_not_converged
from mdpkit._typing import FloatArray, IntArray
from mdpkit._validate import callback as check_callback
from mdpkit._validate import finite_array, integer, positive, require_discounted, require_mdp
from mdpkit.errors import SolverError
from mdpkit.model import MDP
from mdpkit.planning._backend import compiled, kernels
from mdpkit.planning.stopping import bound_corrected, error_bound, macqueen_bounds

if TYPE_CHECKING:
    from mdpkit.planning.result import Solution

__all__ = [
    "PARALLEL_MIN_STATES",
    "ThreadChooser",
    "certified_sweep",
    "direct",
    "check_finite",
    "kernel_threads",
    "MESSAGES",
    "Outcome",
    "Step",
    "solver_loop",
    "numba_threads",
    "threaded",
    "common_options",
    "csr",
    "finish",
    "readonly",
    "span_loop",
    "start_values",
]


#: Below this many states the kernels run on one thread: waking the pool costs more than the
#: sweep (a 1,000-state sweep takes about 50 microseconds).
PARALLEL_MIN_STATES = 20_000


@contextmanager
def numba_threads(n: int) -> Iterator[None]:
    """Run the enclosed numba kernels on ``n`` threads, restoring the count afterwards."""
    import numba

    saved = numba.get_num_threads()
    numba.set_num_threads(n)
    try:
        yield
    finally:
        numba.set_num_threads(saved)


def kernel_threads(n_states: int) -> AbstractContextManager[None]:
    """Run the enclosed numba kernels on one thread for small models, on all threads above.

    Models below the compile threshold run numpy kernels: nothing to set (numba stays unloaded).
    """
    if not compiled(n_states):
        return nullcontext()
    import numba

    all_threads: int = numba.config.NUMBA_NUM_THREADS  # type: ignore[attr-defined]
    return numba_threads(1 if n_states < PARALLEL_MIN_STATES else all_threads)


class ThreadChooser:
    """Call numba kernels on all threads or on one, whichever its own timings say is faster.

    On a quiet machine two threads win from about 20,000 states; when another process
    holds a core, a parallel sweep waits for the thread that core is not running and can be
    ten times slower than one thread. So each kernel is timed with both settings in its
    first two calls and runs with the faster one. The other setting is tried again now and
    then (the load may change), at most about once per ``PROBE_EVERY`` calls and rarely
    enough that the tries cost under 5 % (a setting ten times slower is tried once in 200
    calls). The kernels' results do not depend on the number of threads (fixed chunks and
    blocks), only their speed does. Costs two clock reads per call.
    """

    PROBE_EVERY = 32

    def __init__(self, n_states: int, clock: Callable[[], float] = time.perf_counter) -> None:
        self.clock = clock
        self.most = 1
        if n_states >= PARALLEL_MIN_STATES and compiled(n_states):
            import numba

            self.most = int(numba.get_num_threads())
        self.seconds: dict[Any, dict[int, float]] = {}
        self.calls: dict[Any, int] = {}
        self.probe_at: dict[Any, int] = {}

    def threads_for(self, kernel: Any) -> int:
        """The thread count of ``kernel``'s next call."""
        k = self.calls.get(kernel, 0)
        if k < 2:
            return self.most if k else 1
        seen = self.seconds[kernel]
        best = min(seen, key=seen.__getitem__)
        other = 1 if best == self.most else self.most
        if k >= self.probe_at.get(kernel, self.PROBE_EVERY):
            ratio = seen[other] / max(seen[best], 1e-9)
            self.probe_at[kernel] = k + max(self.PROBE_EVERY, int(20 * ratio))
            return other
        return best

    def __call__(self, kernel: Any, *args: Any) -> Any:
        """``kernel(*args)`` on the chosen number of threads."""
        if self.most == 1:
            return kernel(*args)
        n = self.threads_for(kernel)
        with numba_threads(n):
            t = self.clock()
            out = kernel(*args)
            elapsed = self.clock() - t
        self.calls[kernel] = self.calls.get(kernel, 0) + 1
        self.seconds.setdefault(kernel, {})[n] = elapsed
        return out


def direct(kernel: Any, *args: Any) -> Any:
    """Call ``kernel(*args)`` as it is (the default ``run`` of :func:`certified_sweep`)."""
    return kernel(*args)


F = TypeVar("F", bound=Callable[..., Any])


def threaded(fn: F) -> F:
    """Decorate a planner ``fn(mdp, ...)`` to run its kernels under :func:`kernel_threads`."""

    @functools.wraps(fn)
    def wrapper(mdp: Any, *args: Any, **kwargs: Any) -> Any:
        n = mdp.n_states if isinstance(mdp, MDP) else 0
        with kernel_threads(n):
            return fn(mdp, *args, **kwargs)

    return wrapper  # type: ignore[return-value]


def csr(mdp: MDP) -> tuple[np.ndarray, np.ndarray, np.ndarray, FloatArray]:
    """``(indptr, indices, data, r_flat)`` of ``mdp`` for the numba kernels (no copies)."""
    P = mdp.P
    return P.indptr, P.indices, P.data, np.ascontiguousarray(mdp.r).reshape(-1)


def common_options(
    mdp: Any, tol: Any, max_iter: Any, callback: Any, method: str
) -> tuple[MDP, float, int]:
    """Validate the arguments every discounted planner shares; ``(mdp, tol, max_iter)``."""
    m = require_mdp(mdp)
    require_discounted(m, method)
    check_callback(callback)
    return m, positive(tol, "tol"), integer(max_iter, "max_iter", minimum=1)


class Step(NamedTuple):
    """What one iteration of a planner hands to :func:`solver_loop`.

    ``residual`` and ``error_bound`` go into the :class:`~mdpkit.Progress` record (units
    there), ``done`` is the method's tolerance test, ``value`` and ``policy`` the read-only
    iterate. ``halt`` ends the loop at once, unreported (a non-finite iterate that every MPI
    rank saw; the caller raises after the loop).
    """

    residual: float
    error_bound: float
    done: bool
    value: np.ndarray | None = None
    policy: np.ndarray | None = None
    halt: bool = False


#: How a run ended -> its message (the one table, as SciPy's ``_status_message``).
MESSAGES = {
    "converged": "{rule}: error bound {bound:.3g} <= tol={tol:g}",
    "max_iter": "stopped by max_iter={max_iter}; error bound {bound:.3g} > tol={tol:g}",
    "callback": "stopped by the callback; error bound {bound:.3g} > tol={tol:g}",
    "polish": "{rule}, but {max_iter} certifying sweeps left error bound {bound:.3g} > tol={tol:g}",
    "halted": "stopped at a non-finite iterate (sweep {iterations})",
}


@dataclass(frozen=True)
class Outcome:
    """How :func:`solver_loop` ended: ``status`` is a key of :data:`MESSAGES`."""

    method: str
    tol: float
    max_iter: int
    start: float
    iterations: int
    error_bound: float
    status: str

    @property
    def converged(self) -> bool:
        """Whether the tolerance test passed."""
        return self.status == "converged"

    def message(self, rule: str) -> str:
        """The run's message from :data:`MESSAGES` (``rule`` names the certificate)."""
        return MESSAGES[self.status].format(
            rule=rule,
            bound=self.error_bound,
            tol=self.tol,
            max_iter=self.max_iter,
            iterations=self.iterations,
        )


def solver_loop(
    step: Callable[[int], Step],
    *,
    method: str,
    tol: float,
    max_iter: int,
    callback: Callable[[Progress], Any] | None,
    start: float,
    tell: Callable[[Callable[[Progress], Any] | None, Progress], bool] = notify,
) -> Outcome:
    """The one iteration loop: ``step(k)`` -> :class:`Progress` -> callback -> tolerance test.

    Runs ``step(1), step(2), ...`` (each does the method's work for iteration ``k``: its
    sweep and bounds) until a step's tolerance test passes (``"converged"``), the callback
    returns ``True`` (``"callback"``), ``max_iter`` steps are done (``"max_iter"``) or a step
    halts (``"halted"``). ``tell(callback, info)`` delivers each record (the distributed
    solver passes one that calls rank 0's callback and broadcasts its answer).
    """
    k = 0
    bound = math.inf
    status = "max_iter"
    while k < max_iter:
        k += 1
        s = step(k)
        if s.halt:
            status = "halted"
            break
        bound = s.error_bound
        info = Progress(
            method=method,
            iteration=k,
            total=max_iter,
            residual=s.residual,
            error_bound=bound,
            seconds=time.perf_counter() - start,
            value=s.value,
            policy=s.policy,
        )
        stop = tell(callback, info)
        if s.done:
            status = "converged"
            break
        if stop:
            status = "callback"
            break
    return Outcome(method, tol, max_iter, start, k, float(bound), status)


def finish(mdp: MDP, V: FloatArray, out: Outcome, *, rule: str, sweeps: int = 0) -> Solution:
    """Build the :class:`Solution` of ``V`` after the loop ``out``.

    ``rule`` names the certificate in the message; warns once (``warn_not_converged``) if
    the run did not converge.
    """
    from mdpkit.planning.kernels import q_values
    from mdpkit.planning.result import Solution

    Q = q_values(mdp, V)
    seconds = work_seconds(out.start)  # compiling is not solving (mdpkit._compile)
    message = out.message(rule)
    if not out.converged:
        warn_not_converged(out.method, message, stacklevel=4)
    return Solution.from_values(
        V,
        Q,
        tol=out.tol,
        iterations=out.iterations,
        seconds=seconds,
        converged=out.converged,
        method=out.method,
        error_bound=out.error_bound,
        message=message,
        sweeps=sweeps,
    )


def start_values(mdp: MDP, V0: Any) -> FloatArray:
    """Return a fresh float64 ``(S,)`` starting iterate: zeros, or ``V0`` checked finite."""
    if V0 is None:
        return np.zeros(mdp.n_states)
    return finite_array(V0, "V0", (mdp.n_states,))


def readonly(a: np.ndarray) -> np.ndarray:
    """Return a read-only view of ``a`` (handed to callbacks)."""
    v = a.view()
    v.flags.writeable = False
    return v


def check_finite(n_bad: int, method: str, k: int) -> None:
    """Raise a :class:`SolverError` as soon as an iterate holds a NaN or an infinity."""
    if n_bad:
        raise SolverError(
            f"{method}: the iterate became non-finite at sweep {k} ({int(n_bad)} states); "
            "check r, V0 and gamma for values that overflow"
        )


def certified_sweep(
    arrays: tuple[np.ndarray, np.ndarray, np.ndarray, FloatArray],
    gamma: float,
    n_actions: int,
    V: FloatArray,
    W: FloatArray,
    pol: IntArray,
    method: str,
    k: int,
    run: Callable[..., Any] = direct,
) -> tuple[float, float, float, float, float]:
    r"""One Bellman sweep ``W = T V`` (greedy actions into ``pol``) and its MacQueen bounds.

    Returns ``(dmin, dmax, lo, hi, bound)``: the extremes of ``W - V``, the bounds with
    :math:`V^* - W \in [lo, hi]` and the certified error ``(hi - lo) / 2`` of the corrected
    values. Raises as soon as ``W`` is non-finite (sweep number ``k``). Cost ``O(nnz(P))``.
    ``run(kernel, *args)`` calls the kernel (a :class:`ThreadChooser`, or :func:`direct`).
    """
    ip, ix, dt, r = arrays
    bellman_sweep_stats = kernels(pol.shape[0]).bellman_sweep_stats
    dmin, dmax, bad = run(bellman_sweep_stats, ip, ix, dt, r, gamma, V, n_actions, W, pol)
    check_finite(bad, method, k)
    lo, hi = macqueen_bounds(dmin, dmax, gamma)
    return dmin, dmax, lo, hi, error_bound(lo, hi)


def span_loop(
    mdp: MDP,
    V: FloatArray,
    *,
    tol: float,
    max_iter: int,
    method: str,
    callback: Callable[[Progress], Any] | None,
    start: float,
) -> tuple[FloatArray, IntArray, Outcome]:
    """Jacobi Bellman sweeps from ``V`` until the MacQueen bound is ``<= tol``.

    Returns ``(V_corrected, policy, outcome)``; ``V`` is overwritten.
    """
    arrays = csr(mdp)
    g, A = mdp.gamma, mdp.n_actions
    it = [V, np.empty_like(V)]  # the iterate and the buffer the next sweep writes
    pol = np.empty(mdp.n_states, dtype=np.int64)
    lo_hi = [0.0, 0.0]
    run = ThreadChooser(mdp.n_states)

    def sweep(k: int) -> Step:
        dmin, dmax, lo, hi, bound = certified_sweep(arrays, g, A, it[0], it[1], pol, method, k, run)
        it.reverse()
        lo_hi[:] = lo, hi
        return Step(max(abs(dmin), abs(dmax)), bound, bound <= tol, readonly(it[0]))

    out = solver_loop(
        sweep, method=method, tol=tol, max_iter=max_iter, callback=callback, start=start
    )
    return bound_corrected(it[0], *lo_hi), pol, out
