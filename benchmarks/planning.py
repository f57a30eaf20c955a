"""Planning at scale: mdpkit against mdpsolver, pymdptoolbox and plain scipy, side by side.

For each SIZE (number of states) and each family, in one process:

* (a) ``random``: :func:`mdpkit.testing.random_mdp` with A = 5, five random successors per
  pair, gamma = 0.95; (b) ``grid``: a noisy square grid world from :func:`mdpkit.worlds.grid`
  (side ``round(sqrt(SIZE))``, goal in the far corner, a puddle band), gamma = 0.99;
* a tight reference ``V*`` (mdpkit MPI to a certified 1e-10);
* the unavoidable kernel: one pass of ``data * V[indices]`` summed per row over P's CSR
  arrays, one thread (the faster of a numba loop and scipy's compiled mat-vec), and
  mdpkit's Bellman sweep as a multiple of it on one and on two threads;
* every run to ``max |V - V*| <= 1e-6``: mdpkit's ``'auto'`` and each method (certified
  ``tol = 1e-6``); mdpsolver's VI, GS, MPI and PI and pymdptoolbox's VI and PI, each with
  the loosest of its tolerances 1e-6, 1e-7, ... that reaches 1e-6 of V* (only that run is
  reported; a larger size starts one step looser than the smaller size's answer); a plain
  scipy.sparse VI with the sup-norm rule. Peers run in a forked child, killed after
  3 x ``--budget`` seconds (reported as ``>`` that); mdpkit's runs stop at the budget.
  Wall time includes each library's own input conversion; peak memory is the RSS
  high-water mark above the baseline during the run (sampled every 2 ms), conversion
  included.

Prints one table per size and writes JSON (``--out``, default ``planning-bench.json``).

    python benchmarks/planning.py 1000 10000             # quick: about a minute
    python benchmarks/planning.py 1000 10000 100000 1000000 --family random grid   # full
    python benchmarks/planning.py --quick                # 1000 and 10000, both families
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import os
import platform
import statistics
import sys
import threading
import time
import warnings
from collections.abc import Callable
from typing import Any

import numba
import numpy as np
import scipy.sparse as sp

import mdpkit
from mdpkit import MDP, worlds
from mdpkit.planning import METHODS, auto_method
from mdpkit.planning._loops import csr
from mdpkit.planning._numba import _row_dot, bellman_sweep_stats
from mdpkit.testing import random_mdp

TARGET = 1e-6
PEER_TOLS = (1e-6, 1e-7, 1e-8, 1e-9, 1e-10)


def build(family: str, size: int, seed: int = 0) -> MDP:
    """The benchmark model of ``family`` with about ``size`` states."""
    if family == "random":
        return random_mdp(size, 5, 5, seed, gamma=0.95)
    n = max(2, round(math.sqrt(size)))
    rows = []
    for i in range(n):
        row = ["."] * n
        if n > 4 and i == n // 2:
            for j in range(n // 4, n // 2):
                row[j] = "~"
        rows.append("".join(row))
    rows[-1] = rows[-1][:-1] + "G"
    return worlds.grid(rows, gamma=0.99)


class PeakRSS:
    """Context manager: RSS high-water mark above the entry baseline, in MB (sampled)."""

    def __init__(self) -> None:
        self.page = os.sysconf("SC_PAGE_SIZE")
        self.peak = 0
        self.base = 0
        self._stop = threading.Event()

    def _rss(self) -> int:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * self.page

    def _watch(self) -> None:
        while not self._stop.is_set():
            self.peak = max(self.peak, self._rss())
            time.sleep(0.002)

    def __enter__(self) -> PeakRSS:
        """Record the baseline RSS and start sampling it every 2 ms."""
        self.base = self._rss()
        self.peak = self.base
        self._thread = threading.Thread(target=self._watch, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        """Stop the sampler and take a last sample; exceptions propagate."""
        self._stop.set()
        self._thread.join()
        self.peak = max(self.peak, self._rss())

    @property
    def mb(self) -> float:
        return (self.peak - self.base) / 2**20


def measure(fn: Callable[[], tuple[np.ndarray, int]], V_star: np.ndarray) -> dict[str, Any]:
    """Run ``fn() -> (V, sweeps)``; wall time, peak memory and error against ``V_star``."""
    print(".", end="", file=sys.stderr, flush=True)
    with PeakRSS() as mem:
        start = time.perf_counter()
        V, sweeps = fn()
        seconds = time.perf_counter() - start
    err = float(np.max(np.abs(np.asarray(V, dtype=np.float64) - V_star)))
    return {"seconds": seconds, "sweeps": int(sweeps), "peak_mb": mem.mb, "error": err}


def measure_in_child(
    fn: Callable[[], tuple[np.ndarray, int]], V_star: np.ndarray, timeout: float
) -> dict[str, Any]:
    """Run :func:`measure` in a forked child, killed after ``timeout`` seconds.

    Peers cannot be interrupted otherwise. A killed run reports ``{"timeout": timeout}``.
    """
    ctx = multiprocessing.get_context("fork")
    recv, send = ctx.Pipe(duplex=False)

    def child() -> None:
        try:
            send.send(measure(fn, V_star))
        except BaseException as exc:  # a peer's failure is reported, not fatal
            send.send({"skipped": f"failed: {type(exc).__name__}: {exc}"})

    proc = ctx.Process(target=child, daemon=True)
    proc.start()
    send.close()
    try:
        if recv.poll(timeout):
            return dict(recv.recv())
        return {"timeout": timeout}
    except EOFError:
        return {"skipped": f"crashed (exit code {proc.exitcode})"}
    finally:
        proc.kill()
        proc.join()


#: Index into PEER_TOLS where each peer's tolerance ladder starts, per family: the ladder of
#: the previous size (one step looser), so a large size does not repeat every loose try.
_LADDER: dict[tuple[str, str], int] = {}


def median_time(fn: Callable[[], Any], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


@numba.njit(cache=True)
def row_sums(indptr, indices, data, V, out):  # type: ignore[no-untyped-def]
    """The unavoidable kernel on one thread: ``out[j] = sum_k data[k] V[indices[k]]`` per row.

    Unsigned gathers, as in the sweeps, so the yardstick is as fast as the loop can be.
    """
    for j in range(out.shape[0]):
        out[j] = _row_dot(indptr, indices, data, V, np.uint64(j))


def kernel_figures(m: MDP, repeats: int) -> dict[str, float]:
    """The unavoidable kernel (one thread) and mdpkit's Bellman sweep on 1 and 2 threads."""
    ip, ix, dt, r = csr(m)
    S, A = m.n_states, m.n_actions
    V = np.random.default_rng(0).random(S)
    out = np.empty(S * A)
    W = np.empty(S)
    pol = np.empty(S, dtype=np.int64)
    saved = numba.get_num_threads()
    row_sums(ip, ix, dt, V, out)
    np.testing.assert_allclose(out, m.P @ V, rtol=1e-12)  # the yardstick computes P V
    numba_loop = median_time(lambda: row_sums(ip, ix, dt, V, out), repeats)
    scipy_mv = median_time(lambda: m.P @ V, repeats)
    fig = {"kernel_numba_s": numba_loop, "kernel_scipy_s": scipy_mv}
    kernel = min(numba_loop, scipy_mv)
    for threads in sorted({1, min(2, numba.config.NUMBA_NUM_THREADS)}):
        numba.set_num_threads(threads)
        bellman_sweep_stats(ip, ix, dt, r, m.gamma, V, A, W, pol)
        t = median_time(lambda: bellman_sweep_stats(ip, ix, dt, r, m.gamma, V, A, W, pol), repeats)
        fig[f"sweep_{threads}t_s"] = t
        fig[f"sweep_{threads}t_multiple"] = t / kernel
    numba.set_num_threads(saved)
    fig["kernel_s"] = kernel
    return fig


