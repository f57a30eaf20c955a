"""Build and solve a 20-goal task on a 50 x 50 noisy grid (50,000 states).

Prints the build time of :func:`mdpkit.worlds.sequential`, the value-iteration solve time
and their ratio; exits with status 1 if the build takes longer than the solve.

    python benchmarks/bench_sequential.py [--goals 20] [--size 50] [--seed 0] [--repeats 3]
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from mdpkit import value_iteration, worlds


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--goals", type=int, default=20, help="task length k (default 20)")
    parser.add_argument("--size", type=int, default=50, help="grid side (default 50)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the goals (default 0)")
    parser.add_argument("--repeats", type=int, default=3, help="builds to time (best kept)")
    args = parser.parse_args(argv)

    n = args.size
    base = worlds.grid(["." * n] * (n - 1) + ["." * (n - 1) + "G"])
    goals = np.random.default_rng(args.seed).integers(0, base.n_states, size=args.goals).tolist()

    builds = []
    for _ in range(max(args.repeats, 1)):
        start = time.perf_counter()
        task = worlds.sequential(base, goals)
        builds.append(time.perf_counter() - start)
    build = min(builds)
    sol = value_iteration(task)

    print(f"base world: {n} x {n} noisy grid, {base.n_states} states, nnz(P) = {base.nnz}")
    print(f"task: {args.goals} goals, {task.n_states} states, nnz(P) = {task.nnz}")
    print(f"build: {build:.4f} s (best of {len(builds)})")
    print(
        f"solve: {sol.seconds:.4f} s, value iteration, {sol.iterations} iterations, "
        f"{sol.seconds_per_iteration * 1e3:.3f} ms per sweep"
    )
    print(f"build / solve = {build / sol.seconds:.4f}")
    return 0 if build < sol.seconds else 1


if __name__ == "__main__":
    sys.exit(main())
