"""The quick lab run, done once per test session and shared by the lab tests."""

from __future__ import annotations

import contextlib
import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from mdpkit.cli import main


@dataclass(frozen=True)
class QuickRun:
    """The report folder of ``mdpkit lab --quick``, its stdout and its ``results.json``."""

    out: Path
    stdout: str
    status: int
    results: dict[str, Any]


@pytest.fixture(scope="session")
def quick_run(tmp_path_factory) -> QuickRun:
    out = tmp_path_factory.mktemp("lab") / "nested" / "report"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        status = main(["lab", "--out", str(out), "--quick", "--seed", "0"])
    results = json.loads((out / "results.json").read_text(encoding="utf-8"))
    return QuickRun(out=out, stdout=buf.getvalue(), status=status, results=results)
