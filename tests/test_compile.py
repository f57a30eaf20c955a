"""Compilation is never timed as work (src/mdpkit/_compile.py, issue 26 item 3)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

from mdpkit import _compile


def test_compiling_after_the_start_is_left_out(monkeypatch):
    monkeypatch.setattr(_compile, "_spans", [])
    start = time.perf_counter()
    _compile.record(start - 10.0, 3.0)  # before the start: not this run's
    assert _compile.compile_seconds_since(start) == 0.0
    _compile.record(start + 1e-9, 2.0)
    assert _compile.compile_seconds_since(start) == 2.0
    assert _compile.work_seconds(start) == 0.0  # 2 s of compiling within a shorter run
    assert _compile.work_seconds(time.perf_counter()) < 1.0


def test_first_compiled_solve_reports_its_work_not_its_compilation(tmp_path):
    """A fresh numba cache: the kernel compiles inside the solve, and seconds leaves it out."""
    script = """
import json, time
from mdpkit import planning, worlds, _compile
from mdpkit.planning import _backend
_backend.COMPILE_MIN_STATES = 0
m = worlds.lab("stochastic")
t = time.perf_counter()
sol = planning.finite_horizon(m, 3)
wall = time.perf_counter() - t
print(json.dumps([wall, sol.seconds, _compile.compile_seconds_since(t)]))
"""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    out = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, env=env, check=True
    )
    wall, seconds, compiling = json.loads(out.stdout.strip().splitlines()[-1])
    assert compiling > 0.0
    assert seconds <= wall - compiling + 1e-6
    assert seconds < 0.5 * wall
