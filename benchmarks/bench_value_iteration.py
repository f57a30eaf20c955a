"""Value iteration on a random sparse MDP with 10^6 states, 5 actions, 5 successors per pair.

Times, in one run:
  * the unavoidable kernel: one pass of ``data * V[indices]`` summed per row over P's CSR
    arrays (scipy's compiled CSR mat-vec; the same in plain numpy for reference);
  * one mdpkit Bellman sweep (``row_max(q_values(mdp, V))``), median of several;
  * a pymdptoolbox-style sweep (one ``P_a.dot(V)`` per action) on the same model, and
    pymdptoolbox's own ``ValueIteration`` per-sweep time on a smaller model where installed;
  * with ``--full``: the whole ``mdpkit.value_iteration`` solve to 1e-8 in a fresh process,
    reporting that process's peak memory (max RSS: building the model plus solving).

Run: ``python benchmarks/bench_value_iteration.py [--states N] [--full]``.
"""

from __future__ import annotations

import argparse
import resource
import statistics
import subprocess
import sys
import time
import warnings

import numpy as np
import scipy.sparse as sp

import mdpkit
from mdpkit.planning import q_values, row_max
from mdpkit.testing import random_mdp


def median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def solve_only(args: argparse.Namespace) -> None:
    m = random_mdp(args.states, args.actions, args.successors, 0, gamma=0.95)
    sol = mdpkit.value_iteration(m)
    print(
        f"full solve: {sol.iterations} sweeps in {sol.seconds:.1f} s "
        f"({sol.seconds_per_iteration * 1e3:.1f} ms/sweep), residual {sol.residual:.2e}, "
        f"converged={sol.converged}; peak RSS of build + solve {peak_mb():.0f} MB "
        f"(target < 1536 MB)"
    )


def peer_rows(m, V, args) -> list[tuple[str, float]]:
    try:
        import mdptoolbox.mdp as mtb
    except ImportError:
        print("pymdptoolbox not installed: peer rows skipped")
        return []
    A = m.n_actions
    Pa = [m.transition(a) for a in range(A)]
    R = np.asarray(m.r)

    def peer_sweep() -> None:
        Q = np.empty((A, m.n_states))
        for a in range(A):
            Q[a] = R[:, a] + m.gamma * Pa[a].dot(V)
        Q.max(axis=0)

    rows = [("pymdptoolbox-style sweep (one P_a.dot(V) per action)", median_time(peer_sweep, 3))]
    small = random_mdp(2_000, A, args.successors, 2)
    Ps = [sp.csr_matrix(small.transition(a)) for a in range(A)]  # it calls .todense().A1
    peer = mtb.ValueIteration(Ps, np.asarray(small.r), 0.95, epsilon=1e-8, max_iter=200)
    t = time.perf_counter()
    peer.run()
    peer_per = (time.perf_counter() - t) / peer.iter
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # both stop at max_iter on purpose: per-sweep timing
        ours = mdpkit.value_iteration(small, max_iter=200, tol=1e-12)
    print(
        f"S=2,000: pymdptoolbox ValueIteration {peer_per * 1e6:.0f} us/sweep, "
        f"mdpkit value_iteration {ours.seconds_per_iteration * 1e6:.0f} us/sweep "
        f"(mdpkit {peer_per / ours.seconds_per_iteration:.2f}x faster)"
    )
    return rows


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--states", type=int, default=1_000_000)
    ap.add_argument("--actions", type=int, default=5)
    ap.add_argument("--successors", type=int, default=5)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--full", action="store_true", help="also run the whole solve to 1e-8")
    ap.add_argument("--solve-only", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.solve_only:
        solve_only(args)
        return

    t = time.perf_counter()
    m = random_mdp(args.states, args.actions, args.successors, 0, gamma=0.95)
    print(
        f"model: S={m.n_states:,} A={m.n_actions} nnz(P)={m.nnz:,} "
        f"built in {time.perf_counter() - t:.2f} s"
    )
    P = m.P
    V = np.random.default_rng(1).random(m.n_states)
    kernel = median_time(lambda: P @ V, args.repeats)
    data, indices, indptr = P.data, P.indices, P.indptr
    numpy_kernel = median_time(lambda: np.add.reduceat(data * V[indices], indptr[:-1]), 3)
    sweep = median_time(lambda: row_max(q_values(m, V)), args.repeats)
    rows = [
        ("kernel: CSR data*V[indices] row sums (scipy, compiled)", kernel),
        ("kernel: same in plain numpy (reduceat)", numpy_kernel),
        ("mdpkit Bellman sweep (Q = r + gamma P V, max over a)", sweep),
    ]
    rows += peer_rows(m, V, args)
    print(f"\n{'what':58s} {'seconds':>9s} {'x kernel':>9s}")
    for name, sec in rows:
        print(f"{name:58s} {sec:9.4f} {sec / kernel:9.2f}")
    ratio = sweep / kernel
    print(
        f"\nmdpkit sweep / kernel = {ratio:.2f} (target <= 2.00): {'OK' if ratio <= 2 else 'FAIL'}"
    )
    if args.full:
        del m, P, V, data, indices, indptr
        cmd = [
            sys.executable,
            __file__,
            "--solve-only",
            "--states",
            str(args.states),
            "--actions",
            str(args.actions),
            "--successors",
            str(args.successors),
        ]
        print(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout.strip())


if __name__ == "__main__":
    main()
