"""POMDP solver benchmark: the targets of issue 15, one model per command.

    python benchmarks/pomdp.py hallway            # max_seconds=60 (target LB >= 0.994, UB <= 1.206)
    python benchmarks/pomdp.py network            # 60 s (target gap <= 0.1 %)
    python benchmarks/pomdp.py tag                # 120 s (target LB >= -6.5, < 2 GB)
    python benchmarks/pomdp.py rocksample78       # 600 s (target gap <= 5 %, < 1 GB)
    python benchmarks/pomdp.py rocksample-11-11   # 300 s (LB >= 21.75, UB <= 26.5, < 2.5 GB)
    python benchmarks/pomdp.py tag --method flat  # the flat search on a model with a factor
    python benchmarks/pomdp.py rocksample44 rocksample55
    python benchmarks/pomdp.py small              # every small file: exact to 1e-8, time
    python benchmarks/pomdp.py all                # everything above, each in its own process

Each model runs in a fresh process so that its peak memory (``ru_maxrss``) is its own. For
each it prints the lower and upper bound at the start belief, the gap, the wall time, the
number of vectors and the peak memory, and the mean discounted return (with its standard
error) of the solver's rule simulated by the independent simulator below, which shares no
code with mdpkit's own (it samples from the CSR rows and filters beliefs with its own
dense arithmetic). ``--seconds S`` overrides the budget (e.g. for a quick check).
Wall time of ``all``: about 15 minutes.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np

DATA = Path(os.environ.get("MDPKIT_POMDP_DATA", "/work/shared/data/pomdp"))
SMALL = [
    "tiger.95",
    "tiger.aaai",
    "1d",
    "parr95.95",
    "paint.95",
    "stand-tiger.95",
    "cheese.95",
    "mini-hall2",
    "shuttle.95",
    "4x3.95",
]
#: model -> (budget in seconds, target description, check(lower, upper) -> bool)
TARGETS = {
    "hallway": (
        60,
        "LB >= 0.994 and UB <= 1.206 (SARSOP ~100 s)",
        lambda lo, up: lo >= 0.994 and up <= 1.206,
    ),
    "network": (60, "gap <= 0.1 %", lambda lo, up: up - lo <= 1e-3 * abs(up)),
    "tag": (120, "LB >= -6.5 (SARSOP's policy ~ -6.1)", lambda lo, up: lo >= -6.5),
    "rocksample44": (60, "gap <= 1 %", lambda lo, up: up - lo <= 1e-2 * abs(up)),
    "rocksample55": (120, "gap <= 5 %", lambda lo, up: up - lo <= 5e-2 * abs(up)),
    "rocksample78": (600, "gap <= 5 % of UB", lambda lo, up: up - lo <= 5e-2 * abs(up)),
    "rocksample-11-11": (
        300,
        "LB >= 21.75 and UB <= 26.5 (SARSOP [21.49, 27.59])",
        lambda lo, up: lo >= 21.75 and up <= 26.5,
    ),
}
MEMORY = {"tag": 2.0, "rocksample78": 1.0, "rocksample-11-11": 2.5}


def rock_size(name: str) -> tuple[int, int]:
    """``rocksample-11-11`` -> (11, 11); the short form ``rocksample78`` -> (7, 8)."""
    rest = name[len("rocksample") :].strip("-")
    if "-" in rest:
        n, k = rest.split("-")
        return int(n), int(k)
    return int(rest[0]), int(rest[1:])


def load(name: str):
    """The model of a benchmark name or a file stem of the shared data folder."""
    import mdpkit

    if name == "tag":
        return mdpkit.worlds.tag()
    if name.startswith("rocksample"):
        n, k = rock_size(name)
        return mdpkit.worlds.rocksample(n, k)
    return mdpkit.io.read_pomdp(DATA / f"{name}.POMDP")


def simulate(pomdp, sol, *, n_episodes: int, horizon: int, seed: int):
    """Mean and standard error of the discounted return of the greedy alpha-vector rule.

    Independent of mdpkit's simulator: states are drawn from the CSR rows of ``P`` by
    inverse CDF, observations from ``O``, and the belief is filtered with dense
    ``T_a^T b`` products written out here. With an observed factor the filter also keeps
    only the states of the observed ``x'`` and the vectors of that ``x`` score the belief.
    """
    alphas, actions = sol.alphas, sol.actions
    fac = sol.rule.factor
    xs = None if fac is None else np.asarray(fac.x)
    rng = np.random.default_rng(seed)
    P = pomdp.mdp.P
    S, A = pomdp.n_states, pomdp.n_actions
    r = np.asarray(pomdp.mdp.r)
    O = np.asarray(pomdp.O)
    Tt = [P[np.arange(S) * A + a].T.tocsr() for a in range(A)]
    g = pomdp.gamma
    returns = np.empty(n_episodes)
    b0 = np.asarray(pomdp.start)
    # absorbing states with reward 0 under every action end an episode early
    diag = np.array([[P[x * A + a, x] for a in range(A)] for x in range(S)])
    done = np.all(diag == 1.0, axis=1) & np.all(r == 0.0, axis=1)
    for e in range(n_episodes):
        x = int(rng.choice(S, p=b0))
        b = b0.copy()
        total, disc = 0.0, 1.0
        for _ in range(horizon):
            if done[x]:
                break
            idx = np.flatnonzero(b)
            if xs is None:
                a = int(actions[int(np.argmax(alphas[:, idx] @ b[idx]))])
            else:
                own = np.flatnonzero(sol.rule.observed == xs[idx[0]])
                scores = alphas[own][:, np.asarray(fac.y)[idx]] @ b[idx]
                a = int(actions[own[int(np.argmax(scores))]])
            total += disc * r[x, a]
            lo, hi = P.indptr[x * A + a], P.indptr[x * A + a + 1]
            cdf = np.cumsum(P.data[lo:hi])
            y = int(
                P.indices[lo + min(int(np.searchsorted(cdf, rng.random() * cdf[-1])), hi - lo - 1)]
            )
            zc = np.cumsum(O[y, a])
            z = min(int(np.searchsorted(zc, rng.random() * zc[-1])), O.shape[2] - 1)
            b = (Tt[a] @ b) * O[:, a, z]
            if xs is not None:
                b = b * (xs == xs[y])
            b /= b.sum()
            x = y
            disc *= g
        returns[e] = total
    return float(returns.mean()), float(returns.std(ddof=1) / np.sqrt(n_episodes))


def run_one(name: str, seconds: float | None, episodes: int, method: str = "auto") -> dict:
    """Solve one model on its budget, simulate its rule, and collect the figures."""
    import mdpkit

    pomdp = load(name)
    warnings.simplefilter("ignore")
    if name in TARGETS:
        budget = seconds if seconds is not None else TARGETS[name][0]
        t = time.perf_counter()
        sol = mdpkit.solve_pomdp(pomdp, rtol=0.0, atol=0.0, max_seconds=budget, method=method)
    else:
        budget = seconds if seconds is not None else 60.0
        t = time.perf_counter()
        sol = mdpkit.solve_pomdp(pomdp, rtol=1e-9, atol=1e-12, max_seconds=budget, method=method)
    wall = time.perf_counter() - t
    mean, se = simulate(pomdp, sol, n_episodes=episodes, horizon=200, seed=1)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # GB (Linux: kB)
    out = {
        "model": name,
        "method": sol.method,
        "S/A/Z": f"{pomdp.n_states}/{pomdp.n_actions}/{pomdp.n_observations}",
        "budget_s": budget,
        "lower": sol.value,
        "upper": sol.upper,
        "gap": sol.gap,
        "rel_gap": sol.relative_gap,
        "wall_s": wall,
        "vectors": int(sol.alphas.shape[0]),
        "points": int(sol.beliefs.shape[0]),
        "backups": sol.backups,
        "peak_GB": peak,
        "sim_mean": mean,
        "sim_se": se,
    }
    if name in TARGETS:
        goal, check = TARGETS[name][1], TARGETS[name][2]
        ok = check(sol.value, sol.upper) and peak <= MEMORY.get(name, np.inf)
        out["target"] = goal + (f", < {MEMORY[name]:g} GB" if name in MEMORY else "")
        out["met"] = bool(ok)
    else:
        out["target"] = "converged to rtol 1e-9"
        out["met"] = bool(sol.converged)
    return out


def line(d: dict) -> str:
    """One printed line of figures."""
    return (
        f"{d['model']:<15} {d['method']:<5} {d['S/A/Z']:>12} [{d['lower']:.6g}, {d['upper']:.6g}] "
        f"gap {100 * d['rel_gap']:.3g} %  {d['wall_s']:.1f} s  {d['vectors']} vectors  "
        f"{d['peak_GB']:.2f} GB  sim {d['sim_mean']:.3f} ± {d['sim_se']:.3f}  "
        f"{'MET' if d['met'] else 'missed'}: {d['target']}"
    )


def main() -> None:
    """Run the models named on the command line, each in its own process."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument(
        "models",
        nargs="+",
        help="hallway network tag rocksample44 rocksample55 rocksample78 small all, or a file stem",
    )
    ap.add_argument("--seconds", type=float, default=None, help="override the budget")
    ap.add_argument("--episodes", type=int, default=500, help="simulated episodes (default 500)")
    ap.add_argument("--json", action="store_true", help="one JSON object per model")
    ap.add_argument("--method", default="auto", help="solve_pomdp's method: auto, flat, momdp")
    ap.add_argument("--inline", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    names: list[str] = []
    for m in args.models:
        if m == "all":
            names += SMALL + list(TARGETS)
        elif m == "small":
            names += SMALL
        else:
            names.append(m)
    print(f"# uptime: {os.popen('uptime').read().strip()}", flush=True)
    for name in names:
        if args.inline:
            d = run_one(name, args.seconds, args.episodes, args.method)
            print(json.dumps(d) if args.json else line(d), flush=True)
            continue
        cmd = [sys.executable, __file__, name, "--inline", "--episodes", str(args.episodes)]
        cmd += ["--method", args.method]
        if args.seconds is not None:
            cmd += ["--seconds", str(args.seconds)]
        if args.json:
            cmd.append("--json")
        out = subprocess.run(cmd, capture_output=True, text=True, check=False)
        print(
            "\n".join(x for x in out.stdout.splitlines() if not x.startswith("# uptime")),
            flush=True,
        )
        if out.returncode:
            print(out.stderr, file=sys.stderr)


if __name__ == "__main__":
    main()
