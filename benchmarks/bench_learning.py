"""Q-learning throughput: mdpkit.q_learning against pymdptoolbox's QLearning, side by side.

Both learn on the lab's ``stochastic`` world in the same process, one core each (mdpkit's
kernel is serial numba; the first, tiny call only compiles or loads it and is not timed).
Prints updates per second of each and their ratio; exits 1 if mdpkit falls below
5 million updates/s or below 50 times pymdptoolbox.

    python benchmarks/bench_learning.py [--steps N] [--toolbox-iter N] [--repeats R]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

import mdpkit  # noqa: E402
from mdpkit import worlds  # noqa: E402

MIN_RATE = 5e6
MIN_RATIO = 50.0


def bench_mdpkit(mdp: mdpkit.MDP, steps: int, repeats: int) -> tuple[float, float]:
    """Best-of-``repeats`` updates/s of ``q_learning`` and the final max |Q - Q*|."""
    exact = mdpkit.policy_iteration(mdp).Q
    mdpkit.q_learning(mdp, n_steps=1000, rng=0)
    best, err = 0.0, float("nan")
    for k in range(repeats):
        start = time.perf_counter()
        est = mdpkit.q_learning(mdp, n_steps=steps, rng=k, checkpoints=1)
        rate = steps / (time.perf_counter() - start)
        if rate > best:
            best, err = rate, float(np.max(np.abs(est.Q - exact)))
    return best, err


def bench_toolbox(mdp: mdpkit.MDP, n_iter: int, repeats: int) -> tuple[float, float]:
    """Best-of-``repeats`` updates/s of ``mdptoolbox.mdp.QLearning`` and its max |Q - Q*|."""
    import mdptoolbox.mdp

    exact = mdpkit.policy_iteration(mdp).Q
    P = np.ascontiguousarray(mdp.dense_P().transpose(1, 0, 2))  # (A, S, S)
    R = np.array(mdp.r)  # (S, A)
    best, err = 0.0, float("nan")
    for k in range(repeats):
        np.random.seed(k)  # noqa: NPY002 - pymdptoolbox draws from numpy's global generator
        ql = mdptoolbox.mdp.QLearning(P, R, mdp.gamma, n_iter=n_iter)
        start = time.perf_counter()
        ql.run()
        rate = n_iter / (time.perf_counter() - start)
        if rate > best:
            best, err = rate, float(np.max(np.abs(np.asarray(ql.Q) - exact)))
    return best, err


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000_000, help="mdpkit samples per run")
    parser.add_argument(
        "--toolbox-iter",
        type=int,
        default=100_000,
        help="pymdptoolbox n_iter per run (its minimum is 10000)",
    )
    parser.add_argument("--repeats", type=int, default=3, help="runs of each; best is kept")
    args = parser.parse_args(argv)
    mdp = worlds.lab("stochastic")
    ours, our_err = bench_mdpkit(mdp, args.steps, args.repeats)
    theirs, their_err = bench_toolbox(mdp, args.toolbox_iter, args.repeats)
    ratio = ours / theirs
    print(
        f"Q-learning on 'stochastic' ({mdp.n_states} states, {mdp.n_actions} actions), "
        f"best of {args.repeats}"
    )
    print(
        f"  mdpkit.q_learning        {ours:14,.0f} updates/s  ({args.steps:,} updates, "
        f"max |Q - Q*| = {our_err:.3g})"
    )
    print(
        f"  mdptoolbox QLearning     {theirs:14,.0f} updates/s  ({args.toolbox_iter:,} updates, "
        f"max |Q - Q*| = {their_err:.3g})"
    )
    print(f"  ratio                    {ratio:14,.1f} x")
    ok = ours >= MIN_RATE and ratio >= MIN_RATIO
    print(
        f"  target: >= {MIN_RATE:,.0f} updates/s and >= {MIN_RATIO:g} x: "
        f"{'met' if ok else 'NOT met'}"
    )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
