"""Start-up cost: how long the first things a user types take, each in a fresh interpreter.

Times, as the wall clock of a child process (interpreter start included):

* ``import mdpkit`` (``python -c "import mdpkit"``);
* ``mdpkit --help``;
* ``mdpkit solve stochastic`` (16 states) with the numba cache warm, and with an empty
  numba cache (``NUMBA_CACHE_DIR`` set to a fresh temporary folder for each run, as on
  the first run after ``pip install``);
* ``mdpkit pomdp lab``, warm and with an empty cache;
* optionally (``--lab``) ``mdpkit lab --quick`` twice in one fresh cache: the first run
  after install against the second;
* optionally (``--threshold``) the measurement behind ``COMPILE_MIN_STATES``
  (:mod:`mdpkit.planning._backend`): for grid worlds of growing size, each planner on the
  numpy kernels against the numba ones (compiled beforehand), beside the cost of loading
  the numba kernels from a warm cache in a fresh interpreter.

Each warm command runs once untimed (to fill the numba cache and the file cache), then
``--runs`` times; the best and the median are printed, with the load average before and
after and the CPUs the process may use. Run it pinned to one core on a quiet machine:

    taskset -c 0 python benchmarks/startup.py               # about a minute
    taskset -c 0 python benchmarks/startup.py --lab --out startup.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time

#: The console script ``mdpkit``, run in a fresh interpreter.
CLI = "import sys; from mdpkit.cli import main; sys.exit(main(sys.argv[1:]))"

#: ``(label, python arguments, empty numba cache?)`` of each timed command.
COMMANDS: tuple[tuple[str, tuple[str, ...], bool], ...] = (
    ("import mdpkit", ("-c", "import mdpkit"), False),
    ("mdpkit --help", ("-c", CLI, "--help"), False),
    ("mdpkit solve stochastic (warm cache)", ("-c", CLI, "solve", "stochastic"), False),
    ("mdpkit solve stochastic (empty cache)", ("-c", CLI, "solve", "stochastic"), True),
    ("mdpkit pomdp lab (warm cache)", ("-c", CLI, "pomdp", "lab"), False),
    ("mdpkit pomdp lab (empty cache)", ("-c", CLI, "pomdp", "lab"), True),
)


def run_once(args: tuple[str, ...], env: dict[str, str], cwd: str) -> float:
    """Wall seconds of ``python *args`` in a child process; raises if it fails."""
    t = time.perf_counter()
    done = subprocess.run(
        [sys.executable, *args], env=env, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    elapsed = time.perf_counter() - t
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(args)} failed: {done.stderr.decode()[-2000:]}")
    return elapsed


def time_command(args: tuple[str, ...], cold: bool, runs: int, cwd: str) -> list[float]:
    """``runs`` timings of ``args``; each in a fresh numba cache if ``cold``."""
    env = dict(os.environ, MPLBACKEND="Agg")
    if not cold:
        run_once(args, env, cwd)  # fill the numba and file caches
    times = []
    for _ in range(runs):
        with tempfile.TemporaryDirectory(prefix="mdpkit-numba-") as cache:
            if cold:
                env["NUMBA_CACHE_DIR"] = cache
            times.append(run_once(args, env, cwd))
    return times


def time_lab(cwd: str) -> tuple[float, float]:
    """``mdpkit lab --quick`` twice in one fresh numba cache: ``(first, second)`` seconds."""
    with tempfile.TemporaryDirectory(prefix="mdpkit-numba-") as cache:
        env = dict(os.environ, MPLBACKEND="Agg", NUMBA_CACHE_DIR=cache)
        first = run_once(("-c", CLI, "lab", "--quick", "--out", "lab1"), env, cwd)
        second = run_once(("-c", CLI, "lab", "--quick", "--out", "lab2"), env, cwd)
    return first, second


#: A fresh interpreter that imports numba and loads the planning kernels from a warm cache.
LOAD_KERNELS = """
import time
from mdpkit import planning, worlds
from mdpkit.planning import _backend
m = worlds.lab("stochastic")
t = time.perf_counter()
_backend.COMPILE_MIN_STATES = 0
for key in ("vi", "gs", "pi", "mpi"):
    planning.solve(m, key)
