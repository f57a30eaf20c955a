"""The report is all-or-nothing: built beside ``--out``, swapped in whole, cleaned on signals."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mdpkit.cli import main
from mdpkit.errors import ValidationError
from mdpkit.lab import run_lab, runner

SCRIPT = "import sys; from mdpkit.cli import main; sys.exit(main())"


def snapshot(folder: Path) -> dict[str, str]:
    """Every file of ``folder`` (names relative to it) with the SHA-256 of its bytes."""
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def is_complete_report(folder: Path, seed: int) -> bool:
    """``folder`` holds one whole report of ``seed``: the three files and exactly its figures."""
    try:
        results = json.loads((folder / "results.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    figures = {f for s in results["sections"].values() for f in s["figures"]}
    files = {p.name for p in folder.iterdir()}
    return results["seed"] == seed and files == figures | set(runner.REPORT_FILES)


def leftovers(parent: Path, keep: str) -> list[str]:
    return sorted(p.name for p in parent.iterdir() if p.name != keep)


def test_interrupted_reports_leave_the_old_report_or_the_new_one(quick_run, tmp_path):
    """SIGINT and SIGTERM at random moments of real ``mdpkit lab --quick`` runs."""
    out = tmp_path / "R"
    shutil.copytree(quick_run.out, out)
    before = snapshot(out)
    assert is_complete_report(out, seed=0)
    rng = np.random.default_rng(20261215)
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    seen_new = False
    for trial, sig in enumerate((signal.SIGINT, signal.SIGTERM, signal.SIGTERM, signal.SIGINT)):
        cmd = [
            sys.executable,
            "-c",
            SCRIPT,
            "lab",
            "--quick",
            "--seed",
            str(trial + 1),
            "--out",
            str(out),
        ]
        proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        deadline = time.monotonic() + 60
        while not leftovers(tmp_path, "R") and proc.poll() is None:
            assert time.monotonic() < deadline, "the run never started building"
            time.sleep(0.02)
        time.sleep(float(rng.uniform(0.0, 8.0)))
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=120)
        finished = proc.returncode == 0
        if sig == signal.SIGINT:
            assert proc.returncode in (0, 130), err
        else:
            assert proc.returncode in (0, -signal.SIGTERM), err
        assert b"Traceback" not in err
        assert leftovers(tmp_path, "R") == []
        if finished or snapshot(out) != before:
            assert is_complete_report(out, seed=trial + 1)
            seen_new = True
            before = snapshot(out)
        else:
            assert snapshot(out) == before
    assert seen_new or before == snapshot(out)


def test_a_failure_late_in_the_run_changes_nothing(tmp_path, monkeypatch):
    out = tmp_path / "R"
    run_lab(out, quick=True, only=["1.1"])
    before = snapshot(out)

    def broken(report):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(runner, "_write", broken)
    with pytest.raises(OSError, match="No space left"):
        run_lab(out, quick=True, only=["2.1"])
    assert snapshot(out) == before
    assert leftovers(tmp_path, "R") == []


def test_a_second_run_replaces_the_whole_report(tmp_path):
    out = tmp_path / "R"
    run_lab(out, quick=True, only=["1.1"])
    (out / "fig-stale.png").write_bytes(b"old")
    report = run_lab(out, quick=True, only=["2.1"])
    assert report.out_dir == out and report.index_html.is_file()
    assert sorted(p.name for p in out.iterdir()) == sorted(
        set(report.figures) | set(runner.REPORT_FILES)
    )
    assert leftovers(tmp_path, "R") == []


def test_empty_out_is_refused(capsys):
    assert main(["lab", "--out", "", "--quick", "--only", "1.1"]) == 2
    assert "--out must name a folder, got ''" in capsys.readouterr().err
    with pytest.raises(ValidationError, match="out_dir must name a folder"):
        run_lab("", quick=True, only=["1.1"])


def test_a_folder_that_is_not_a_report_is_not_replaced(tmp_path):
    (tmp_path / "thesis.tex").write_text("precious")
    with pytest.raises(ValidationError, match="holds no mdpkit report"):
        run_lab(tmp_path, quick=True, only=["1.1"])
    assert (tmp_path / "thesis.tex").read_text() == "precious"
    assert leftovers(tmp_path, "thesis.tex") == []


def test_an_empty_existing_folder_becomes_the_report(tmp_path):
    out = tmp_path / "R"
    out.mkdir()
    report = run_lab(out, quick=True, only=["1.1"])
    assert is_complete_report(out, seed=0) and report.out_dir == out


def test_a_second_run_on_the_same_folder_is_told_another_is_writing(tmp_path, capsys):
    out = tmp_path / "R"
    with runner._report_lock(out):
        assert (tmp_path / ".R.lock").read_text() == f"{runner._HOST} {os.getpid()}\n"
        with pytest.raises(ValidationError, match=r"another mdpkit lab run \(host .+, pid \d+\)"):
            run_lab(out, quick=True, only=["1.1"])
        assert main(["lab", "--quick", "--only", "1.1", "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"is writing {str(out)!r}" in err
    assert not out.exists()
    assert leftovers(tmp_path, "R") == []  # the lock file goes with the run that held it
    run_lab(out, quick=True, only=["1.1"])
    assert is_complete_report(out, seed=0)


def test_a_concurrent_process_holding_the_lock_is_refused(tmp_path):
    out = tmp_path / "R"
    code = (
        "import sys, time; from pathlib import Path; from mdpkit.lab import runner\n"
        f"with runner._report_lock(Path({str(out)!r})):\n"
        "    print('locked', flush=True); sys.stdin.readline()\n"
    )
    holder = subprocess.Popen(
        [sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    try:
        assert holder.stdout is not None and holder.stdout.readline() == "locked\n"
        with pytest.raises(ValidationError, match=f"pid {holder.pid}"):
            run_lab(out, quick=True, only=["1.1"])
        holder.kill()  # SIGKILL: the lock file stays, but its lock goes with the process
        holder.wait(timeout=60)
        assert (tmp_path / ".R.lock").exists()
        run_lab(out, quick=True, only=["1.1"])
    finally:
        if holder.poll() is None:
            holder.kill()
    assert is_complete_report(out, seed=0)
    assert leftovers(tmp_path, "R") == []


def test_leftovers_of_dead_runs_are_removed_and_live_ones_kept(tmp_path):
    out = tmp_path / "R"
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"],
        capture_output=True,
        text=True,
        check=True,
    )
    dead_pid = int(dead.stdout)
    host = runner._HOST
    stale = [
        tmp_path / f".R.{host}.{dead_pid}.abcd1234.building",
        tmp_path / f".R.{host}.{dead_pid}.abcd1234.old",
    ]
    for folder in stale:
        (folder / "R").mkdir(parents=True)
        (folder / "R" / "index.html").write_text("half")
    kept = [
        tmp_path / f".R.{host}.{os.getpid()}.abcd1234.building",  # a live process
        tmp_path / f".R.otherhost.{dead_pid}.abcd1234.building",  # not ours to judge
        tmp_path / f".R2.{host}.{dead_pid}.abcd1234.building",  # another report
    ]
    for folder in kept:
        folder.mkdir()
    run_lab(out, quick=True, only=["1.1"])
    assert is_complete_report(out, seed=0)
    assert leftovers(tmp_path, "R") == sorted(p.name for p in kept)


def test_temporary_files_of_dead_writers_are_removed_on_the_next_write(tmp_path):
    from mdpkit._util import _HOST, atomic_write_text

    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"],
        capture_output=True,
        text=True,
        check=True,
    )
    stale = tmp_path / f".x.json.{_HOST}.{int(dead.stdout)}.abcd1234.tmp"
    live = tmp_path / f".x.json.{_HOST}.{os.getpid()}.abcd1234.tmp"
    other = tmp_path / f".y.json.{_HOST}.{int(dead.stdout)}.abcd1234.tmp"
    for p in (stale, live, other):
        p.write_text("partial")
    atomic_write_text(tmp_path / "x.json", "{}")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["x.json", live.name, other.name])
