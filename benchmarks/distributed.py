"""Strong scaling of mdpkit.distributed on 1 and 2 ranks: time and bytes per sweep, peak memory.

One command runs everything (it launches ``mpiexec -n R`` on itself for each rank count)::

    python benchmarks/distributed.py                      # 2000 x 2000 grid, 10^6 random
    python benchmarks/distributed.py --grid-side 500 --random-states 100000  # quick

Two models, each built block by block (no rank holds the whole model):

* a noisy grid world from :func:`mdpkit.distributed.from_grid`, ``side x side`` cells
  (2052 x 2052 with 5 % obstacles: 4.0 * 10^6 states; goal in a corner, gamma = 0.99);
* a random sparse MDP from :func:`mdpkit.distributed.from_rows`, ``A = 5`` actions and 5
  random successors per pair, gamma = 0.95 (the same model whatever the rank count: rows are
  drawn in fixed chunks of states, each from its own seed).

For each, a baseline on one rank with one numba thread, then each rank count of ``--ranks``
with the node's cores shared between its ranks; ``--sweeps`` value-iteration sweeps are
timed (``max_iter``; the stopping rule cannot trigger first at ``tol=1e-14``), and each
rank reports its block, the bytes it sends per sweep, its build time, its peak resident
memory (``ru_maxrss``, which includes building the rows) and the steady memory of its rows
and vectors; the value exchange alone is timed over as many rounds (``exch s``). Prints one
table and writes ``benchmarks/results/distributed.json``. About 10 minutes on 2 busy cores.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp

CHUNK = 1 << 14


def grid_layout(side: int, seed: int = 0) -> list[str]:
    """Draw a ``side x side`` map: 5 % obstacles, the goal in the bottom-right corner."""
    rng = np.random.default_rng(seed)
    cells = np.where(rng.random((side, side)) < 0.05, "#", ".")
    cells[-1, -1] = "G"
    cells[0, 0] = "."
    return ["".join(row) for row in cells]


def random_rows(S: int, A: int = 5, k: int = 5, seed: int = 0):  # type: ignore[no-untyped-def]
    """``rows(start, stop)`` of a random sparse MDP, identical for any block split."""

    def chunk(c: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        rng = np.random.default_rng([seed, c])
        n = min(CHUNK, S - c * CHUNK)
        cols = np.sort(rng.integers(0, S, size=(n * A, k)), axis=1)
        data = rng.random((n * A, k))
        data /= data.sum(axis=1, keepdims=True)
        return cols, data, rng.random((n, A))

    def rows(start: int, stop: int) -> tuple[sp.csr_array, np.ndarray]:
        cols, data, rew = [], [], []
        for c in range(start // CHUNK, (stop - 1) // CHUNK + 1):
            cc, dd, rr = chunk(c)
            lo, hi = max(start, c * CHUNK) - c * CHUNK, min(stop, (c + 1) * CHUNK) - c * CHUNK
            cols.append(cc[lo * A : hi * A])
            data.append(dd[lo * A : hi * A])
            rew.append(rr[lo:hi])
        C, D = np.concatenate(cols), np.concatenate(data)
        n = stop - start
        P = sp.csr_array(
            (D.ravel(), C.ravel().astype(np.int32), np.arange(0, n * A * k + 1, k)),
            shape=(n * A, S),
        )
        return P, np.concatenate(rew)

    return rows


def worker(args: argparse.Namespace) -> None:
    """One rank's share of one benchmark run (under mpiexec)."""
    import numba

    from mdpkit import distributed as dist

    comm = dist.world()
    t0 = time.perf_counter()
    if args.model == "grid":
        block = dist.from_grid(grid_layout(args.grid_side), gamma=0.99)
    else:
        block = dist.from_rows(random_rows(args.random_states), args.random_states, 5, 0.95)
    comm.Barrier()
    build = time.perf_counter() - t0
    dist.value_iteration(block, max_iter=2, tol=1e-14)  # compile / load the kernels
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t0 = time.perf_counter()
        part = dist.value_iteration(block, max_iter=args.sweeps, tol=1e-14)
        wall = time.perf_counter() - t0
    from mdpkit.distributed._mpi import share_cores
    from mdpkit.distributed.halo import build_exchange

    with share_cores(comm) as threads:
        pass
    ex = build_exchange(comm, block.offsets, block.P.indices, "auto")
    comm.Barrier()
    t0 = time.perf_counter()
    for _ in range(args.sweeps):
        ex.update()
    exchange_s = comm.allreduce((time.perf_counter() - t0) / args.sweeps, op=dist.mpi().MAX)
    P = block.P
    model_bytes = P.data.nbytes + P.indices.nbytes + P.indptr.nbytes + block.r.nbytes
    vectors = ex.buffer.nbytes + 8 * 2 * block.n_local + part.Q.nbytes  # W, policy, Q
    row = {
        "rank": comm.rank,
        "start": block.start,
        "stop": block.stop,
        "nnz": int(block.P.nnz),
        "build_s": build,
        "model_mb": model_bytes / 2**20,
        "vectors_mb": vectors / 2**20,
        "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "threads": threads,
        "numba_max_threads": int(numba.config.NUMBA_NUM_THREADS),  # type: ignore[attr-defined]
    }
    rows = comm.gather(row, root=0)
    if comm.rank == 0:
        out = {
            "model": args.model,
            "n_ranks": comm.size,
            "n_states": block.n_states,
            "nnz": int(sum(r["nnz"] for r in rows)),
            "sweeps": part.iterations,
            "seconds_per_sweep": wall / part.iterations,
            "exchange_seconds": exchange_s,
            "exchange": part.exchange,
            "bytes_per_sweep": part.bytes_per_sweep,
            "ranks": rows,
        }
        Path(args.result).write_text(json.dumps(out))