def mdpkit_runs(m: MDP, V_star: np.ndarray, budget: float) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    keys = ["auto", *METHODS]
    for key in keys:
        if key == "lp" and m.n_states * m.n_actions > 10_000:
            out[key] = {"skipped": "LP above 10,000 state-action pairs"}
            continue
        start = time.perf_counter()
        options: dict[str, Any] = {"tol": TARGET}
        if key != "lp":
            options["callback"] = lambda info, t0=start: time.perf_counter() - t0 > budget

        def run(key: str = key, options: dict[str, Any] = options) -> tuple[np.ndarray, int]:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                sol = mdpkit.solve(m, key, **options)
            run.sol = sol  # type: ignore[attr-defined]
            return sol.V, sol.sweeps

        res = measure(run, V_star)
        sol = run.sol  # type: ignore[attr-defined]
        res.update(method=sol.method, converged=sol.converged, error_bound=sol.error_bound)
        if not sol.converged:
            res["note"] = f"stopped at the {budget:g} s budget"
        out[key] = res
    return out


def mdpsolver_runs(
    m: MDP, V_star: np.ndarray, budget: float, parallel: bool, family: str
) -> dict[str, dict[str, Any]]:
    try:
        import mdpsolver
    except ImportError:
        return {"mdpsolver": {"skipped": "not installed (pip install mdpsolver)"}}
    S, A = m.n_states, m.n_actions
    ip, ix, dt, r = csr(m)
    out: dict[str, dict[str, Any]] = {}
    for name, alg, upd in (
        ("vi", "vi", "standard"),
        ("gs", "vi", "gs"),
        ("mpi", "mpi", "standard"),
        ("pi", "pi", "standard"),
    ):
        best: dict[str, Any] | None = None
        first = max(0, _LADDER.get((family, name), 0) - 1)
        for i, tol in enumerate(PEER_TOLS[first:], first):

            def run(tol: float = tol, alg: str = alg, upd: str = upd) -> tuple[np.ndarray, int]:
                probs = [
                    [dt[ip[x * A + a] : ip[x * A + a + 1]].tolist() for a in range(A)]
                    for x in range(S)
                ]
                cols = [
                    [ix[ip[x * A + a] : ip[x * A + a + 1]].tolist() for a in range(A)]
                    for x in range(S)
                ]
                mdl = mdpsolver.model()
                mdl.mdp(
                    discount=m.gamma,
                    rewards=np.asarray(m.r).tolist(),
                    tranMatProbs=probs,
                    tranMatColumns=cols,
                )
                del probs, cols
                mdl.solve(
                    algorithm=alg,
                    update=upd,
                    tolerance=tol,
                    verbose=False,
                    parallel=parallel and upd == "standard",
                )
                return np.array(mdl.getValueVector()), 0

            res = measure_in_child(run, V_star, 3 * budget)
            res["tolerance"] = tol
            best = res
            if "error" not in res or res["error"] <= TARGET or res["seconds"] > budget:
                _LADDER[(family, name)] = i
                break
        assert best is not None
        if best.get("error", 0.0) > TARGET:
            best["note"] = "did not reach 1e-6 of V*"
        out[f"mdpsolver {name}"] = best
    return out


