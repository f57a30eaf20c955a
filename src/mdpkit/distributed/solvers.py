r"""Value iteration and modified policy iteration over MPI, one block of states per rank.

Each sweep refreshes the values a block reads (:mod:`mdpkit.distributed.halo`), runs the
single-process numba kernel on the block's CSR rows, and combines ``min`` / ``max`` of
:math:`V_{new} - V` over all ranks with one ``Allreduce``; the stopping rule is the one of
:mod:`mdpkit.planning.stopping` (MacQueen bounds), so a distributed run performs the same
arithmetic, takes the same number of sweeps and certifies the same ``error_bound`` as
:func:`mdpkit.value_iteration` on one process.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.sparse as sp

from mdpkit._result import Progress, notify, warn_not_converged
from mdpkit._typing import FloatArray
from mdpkit._validate import callback as check_callback
from mdpkit._validate import choice, finite_array, integer, nonnegative, positive
from mdpkit.distributed._mpi import mpi, share_cores
from mdpkit.distributed.block import Block
from mdpkit.distributed.guard import abort_on_error, collective
from mdpkit.distributed.halo import build_exchange
from mdpkit.distributed.result import BlockSolution
from mdpkit.errors import ValidationError
from mdpkit.planning._loops import Step, check_finite, solver_loop
from mdpkit.planning._numba import (
    bellman_sweep_stats,
    policy_buffers,
    policy_rows,
    policy_sweep_stats,
)
from mdpkit.planning.kernels import greedy, row_max
from mdpkit.planning.stopping import (
    bound_corrected,
    error_bound,
    evaluation_done,
    macqueen_bounds,
)

__all__ = ["modified_policy_iteration", "solve", "value_iteration"]


def _check_block(block: Block, method: str) -> Block:
    if block.gamma >= 1.0:
        raise ValidationError(
            f"gamma = 1 is not supported by {method}: the infinite-horizon value may be "
            "unbounded; use gamma < 1"
        )
    return block


def _require_block(block: Any) -> Block:
    if not isinstance(block, Block):
        raise ValidationError(
            f"block must be a mdpkit.distributed.Block (from_rows, from_grid, from_shards, "
            f"from_mdp), got {type(block).__name__}"
        )
    return block


def _run(block: Block, **options: Any) -> BlockSolution:
    """:func:`_loop` with this node's cores shared between its ranks."""
    _require_block(block)
    b = collective(block.comm, lambda: _check_block(block, options["method"]))
    with share_cores(b.comm):
        return _loop(b, **options)


