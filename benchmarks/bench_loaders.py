"""Cassandra reader and grid builder at scale: seconds and peak memory, one process per case.

Cases (issue 10, items 4 and 9):

- ``wildcards``: a 3.6 KB ``.MDP`` file with 2,000,000 actions, ``T: * identity`` and 200
  wildcard reward lines ``R: * : s : * v``;
- ``big``: a ~160 MB ``.MDP`` file written by ``write_mdp`` for a 505 x 505 grid world
  (255,025 states, 5.3 million transition entries), read back;
- ``huge-declaration``: a 100-byte file declaring 4,000,000 states and a matrix form (must fail
  at once, without allocating);
- ``grid``: ``worlds.grid`` on a 1000 x 1000 map, and the refusal of a 3000 x 3000 map;
- ``pomdp-big``: a ~110 MB ``.POMDP`` file written by ``write_pomdp`` for a random POMDP
  with S = 40,000, A = 4, Z = 8 (12 successors per pair, a dense random ``O``; issue 25
  item 9 asks for a read peak of at most 3 times the model), read back.

Each case runs in its own interpreter, so the peak resident set size (``ru_maxrss``,
``peak_MB``) is the case's own; the model's size is printed next to it. The read cases also
print seconds per MB of file and the read's own peak (``read_peak_MB``: the resident set's
high-water mark during the read less the resident set before it) as a multiple of the model
(``read_peak_x_model``; issue 10 item 4 asks for at most 4). Generated files go to a
temporary folder.

    python benchmarks/bench_loaders.py [--cases wildcards,big,huge-declaration,grid,pomdp-big]
                                       [--grid N]

About a minute on a quiet 2-core machine, most of it writing and reading the 160 MB file.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

CASES = ("wildcards", "big", "huge-declaration", "grid", "pomdp-big")


FOOTER = """
import json, resource
result["peak_MB"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps(result))
"""


def run(code: str) -> dict[str, float]:
    """Run ``code`` (which sets ``result``) in a fresh interpreter; add its own peak RSS."""
    proc = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code) + FOOTER],
        capture_output=True,
        text=True,
        check=True,
    )
    out: dict[str, float] = json.loads(proc.stdout.strip().splitlines()[-1])
    return out


def read_case(path: Path, reader: str = "read_mdp") -> str:
    """Code that reads ``path`` and records seconds, s/MB, the model's bytes and the read's peak.

    The read's own peak is the high-water mark of the resident set during the read (Linux:
    reset through ``/proc/self/clear_refs`` first) minus the resident set before it, so the
    interpreter and its imports (the reader's modules, scipy and numpy included, are imported
    before) are not counted; ``peak_MB`` stays the whole process's. Sizes in MiB.
    """
    return (
        "import os, time, mdpkit\n"
        "import mdpkit.io.cassandra, mdpkit.model  # the reader's imports are not the read\n"
        "def vm(key):\n"
        "    try:\n"
        "        for line in open('/proc/self/status'):\n"
        "            if line.startswith(key):\n"
        "                return int(line.split()[1]) / 1024\n"
        "    except OSError:\n"
        "        return None\n"
        "before = vm('VmRSS')\n"
        "try:\n"
        "    with open('/proc/self/clear_refs', 'w') as f:\n"
        "        f.write('5')\n"
        "except OSError:\n"
        "    before = None\n"
        "t = time.perf_counter()\n"
        f"m = mdpkit.io.{reader}({str(path)!r})\n"
        "seconds = time.perf_counter() - t\n"
        "hwm = vm('VmHWM')\n"
        "O = getattr(m, 'O', None)\n"
        "nbytes = 0 if O is None else O.nbytes + m.start.nbytes\n"
        "m = getattr(m, 'mdp', m)\n"
        "nbytes += m.P.data.nbytes + m.P.indices.nbytes + m.P.indptr.nbytes + m.r.nbytes\n"
        f"file_MB = os.path.getsize({str(path)!r}) / 2**20\n"
        "result = {'seconds': seconds, 's_per_MB': seconds / file_MB, 'file_MB': file_MB,\n"
        "          'model_MB': nbytes / 2**20}\n"
        "if before is not None and hwm is not None:\n"
        "    result['read_peak_MB'] = hwm - before\n"
        "    result['read_peak_x_model'] = (hwm - before) / (nbytes / 2**20)\n"
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", default=",".join(CASES))
    parser.add_argument("--grid", type=int, default=505, help="side of the big file's grid")
    args = parser.parse_args()
    cases = [c for c in args.cases.split(",") if c]
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        for case in cases:
            if case == "wildcards":
                lines = ["discount: 0.9", "values: reward", "states: 4", "actions: 2000000"]
                lines += ["T: * identity"]
                lines += [f"R: * : {k % 4} : * {k * 0.5 + 1}" for k in range(200)]
                path = d / "wild.MDP"
                path.write_text("\n".join(lines) + "\n")
                code = read_case(path)
            elif case == "big":
                path = d / "big.MDP"
                n = args.grid
                subprocess.run(
                    [
                        sys.executable,
                        "-c",
                        "import sys, mdpkit\n"
                        f"m = mdpkit.worlds.grid(['.' * {n}] * {n - 1} + ['.' * {n - 1} + 'G'])\n"
                        f"mdpkit.io.write_mdp(m, {str(path)!r})",
                    ],
                    check=True,
                )
                code = read_case(path)
                print(f"big: file {path.stat().st_size / 2**20:.0f} MiB")
            elif case == "pomdp-big":
                path = d / "big.POMDP"
                subprocess.run(
                    [
                        sys.executable,
                        "-c",
                        "import numpy as np, mdpkit\n"
                        "from mdpkit.testing import random_mdp\n"
                        "rng = np.random.default_rng(0)\n"
                        "m = random_mdp(40_000, 4, 12, rng)\n"
                        "O = rng.random((40_000, 4, 8))\n"
                        "O /= O.sum(axis=2, keepdims=True)\n"
                        f"mdpkit.io.write_pomdp(mdpkit.POMDP(m, O), {str(path)!r})",
                    ],
                    check=True,
                )
                code = read_case(path, "read_pomdp")
                print(f"pomdp-big: file {path.stat().st_size / 2**20:.0f} MiB")
            elif case == "huge-declaration":
                path = d / "huge.MDP"
                path.write_text(
                    "discount: 0.9\nvalues: reward\nstates: 4000000\nactions: 1\nT: 0\n0.5 0.5\n"
                )
                code = (
                    "import time, mdpkit\n"
                    "t = time.perf_counter()\n"
                    "try:\n"
                    f"    mdpkit.io.read_mdp({str(path)!r})\n"
                    "except mdpkit.MDPKitError as exc:\n"
                    "    msg = str(exc)\n"
                    "result = {'seconds': time.perf_counter() - t, 'error': msg[-70:]}\n"
                )
            elif case == "grid":
                code = """
                    import json, time, mdpkit
                    t = time.perf_counter()
                    m = mdpkit.worlds.grid(['.' * 1000] * 1000)
                    built = time.perf_counter() - t
                    t = time.perf_counter()
                    try:
                        mdpkit.worlds.grid(['.' * 3000] * 3000)
                    except mdpkit.MDPKitError:
                        pass
                    nbytes = m.P.data.nbytes + m.P.indices.nbytes + m.P.indptr.nbytes
                    result = {"seconds": built, "refuse_3000_seconds":
                              time.perf_counter() - t, "model_MB": nbytes / 2**20}
                """
            else:
                parser.error(f"unknown case {case!r}; valid: {', '.join(CASES)}")
            result = run(code)
            print(
                case
                + ": "
                + ", ".join(
                    f"{k} {v:.2f}" if isinstance(v, float) else f"{k} {v}"
                    for k, v in result.items()
                ),
                flush=True,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
