"""POMDPX reader at scale: seconds and peak memory of ``read_pomdpx``, one process per file.

Issue 23 asks for APPL's ``RockSample_11_11.pomdpx`` (393 KB; 249,856 flat states, 16
actions, a 2^11 rock belief per robot cell) in at most 10 s and 1 GB. Each file is read in
a fresh interpreter, so ``peak_MB`` (``ru_maxrss``) is that read's whole process, imports
included (about 140 MB); ``cpu_seconds`` is the read's processor time (what a quiet
machine's wall time would be); ``read_peak_MB`` is the resident set's high-water mark during the
read less the resident set before it (Linux). The load average is printed beside the
figures: on a shared machine they scale with it.

    python benchmarks/bench_pomdpx.py [FILE.pomdpx ...]

Without arguments it reads the files of ``shared/data/pomdpx/`` (beside the repository or
its work-tree folder). ``RockSample_11_11.pomdpx`` is in the SARSOP repository's
``examples/POMDPX/``; pass its path. Read as written, that file differs from RockSample[11, 11]
on its own stated layout in one more way than its 7 x 8 sibling (exit state, walls, sampling
nothing): its ``ac10`` observation entries put the ``-`` on ``rock1_1`` with rock 1's
distances, so ``Check10`` senses rock 1 and rock 10 can never be checked.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

CODE = """
import json, os, resource, time
import mdpkit
def vm(key):
    try:
        for line in open('/proc/self/status'):
            if line.startswith(key):
                return int(line.split()[1]) / 1024
    except OSError:
        return None
before = vm('VmRSS')
try:
    with open('/proc/self/clear_refs', 'w') as f:
        f.write('5')
except OSError:
    before = None
t, c = time.perf_counter(), time.process_time()
m = mdpkit.io.read_pomdpx(PATH)
seconds, cpu = time.perf_counter() - t, time.process_time() - c
hwm = vm('VmHWM')
P = m.mdp.P
nbytes = P.data.nbytes + P.indices.nbytes + P.indptr.nbytes + m.mdp.r.nbytes + m.O.nbytes
result = {'seconds': seconds, 'cpu_seconds': cpu, 'states': m.n_states, 'actions': m.n_actions,
          'observations': m.n_observations, 'nnz': int(P.nnz),
          'observed_values': 0 if m.factor is None else m.factor.n_x,
          'model_MB': nbytes / 2**20,
          'peak_MB': resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}
if before is not None and hwm is not None:
    result['read_peak_MB'] = hwm - before
print(json.dumps(result))
"""


def main() -> int:
    paths = [Path(p) for p in sys.argv[1:]]
    if not paths:
        repo = Path(__file__).resolve().parents[1]
        for shared in (repo.parent / "shared", repo.parent.parent / "shared"):
            if (shared / "data" / "pomdpx").is_dir():
                paths = sorted((shared / "data" / "pomdpx").glob("*.pomdpx"))
                break
    if not paths:
        print("no POMDPX files given or found", file=sys.stderr)
        return 1
    print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    for path in paths:
        code = textwrap.dedent(CODE).replace("PATH", repr(str(path)))
        proc = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, check=True
        )
        result = json.loads(proc.stdout.strip().splitlines()[-1])
        size = path.stat().st_size / 1024
        fields = ", ".join(
            f"{k} {v:.2f}" if isinstance(v, float) else f"{k} {v}" for k, v in result.items()
        )
        print(f"{path.name} ({size:.0f} KB): {fields}", flush=True)
    print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