def toolbox_runs(m: MDP, V_star: np.ndarray, budget: float) -> dict[str, dict[str, Any]]:
    try:
        import mdptoolbox.mdp as tb
    except ImportError:
        return {"pymdptoolbox": {"skipped": "not installed (pip install pymdptoolbox)"}}
    S, A = m.n_states, m.n_actions
    out: dict[str, dict[str, Any]] = {}
    limit = {"vi": 50_000, "pi": 5_000}  # above, over 2 minutes; its PI solves densely
    for name in ("vi", "pi"):
        if S > limit[name]:
            out[f"pymdptoolbox {name}"] = {"skipped": f"above {limit[name]:,} states"}
            continue
        best: dict[str, Any] | None = None
        for tol in PEER_TOLS if name == "vi" else (None,):

            def run(tol: float | None = tol, name: str = name) -> tuple[np.ndarray, int]:
                P = [sp.csr_matrix(m.P[a::A]) for a in range(A)]
                R = np.asarray(m.r)
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    if name == "vi":
                        solver = tb.ValueIteration(P, R, m.gamma, epsilon=tol, max_iter=10**6)
                    else:
                        solver = tb.PolicyIteration(P, R, m.gamma, eval_type=0)
                    solver.run()
                return np.asarray(solver.V, dtype=np.float64), int(solver.iter)

            res = measure_in_child(run, V_star, 3 * budget)
            if "error" not in res:
                best = res
                break
            res["tolerance"] = tol
            stalled = best is not None and res["error"] > 0.1 * best.get("error", np.inf)
            best = res
            if res["error"] <= TARGET or res["seconds"] > budget or stalled:
                break
        assert best is not None
        if best.get("error", 0.0) > TARGET:
            best["note"] = "did not reach 1e-6 of V* (its stop certifies the policy, not V)"
        out[f"pymdptoolbox {name}"] = best
    return out


def scipy_vi(m: MDP, V_star: np.ndarray, budget: float) -> dict[str, Any]:
    """Plain scipy.sparse VI with the sup-norm rule (gamma/(1-gamma)) |dV| < 1e-6."""
    S, A, g = m.n_states, m.n_actions, m.gamma

    def run() -> tuple[np.ndarray, int]:
        P, r = m.P, np.asarray(m.r)
        V = np.zeros(S)
        k = 0
        while True:
            V_new = (r + g * (P @ V).reshape(S, A)).max(axis=1)
            k += 1
            delta = np.max(np.abs(V_new - V))
            V = V_new
            if g / (1 - g) * delta < TARGET:
                return V, k

    return {"scipy vi": measure_in_child(run, V_star, 3 * budget)}


def warm_up() -> float:
    """Load (or, on a fresh install, compile) every kernel once; returns the seconds taken."""
    t = time.perf_counter()
    for m in (random_mdp(50, 5, 5, 0), build("grid", 49)):
        for key in METHODS:
            mdpkit.solve(m, key, tol=1e-6)
    return time.perf_counter() - t