print(time.perf_counter() - t)
"""


def grid_world(size: int):  # type: ignore[no-untyped-def]
    """A noisy square grid world of about ``size`` states (as in benchmarks/planning.py)."""
    from mdpkit import worlds

    n = max(2, round(size**0.5))
    rows = ["." * n for _ in range(n)]
    rows[-1] = rows[-1][:-1] + "G"
    return worlds.grid(rows, gamma=0.99)


def threshold_table(sizes: list[int]) -> dict[str, dict[str, float]]:
    """Seconds of each planner on the numpy and the numba kernels, by size; prints a table."""
    from mdpkit import planning
    from mdpkit.planning import _backend

    env = dict(os.environ)
    run_once(("-c", LOAD_KERNELS), env, ".")  # compile into the cache once
    out = subprocess.run(
        [sys.executable, "-c", LOAD_KERNELS], env=env, capture_output=True, text=True, check=True
    )
    load = float(out.stdout.strip().splitlines()[-1])
    print(f"loading numba and the planning kernels from a warm cache: {load:.3f} s")
    table: dict[str, dict[str, float]] = {"load": {"seconds": load}}
    print(f"{'states':>7} {'method':>6} {'numpy s':>9} {'numba s':>9}")
    for size in sizes:
        m = grid_world(size)
        for key in ("vi", "gs", "pi", "mpi"):
            seconds = {}
            for name, threshold in (("numba", 0), ("numpy", 10**12)):
                _backend.COMPILE_MIN_STATES = threshold
                planning.solve(m, key, tol=1e-8, max_iter=10**6)  # warm
                t = time.perf_counter()
                planning.solve(m, key, tol=1e-8, max_iter=10**6)
                seconds[name] = time.perf_counter() - t
            table[f"{m.n_states} {key}"] = seconds
            print(f"{m.n_states:7d} {key:>6} {seconds['numpy']:9.4f} {seconds['numba']:9.4f}")
    return table


def main(argv: list[str] | None = None) -> int:
    """Time every command of :data:`COMMANDS` (and the quick lab with ``--lab``); print a table."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=5, help="timed runs of a warm command")
    parser.add_argument("--cold-runs", type=int, default=3, help="timed runs with an empty cache")
    parser.add_argument("--lab", action="store_true", help="also mdpkit lab --quick, twice")
    parser.add_argument(
        "--threshold",
        default="",
        help="comma-separated sizes: time the numpy kernels against numba's at each "
        "(and no command unless --only names some)",
    )
    parser.add_argument("--only", default="", help="run only commands whose label contains this")
    parser.add_argument("--out", default="", help="write the figures as JSON to this file")
    opts = parser.parse_args(argv)
    import mdpkit

    load_before = os.getloadavg()
    cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    print(f"mdpkit {mdpkit.__version__} from {os.path.dirname(mdpkit.__file__)}")
    print(f"python {platform.python_version()} on {platform.machine()}, CPUs allowed {cpus}")
    print(f"load average before: {load_before[0]:.2f} {load_before[1]:.2f} {load_before[2]:.2f}")
    results: dict[str, dict[str, float | list[float]]] = {}
    if opts.threshold:
        sizes = [int(x) for x in opts.threshold.split(",")]
        results.update(threshold_table(sizes))  # type: ignore[arg-type]
    with tempfile.TemporaryDirectory(prefix="mdpkit-startup-") as cwd:
        print(f"{'command':<40} {'best s':>8} {'median s':>9}  runs")
        for label, args, cold in COMMANDS:
            if opts.only not in label or (opts.threshold and not opts.only):
                continue
            times = time_command(args, cold, opts.cold_runs if cold else opts.runs, cwd)
            best, median = min(times), statistics.median(times)
            results[label] = {"best": best, "median": median, "times": times}
            print(f"{label:<40} {best:8.3f} {median:9.3f}  {len(times)}", flush=True)
        if opts.lab:
            first, second = time_lab(cwd)
            results["mdpkit lab --quick"] = {"first": first, "second": second}
            print(
                f"mdpkit lab --quick: first run {first:.2f} s, second {second:.2f} s "
                f"(ratio {first / second:.2f})"
            )
    load_after = os.getloadavg()
    print(f"load average after: {load_after[0]:.2f} {load_after[1]:.2f} {load_after[2]:.2f}")
    if opts.out:
        with open(opts.out, "w") as fh:
            json.dump(
                {
                    "results": results,
                    "load_before": load_before,
                    "load_after": load_after,
                    "cpus": cpus,
                    "python": platform.python_version(),
                },
                fh,
                indent=1,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
