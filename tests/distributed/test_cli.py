"""``mpiexec -n N mdpkit solve MODEL --distributed`` as a user runs it."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

import mdpkit
from mdpkit.cli import main
from mdpkit.io import save_sharded

from .conftest import _load_worker

MDPKIT = [sys.executable, "-m", "mdpkit.cli"]


def grid_description(folder: Path) -> Path:
    """Write the worker's grid map as a grid description file."""
    layout = _load_worker().LAYOUT
    path = folder / "grid.json"
    path.write_text(json.dumps({"layout": list(layout), "gamma": 0.97, "slip": 0.2}))
    return path


def one_line(stderr: str) -> list[str]:
    """Return the error lines ``mdpkit solve`` printed."""
    return [line for line in stderr.splitlines() if line.startswith("mdpkit solve: error:")]


def test_grid_description_json_on_three_ranks(mpirun, tmp_path):  # type: ignore[no-untyped-def]
    """A grid description on 3 ranks prints one JSON object equal to value_iteration."""
    path = grid_description(tmp_path)
    done = mpirun(3, *MDPKIT, "solve", str(path), "--distributed", "--method", "vi", "--json")
    assert done.returncode == 0, done.stderr[-3000:]
    lines = done.stdout.strip().splitlines()
    assert len(lines) == 1  # rank 0 alone prints
    got = json.loads(lines[0])
    ref = mdpkit.value_iteration(mdpkit.worlds.grid(_load_worker().LAYOUT, gamma=0.97))
    np.testing.assert_allclose(got["V"], ref.V, rtol=0, atol=1e-10)
    assert got["policy"] == ref.policy.tolist()
    assert got["n_ranks"] == 3 and got["exchange"] == "halo" and got["converged"]
    assert got["iterations"] == ref.iterations and got["error_bound"] <= 1e-8


def test_shard_folder_with_out_dir(mpirun, tmp_path):  # type: ignore[no-untyped-def]
    """A shard folder on 2 ranks, ``--method mpi --out``: one summary, the single-process MPI."""
    m = _load_worker().models()["random"]
    save_sharded(m, tmp_path / "model", 5)
    done = mpirun(
        2,
        *MDPKIT,
        "solve",
        str(tmp_path / "model"),
        "--distributed",
        "--method",
        "mpi",
        "--max-iter",
        "500",
        "--out",
        str(tmp_path / "sol"),
        "--tol",
        "1e-10",
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.count("Running modified policy iteration... Done.") == 1
    assert "Error bound: max |V - V*| <=" in done.stdout
    sol = mdpkit.distributed.read_solution(tmp_path / "sol")
    ref = mdpkit.planning.modified_policy_iteration(m, evaluation="jacobi", tol=1e-10)
    assert (sol.iterations, sol.sweeps) == (ref.iterations, ref.sweeps)
    np.testing.assert_allclose(sol.V, ref.V, rtol=0, atol=1e-10)
    np.testing.assert_array_equal(sol.policy, ref.policy)


def test_incomplete_and_foreign_folders_are_refused(mpirun, tmp_path):  # type: ignore[no-untyped-def]
    """Refused before any solve: one error line, exit 2, nothing written."""
    worker = _load_worker()
    save_sharded(worker.models()["random"], tmp_path / "model", 3)
    (tmp_path / "model" / "shard-00002.npz").unlink()
    done = mpirun(
        2,
        *MDPKIT,
        "solve",
        str(tmp_path / "model"),
        "--distributed",
        "--out",
        str(tmp_path / "sol"),
    )
    assert done.returncode == 2
    lines = one_line(done.stderr)
    assert (
        len(lines) == 1 and "shard-00002.npz: missing shard 2 of 3 (incomplete folder)" in lines[0]
    )
    assert not (tmp_path / "sol" / "solution.json").exists()


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--method", "pi"], "--method pi is not available with --distributed; use vi or mpi"),
        (["--tol", "0"], "--tol must be a finite number > 0, got 0.0"),
        (["--goals", "1,2"], "--goals and --plot are not available with --distributed"),
    ],
)
def test_bad_options_single_rank(tmp_path, capsys, argv, message):  # type: ignore[no-untyped-def]
    """Options the distributed solve refuses give one error line and status 2."""
    pytest.importorskip("mpi4py", reason="mpi4py is not installed")
    path = grid_description(tmp_path)
    assert main(["solve", str(path), "--distributed", *argv]) == 2
    assert capsys.readouterr().err.strip() == f"mdpkit solve: error: {message}"


def test_out_needs_distributed(capsys):  # type: ignore[no-untyped-def]
    """``--out`` alone is refused."""
    assert main(["solve", "stochastic", "--out", "x"]) == 2
    assert "--out DIR needs --distributed" in capsys.readouterr().err


def test_not_a_model(tmp_path, capsys):  # type: ignore[no-untyped-def]
    """A MODEL that is neither a folder nor a .json file is refused."""
    pytest.importorskip("mpi4py", reason="mpi4py is not installed")
    assert main(["solve", str(tmp_path / "x.npz"), "--distributed"]) == 2
    assert "--distributed needs a shard folder" in capsys.readouterr().err
