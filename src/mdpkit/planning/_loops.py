"""Shared pieces of the sweep-based planners: CSR views, the non-finite check, the span loop."""

from __future__ import annotations

import functools
import time
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager, nullcontext
from typing import TYPE_CHECKING, Any, TypeVar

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


def finish(
    mdp: MDP,
    V: FloatArray,
    *,
    tol: float,
    iterations: int,
    max_iter: int,
    start: float,
    converged: bool,
    method: str,
    bound: float,
    sweeps: int,
    what: str,
) -> Solution:
    """Build the :class:`Solution` of ``V``.

    Warns once (``warn_not_converged``) if not converged.
    """
    from mdpkit.planning.kernels import q_values
    from mdpkit.planning.result import Solution

    Q = q_values(mdp, V)
    seconds = work_seconds(start)  # compiling is not solving (mdpkit._compile)
    if converged:
        message = f"{what}: error bound {bound:.3g} <= tol={tol:g}"
    else:
        why = f"max_iter={max_iter}" if iterations >= max_iter else "the callback"
        message = f"stopped by {why}; error bound {bound:.3g} > tol={tol:g}"
        warn_not_converged(method, message, stacklevel=4)
    return Solution.from_values(
        V,
        Q,
        tol=tol,
        iterations=iterations,
        seconds=seconds,
        converged=converged,
        method=method,
        error_bound=bound,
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
) -> tuple[FloatArray, IntArray, float, int, bool]:
    """Jacobi Bellman sweeps from ``V`` until the MacQueen bound is ``<= tol``.

    Returns ``(V_corrected, policy, error_bound, sweeps, converged)``; ``V`` is overwritten.
    """
    ip, ix, dt, r = csr(mdp)
    g, A = mdp.gamma, mdp.n_actions
    W = np.empty_like(V)
    pol = np.empty(mdp.n_states, dtype=np.int64)
    bound = np.inf
    lo = hi = 0.0
    k = 0
    converged = False
    run = ThreadChooser(mdp.n_states)
    while k < max_iter:
        k += 1
        dmin, dmax, lo, hi, bound = certified_sweep(
            (ip, ix, dt, r), g, A, V, W, pol, method, k, run
        )
        V, W = W, V
        info = Progress(
            method,
            k,
            max_iter,
            max(abs(dmin), abs(dmax)),
            bound,
            time.perf_counter() - start,
            readonly(V),
        )
        stop = notify(callback, info)
        if bound <= tol:
            converged = True
            break
        if stop:
            break
    return bound_corrected(V, lo, hi), pol, bound, k, converged