def bench(
    family: str, size: int, peers: bool, budget: float, repeats: int, parallel: bool
) -> dict[str, Any]:
    t = time.perf_counter()
    m = build(family, size)
    built = time.perf_counter() - t
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        V_star = mdpkit.solve(m, "mpi", tol=1e-10, max_iter=10**6).V
    runs = mdpkit_runs(m, V_star, budget)
    if peers:
        runs.update(mdpsolver_runs(m, V_star, budget, parallel, family))
        runs.update(toolbox_runs(m, V_star, budget))
        runs.update(scipy_vi(m, V_star, budget))
    return {
        "family": family,
        "n_states": m.n_states,
        "n_actions": m.n_actions,
        "nnz": m.nnz,
        "gamma": m.gamma,
        "build_seconds": built,
        "auto_choice": auto_method(m),
        "kernel": kernel_figures(m, repeats),
        "runs": runs,
    }


def table(entry: dict[str, Any]) -> str:
    k = entry["kernel"]
    auto = entry["runs"]["auto"]["seconds"]
    lines = [
        f"\n{entry['family']}: S = {entry['n_states']:,}, A = {entry['n_actions']}, "
        f"nnz(P) = {entry['nnz']:,}, gamma = {entry['gamma']:g}, auto -> {entry['auto_choice']}",
        f"  unavoidable kernel (1 thread): {k['kernel_s'] * 1e3:.2f} ms; mdpkit Bellman sweep "
        + ", ".join(
            f"{t} thread{'s' if t > 1 else ''}: {k[f'sweep_{t}t_s'] * 1e3:.2f} ms "
            f"({k[f'sweep_{t}t_multiple']:.2f}x kernel)"
            for t in (1, 2)
            if f"sweep_{t}t_s" in k
        ),
        f"  {'run':24s} {'seconds':>9s} {'sweeps':>7s} {'peak MB':>8s} {'max|V-V*|':>10s} "
        f"{'x auto':>7s}",
    ]
    for name, res in entry["runs"].items():
        if "skipped" in res:
            lines.append(f"  {name:24s} skipped: {res['skipped']}")
            continue
        if "timeout" in res:
            lines.append(
                f"  {name:24s} {'>' + format(res['timeout'], 'g'):>9s}"
                f"{'':>28s}{'>' + format(res['timeout'] / auto, '.1f'):>8s}  killed: no result"
            )
            continue
        note = f"  {res['note']}" if "note" in res else ""
        lines.append(
            f"  {name:24s} {res['seconds']:9.3f} {res['sweeps']:7d} {res['peak_mb']:8.1f} "
            f"{res['error']:10.1e} {res['seconds'] / auto:7.2f}{note}"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("sizes", nargs="*", type=int, metavar="SIZE")
    p.add_argument("--family", nargs="+", choices=("random", "grid"), default=["random", "grid"])
    p.add_argument("--quick", action="store_true", help="sizes 1000 and 10000")
    p.add_argument("--no-peers", action="store_true", help="mdpkit only")
    p.add_argument("--budget", type=float, default=120.0, help="seconds per run before it stops")
    p.add_argument("--repeats", type=int, default=5, help="repeats of the kernel timings")
    p.add_argument("--out", default="planning-bench.json", help="JSON output file")
    p.add_argument(
        "--serial-peers",
        action="store_true",
        help="run mdpsolver on one thread (its thread pool spins on a loaded machine)",
    )
    args = p.parse_args(argv)
    sizes = args.sizes or ([1000, 10000] if args.quick else [1000, 10000, 100000])
    with open("/proc/loadavg") as f:
        load = f.read().split()[:3]
    meta = {
        "serial_peers": args.serial_peers,
        "python": sys.version.split()[0],
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
        "numba_threads": numba.config.NUMBA_NUM_THREADS,
        "loadavg_start": load,
        "mdpkit": mdpkit.__version__,
    }
    print(
        f"load average {' '.join(load)}; {os.cpu_count()} CPUs; "
        f"numba threads {numba.config.NUMBA_NUM_THREADS}"
    )
    meta["warm_up_seconds"] = warm_up()
    print(f"kernels loaded in {meta['warm_up_seconds']:.2f} s (not timed below)")
    results = []
    for size in sizes:
        for family in args.family:
            entry = bench(
                family, size, not args.no_peers, args.budget, args.repeats, not args.serial_peers
            )
            print(table(entry), flush=True)
            results.append(entry)
            with open(args.out, "w") as f:
                json.dump({"meta": meta, "results": results}, f, indent=1, default=float)
    print(f"\nJSON written to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
