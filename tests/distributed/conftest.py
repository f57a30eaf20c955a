"""Run ``mpiexec -n N`` in a subprocess; skip the MPI tests where mpi4py or mpiexec is missing."""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).parent
WORKER = HERE / "mpi_worker.py"


def _mpiexec() -> str | None:
    local = Path(sys.executable).parent / "mpiexec"
    return str(local) if local.exists() else shutil.which("mpiexec")


def _load_worker():  # type: ignore[no-untyped-def]
    spec = importlib.util.spec_from_file_location("mpi_worker", WORKER)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="session")
def worker():  # type: ignore[no-untyped-def]
    """Load the worker module (model builders shared with the MPI side)."""
    return _load_worker()


@pytest.fixture(scope="session")
def mpirun():  # type: ignore[no-untyped-def]
    """``mpirun(n, *args, timeout=...)``: run ``mpiexec -n n args`` and return the result."""
    if importlib.util.find_spec("mpi4py") is None:
        pytest.skip("mpi4py is not installed (pip install 'mdpkit[mpi]' runs these tests)")
    exe = _mpiexec()
    if exe is None:
        pytest.skip("no mpiexec on PATH (pip install mpich provides one)")
    env = dict(os.environ, NUMBA_NUM_THREADS="1", PYTHONWARNINGS="ignore")

    def run(n: int, *args: str, timeout: float = 240) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [exe, "-n", str(n), *args], capture_output=True, text=True, timeout=timeout, env=env
        )

    return run


def python_worker(case: str, out: Path) -> list[str]:
    """Build the command line running ``case`` of the worker into ``out``."""
    return [sys.executable, str(WORKER), case, str(out)]