def launch(
    model: str, n: int, args: argparse.Namespace, threads: int | None = None
) -> dict[str, Any]:
    """Run one model on ``n`` ranks under mpiexec and return rank 0's record."""
    mpiexec = Path(sys.executable).parent / "mpiexec"
    exe = str(mpiexec) if mpiexec.exists() else "mpiexec"
    with tempfile.TemporaryDirectory() as d:
        result = Path(d) / "r.json"
        cmd = [
            exe,
            "-n",
            str(n),
            sys.executable,
            __file__,
            "--worker",
            "--model",
            model,
            "--grid-side",
            str(args.grid_side),
            "--random-states",
            str(args.random_states),
            "--sweeps",
            str(args.sweeps),
            "--result",
            str(result),
        ]
        env = dict(os.environ)
        if threads is not None:
            env["NUMBA_NUM_THREADS"] = str(threads)
        done = subprocess.run(cmd, capture_output=True, text=True, env=env)
        if done.returncode != 0:
            raise SystemExit(f"{' '.join(cmd)} failed:\n{done.stderr[-3000:]}")
        record: dict[str, Any] = json.loads(result.read_text())
        return record


def main() -> None:
    """Run every model on every rank count, print the table and write the JSON."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--grid-side", type=int, default=2052)
    p.add_argument("--random-states", type=int, default=1_000_000)
    p.add_argument("--sweeps", type=int, default=20)
    p.add_argument("--ranks", default="1,2")
    p.add_argument("--out", default=str(Path(__file__).parent / "results" / "distributed.json"))
    p.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--model", help=argparse.SUPPRESS)
    p.add_argument("--result", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.worker:
        worker(args)
        return
    load = os.getloadavg()
    runs = []
    t_all = time.perf_counter()
    for model in ("grid", "random"):
        runs.append(launch(model, 1, args, threads=1))
        for n in (int(x) for x in args.ranks.split(",")):
            runs.append(launch(model, n, args))
    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; {os.cpu_count()} cores")
    head = (
        f"{'model':8} {'S':>9} {'nnz':>11} {'ranks':>5} {'thr':>3} {'s/sweep':>8} "
        f"{'speed-up':>8} {'exchange':>9} {'bytes/sweep':>11} {'exch s':>8} "
        f"{'peak MB per rank':>17} {'model+vec MB':>13} {'build s':>7}"
    )
    print(head)
    base: dict[str, float] = {}
    for run in runs:
        base.setdefault(run["model"], run["seconds_per_sweep"])
        peaks = " ".join(f"{r['peak_mb']:.0f}" for r in run["ranks"])
        model = max(r["model_mb"] + r["vectors_mb"] for r in run["ranks"])
        build = max(r["build_s"] for r in run["ranks"])
        print(
            f"{run['model']:8} {run['n_states']:>9} {run['nnz']:>11} {run['n_ranks']:>5} "
            f"{run['ranks'][0]['threads']:>3} {run['seconds_per_sweep']:>8.4f} "
            f"{base[run['model']] / run['seconds_per_sweep']:>7.2f}x {run['exchange']:>9} "
            f"{run['bytes_per_sweep']:>11} {run['exchange_seconds']:>8.5f} {peaks:>17} "
            f"{model:>13.0f} {build:>7.1f}"
        )
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    record = {
        "loadavg": load,
        "cores": os.cpu_count(),
        "runs": runs,
        "total_seconds": time.perf_counter() - t_all,
    }
    out.write_text(json.dumps(record, indent=1) + "\n")
    print(f"total {record['total_seconds']:.0f} s; written {out}")


if __name__ == "__main__":
    main()