def _loop(
    block: Block,
    *,
    method: str,
    tol: Any,
    max_iter: Any,
    V0: Any,
    callback: Any,
    exchange: str,
    n_eval: int,
    eval_ratio: float = 0.0,
) -> BlockSolution:
    """Run the shared loop: Bellman sweep, global bounds, then up to ``n_eval`` policy sweeps.

    The policy sweeps stop by :func:`~mdpkit.planning.stopping.evaluation_done`.
    """
    MPI = mpi()
    b = block
    comm, g, A, n = b.comm, b.gamma, b.n_actions, b.n_local

    def options() -> tuple[float, int, str, FloatArray | None]:
        check_callback(callback)
        start_V = None if V0 is None else finite_array(V0, "V0", (b.n_states,))
        return (
            positive(tol, "tol"),
            integer(max_iter, "max_iter", minimum=1),
            choice(exchange, "exchange", ("auto", "halo", "allgather")),
            start_V,
        )

    tol, max_iter, exchange, start_V = collective(comm, options)
    with abort_on_error(comm):
        ex = build_exchange(comm, b.offsets, b.P.indices, exchange)
    ip, ix, dt = b.P.indptr, ex.indices, b.P.data
    r = np.ascontiguousarray(b.r).reshape(-1)
    V = ex.values
    if start_V is not None:
        V[:] = start_V[b.start : b.stop]
    W = np.empty(n)
    pol = np.empty(n, dtype=np.int64)
    rows = np.zeros(n, dtype=np.int64)  # row x of the compact P_pi is its policy row
    compact = policy_buffers(ip, ix, A, False)
    asks = comm.allreduce(comm.rank == 0 and callback is not None, op=MPI.LOR)
    red = np.empty(3)
    st = {"lo": 0.0, "hi": 0.0, "dmin": 0.0, "dmax": 0.0, "sweeps": 0, "bad": 0, "at": 0}

    def reduce(lo: float, hi: float, n_bad: int) -> bool:
        """Global ``(min, max)`` of a sweep's change into ``red``; True if any rank is bad."""
        red[:] = (-lo, hi, n_bad)
        comm.Allreduce(MPI.IN_PLACE, red, op=MPI.MAX)
        if red[2] > 0:
            st["bad"] = int(comm.allreduce(int(n_bad)))
        return bool(red[2] > 0)

    def evaluate(k: int) -> bool:
        """Up to ``n_eval`` Jacobi sweeps of the current policy; False if one is non-finite."""
        if n_eval:
            policy_rows(ip, ix, dt, r, A, pol, False, g, compact)
        pp, px, pd, pr, _ = compact
        for _ in range(n_eval):
            ex.update()
            emin, emax, e_bad = policy_sweep_stats(pp, px, pd, pr, g, ex.buffer, 1, rows, W)
            failed = reduce(emin, emax, e_bad)
            V[:] = W
            st["sweeps"] += 1
            if failed:
                st["at"] = k - 1
                return False
            if evaluation_done(red[1] + red[0], st["dmax"] - st["dmin"], g, tol, eval_ratio):
                break
        return True

    def step(k: int) -> Step:
        if k > 1 and not evaluate(k):
            return Step(math.nan, math.nan, False, halt=True)
        ex.update()
        dmin, dmax, n_bad = bellman_sweep_stats(ip, ix, dt, r, g, ex.buffer, A, W, pol)
        st["sweeps"] += 1
        if reduce(dmin, dmax, n_bad):
            st["at"] = k
            return Step(math.nan, math.nan, False, halt=True)
        V[:] = W
        st["dmin"], st["dmax"] = -float(red[0]), float(red[1])
        st["lo"], st["hi"] = macqueen_bounds(st["dmin"], st["dmax"], g)
        bound = error_bound(st["lo"], st["hi"])
        return Step(max(abs(st["dmin"]), abs(st["dmax"])), bound, bound <= tol)

    def tell(cb: Callable[[Progress], Any] | None, info: Progress) -> bool:
        """Rank 0's callback decides; every rank learns its answer."""
        if not asks:
            return False
        stop = notify(cb, info) if comm.rank == 0 else False
        return bool(comm.bcast(stop, root=0))

    start = time.perf_counter()
    with abort_on_error(comm):
        out = solver_loop(
            step,
            method=method,
            tol=tol,
            max_iter=max_iter,
            callback=callback,
            start=start,
            tell=tell,
        )
    k, bound, lo, hi = out.iterations, out.error_bound, st["lo"], st["hi"]
    sweeps = int(st["sweeps"])
    bad = int(st["bad"])
    collective(comm, lambda: check_finite(bad, method, int(st["at"])))
    with abort_on_error(comm):
        V[:] = bound_corrected(V, lo, hi)
        ex.update()
        local = sp.csr_array((dt, ix, ip), shape=(n * A, ex.buffer.size))
        Q = (local @ ex.buffer).reshape(n, A)
        Q *= g
        Q += b.r
        V_out = V.copy()
        red[:2] = (float(np.max(np.abs(row_max(Q) - V_out))), time.perf_counter() - start)
        comm.Allreduce(MPI.IN_PLACE, red[:2], op=MPI.MAX)
        total_bytes = int(comm.allreduce(ex.bytes_sent))
    where = f"{comm.size} rank{'s' if comm.size > 1 else ''}, {ex.mode} exchange"
    message = f"{out.message('MacQueen bounds')} ({where})"
    if not out.converged and comm.rank == 0:
        warn_not_converged(method, message, stacklevel=5)
    return BlockSolution(
        V=V_out,
        Q=Q,
        policy=greedy(Q, 2 * tol),
        start=b.start,
        stop=b.stop,
        n_states=b.n_states,
        iterations=k,
        sweeps=sweeps,
        seconds=float(red[1]),
        residual=float(red[0]),
        error_bound=float(bound),
        converged=out.converged,
        method=method,
        message=message,
        exchange=ex.mode,
        bytes_per_sweep=total_bytes,
        n_ranks=comm.size,
    )


def value_iteration(
    block: Block,
    *,
    tol: float = 1e-8,
    max_iter: int = 1_000_000,
    V0: FloatArray | None = None,
    callback: Callable[[Progress], Any] | None = None,
    exchange: str = "auto",
) -> BlockSolution:
    r"""Value iteration with the MacQueen stopping rule, over the ranks of ``block.comm``.

    .. math:: V_{k+1}(x) = \max_a r(x,a) + \gamma \sum_y P(x,a,y) V_k(y)

    Stops once the MacQueen bounds :math:`\frac{\gamma}{1-\gamma}[\min d, \max d]` on
    :math:`V^* - V_{k+1}` (``d = V_{k+1} - V_k``, global ``min``/``max``) are at most
    ``2 * tol`` apart and returns the bound-corrected midpoint, exactly as
    :func:`mdpkit.value_iteration` (``stopping="span"``) does on one process. Collective: every
    rank calls it with its own block.

    Cost per sweep and rank: ``O(nnz + n*A)`` for the kernel, one value exchange (the halo's
    ``8 h`` bytes, or an ``Allgatherv`` of ``8 S``) and one ``Allreduce`` of three numbers.

    Parameters
    ----------
    block : Block
        This rank's rows (:func:`from_rows`, :func:`from_grid`, :func:`from_shards`,
        :func:`from_mdp`).
    tol : float
        Certified bound on ``max |V - V*|`` (> 0).
    max_iter : int
        At most this many sweeps (>= 1); if reached, ``converged=False`` and rank 0 issues one
        :class:`~mdpkit.errors.ConvergenceWarning`.
    V0 : (S,) array, optional
        Starting values (default 0); each rank uses its own block of them.
    callback : callable, optional
        Rank 0's ``callback(info)`` is called after each sweep with a
        :class:`~mdpkit.Progress` whose ``residual`` and ``error_bound`` are global and whose
        ``value`` is ``None`` (``V`` is spread over the ranks); returning ``True`` stops
        every rank. Callbacks on other ranks are never called.
    exchange : {"auto", "halo", "allgather"}
        How values are exchanged (:func:`~mdpkit.distributed.halo.build_exchange`).

    Returns
    -------
    BlockSolution
        This rank's ``V``, ``Q``, ``policy`` and the global scalars; combine with
        :func:`gather_solution` or :func:`write_solution`.

    Raises
    ------
    ValidationError
        On a bad argument (on every rank), or ``gamma = 1``.
    SolverError
        On every rank as soon as an iterate is not finite.

    References
    ----------
    Puterman, M. L. (1994). *Markov Decision Processes*, Wiley, §6.6.3.

    Examples
    --------
    >>> from mdpkit import worlds
    >>> from mdpkit.distributed import from_mdp
    >>> part = value_iteration(from_mdp(worlds.lab("stochastic")))
    >>> part.error_bound <= 1e-8, int(part.policy[15])
    (True, 4)
    """
    return _run(
        block,
        method="value_iteration",
        tol=tol,
        max_iter=max_iter,
        V0=V0,
        callback=callback,
        exchange=exchange,
        n_eval=0,
    )


