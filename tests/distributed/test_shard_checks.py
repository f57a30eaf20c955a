"""Hostile shard folders over MPI: every rank raises the loader's own error, nothing crashes.

The folders are those of ``tests/io/shard_cases.py`` (the single-process loaders are tested on
them in ``tests/io/test_shard.py``); here two ranks read each of them in one ``mpiexec``, and
the command line runs once on the issue's heap-corrupting shard.
"""

from __future__ import annotations

import importlib.util
import json
import re
import sys
from pathlib import Path

import pytest

CASES_SCRIPT = Path(__file__).parents[1] / "io" / "shard_cases.py"
MDPKIT = [sys.executable, "-m", "mdpkit.cli"]


def _cases():  # type: ignore[no-untyped-def]
    spec = importlib.util.spec_from_file_location("shard_cases", CASES_SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


CASES = _cases().CASES


@pytest.fixture(scope="module")
def folders(tmp_path_factory):  # type: ignore[no-untyped-def]
    """One hostile folder per case."""
    out = tmp_path_factory.mktemp("hostile_mpi")
    _cases().build(out)
    return out


@pytest.fixture(scope="module")
def two_ranks(mpirun, folders):  # type: ignore[no-untyped-def]
    """``from_shards`` on every folder on 2 ranks (one mpiexec); each rank's results."""
    done = mpirun(2, sys.executable, str(CASES_SCRIPT), "read", str(folders))
    assert done.returncode == 0, f"status {done.returncode}: {done.stderr[-3000:]}"
    return [json.loads((folders / f"results-{k}.json").read_text()) for k in (0, 1)]


@pytest.mark.parametrize("name", sorted(CASES))
def test_every_rank_raises_the_loaders_error(two_ranks, name):  # type: ignore[no-untyped-def]
    """The same MDPKitError on both ranks, matching the single-process loader's message."""
    first, second = (ranks[name]["from_shards"] for ranks in two_ranks)
    assert first is not None and first == second
    assert re.search(CASES[name][1], first[1]), first[1]


@pytest.mark.parametrize("name", ["indptr_past_end", "gamma_negative"])
def test_the_command_line_on_two_ranks(mpirun, folders, name):  # type: ignore[no-untyped-def]
    """``mpiexec -n 2 mdpkit solve F --distributed``: one error line, status 2, no crash."""
    done = mpirun(2, *MDPKIT, "solve", str(folders / name), "--distributed", "--json")
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert done.returncode == 2, done.stderr[-3000:]
    assert len(lines) == 1 and lines[0].startswith("mdpkit solve: error: "), done.stderr
    assert re.search(CASES[name][1], lines[0]) and done.stdout == ""