def modified_policy_iteration(
    block: Block,
    *,
    n_eval: int = 50,
    eval_ratio: float = 0.1,
    tol: float = 1e-8,
    max_iter: int = 100_000,
    V0: FloatArray | None = None,
    callback: Callable[[Progress], Any] | None = None,
    exchange: str = "auto",
) -> BlockSolution:
    r"""Solve by modified (optimistic) policy iteration over MPI (Puterman 1994, §6.5).

    Each improvement step is a Bellman sweep :math:`V' = T V` giving the greedy policy
    :math:`\pi` and the MacQueen bounds; unless they certify ``tol``, up to ``n_eval``
    evaluation sweeps :math:`V \leftarrow r_\pi + \gamma P_\pi V` follow, stopped early by
    the rule of :func:`mdpkit.planning.modified_policy_iteration` with
    ``evaluation="jacobi"`` (whose results these equal). The stopping rule and the returned
    bound-corrected ``V`` are those of :func:`value_iteration`; each evaluation sweep costs
    one value exchange, ``O(nnz / A)`` (one row per state) and a reduction of two numbers.

    Parameters
    ----------
    block : Block
    n_eval : int
        At most this many evaluation sweeps per improvement (>= 0; 0 is value iteration).
    eval_ratio : float
        Adaptive stop of the evaluation sweeps (>= 0), as in the single-process solver.
    tol, max_iter, V0, callback, exchange
        As in :func:`value_iteration`; ``max_iter`` counts improvement steps.

    Returns
    -------
    BlockSolution
        ``method="modified_policy_iteration"``; ``sweeps`` counts both kinds of sweep.

    Raises
    ------
    ValidationError
        On a bad argument, or ``gamma = 1``.

    References
    ----------
    Puterman, M. L. and Shin, M. C. (1978). Modified policy iteration algorithms for
    discounted Markov decision problems. *Management Science* 24(11).

    Examples
    --------
    >>> from mdpkit import worlds
    >>> from mdpkit.distributed import from_mdp
    >>> part = modified_policy_iteration(from_mdp(worlds.lab("stochastic")), n_eval=5)
    >>> part.error_bound <= 1e-8
    True
    """
    m = integer(n_eval, "n_eval", minimum=0)
    ratio = nonnegative(eval_ratio, "eval_ratio")
    return _run(
        block,
        method="modified_policy_iteration",
        tol=tol,
        max_iter=max_iter,
        V0=V0,
        callback=callback,
        exchange=exchange,
        n_eval=m,
        eval_ratio=ratio,
    )


def solve(block: Block, method: str = "auto", **options: Any) -> BlockSolution:
    """Dispatch to the distributed solver of ``method`` in :data:`mdpkit.planning.METHODS`.

    ``method`` is ``'auto'`` (the rule of :func:`mdpkit.planning.auto_method`, with
    ``'mpi'`` where it picks a method that does not run distributed; ``BlockSolution.method``
    records the solver that ran) or a short or long name of a method that runs distributed
    (``'vi'``, ``'mpi'``); keyword options go to the solver.

    Raises
    ------
    ValidationError
        For another method (the distributed planners are the sweep-based ones).

    Examples
    --------
    >>> from mdpkit import worlds
    >>> from mdpkit.distributed import from_mdp
    >>> solve(from_mdp(worlds.lab("deterministic")), "vi").method
    'value_iteration'
    >>> solve(from_mdp(worlds.lab("deterministic").with_gamma(0.9995))).method
    'modified_policy_iteration'
    """
    from mdpkit.planning.methods import METHODS, auto_method, resolve

    key = resolve(method, distributed=True)
    if key == "auto":
        key = auto_method(_require_block(block), distributed=True)
    result: BlockSolution = METHODS[key].load_distributed()(block, **options)
    return result
