"""``mdpkit scaling`` (src/mdpkit/commands/scaling.py)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

import mdpkit._progress
from mdpkit.cli import main


def test_text_table(capsys):
    assert main(["scaling", "--max-goals", "3", "--repeats", "2"]) == 0
    out, err = capsys.readouterr()
    lines = out.splitlines()
    assert "'deterministic' (16 states per stage)" in lines[0]
    assert "value iteration, median of 2 random goal sequences" in lines[0]
    assert lines[1].split() == ["length", "states", "iterations", "solve", "s", "build", "s"]
    assert [line.split()[:2] for line in lines[2:]] == [["1", "16"], ["2", "32"], ["3", "48"]]
    assert err == ""


def test_json(capsys):
    argv = [
        "scaling",
        "--world",
        "stochastic",
        "--max-goals",
        "2",
        "--repeats",
        "3",
        "--seed",
        "4",
        "--method",
        "pi",
        "--json",
    ]
    assert main(argv) == 0
    data = json.loads(capsys.readouterr().out)
    assert (data["world"], data["method"], data["repeats"], data["seed"]) == (
        "stochastic",
        "policy_iteration",
        3,
        4,
    )
    assert data["base_states"] == 16 and data["plot"] is None
    rows = data["rows"]
    assert [r["length"] for r in rows] == [1, 2]
    assert [r["n_states"] for r in rows] == [16, 32]
    for r in rows:
        assert len(r["goals"]) == len(r["all_seconds"]) == len(r["all_iterations"]) == 3
        assert all(len(g) == r["length"] and all(0 <= x < 16 for x in g) for g in r["goals"])
        assert r["seconds"] == sorted(r["all_seconds"])[1]
        assert r["iterations"] == sorted(r["all_iterations"])[1]
    assert data["seconds"] == pytest.approx(sum(sum(r["all_seconds"]) for r in rows))
    again = main(argv)
    assert again == 0
    assert [r["goals"] for r in json.loads(capsys.readouterr().out)["rows"]] == [
        r["goals"] for r in rows
    ]


def test_plot(tmp_path, capsys):
    target = tmp_path / "scaling.png"
    assert main(["scaling", "--max-goals", "2", "--repeats", "1", "--plot", str(target)]) == 0
    assert target.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"plot written to {target}" in capsys.readouterr().out


def test_progress_bar_on_a_terminal(monkeypatch, capsys):
    monkeypatch.setattr(mdpkit._progress, "is_terminal", lambda: True)
    assert main(["scaling", "--max-goals", "2", "--repeats", "1", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["rows"][1]["n_states"] == 32


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["--max-goals", "0"], "--max-goals is 0, expected at least 1"),
        (["--repeats", "-2"], "--repeats is -2, expected at least 1"),
        (["--world", "nowhere"], "unknown world 'nowhere'"),
        (["--plot", "out.pdf"], "--plot file must end in .png, got 'out.pdf'"),
        (["--plot", "no/such/dir/x.png"], "--plot folder 'no/such/dir' does not exist"),
    ],
)
def test_errors_are_one_line_and_status_2(argv, match, capsys):
    assert main(["scaling", *argv]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.startswith("mdpkit scaling: error: ") and match in err
    assert err.count("\n") == 1


def test_bad_method_is_an_argparse_error(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["scaling", "--method", "auto"])
    assert exc.value.code == 2
    assert "invalid choice: 'auto'" in capsys.readouterr().err


def test_as_a_subprocess_is_quiet_when_piped():
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "mdpkit.cli",
            "scaling",
            "--max-goals",
            "2",
            "--repeats",
            "1",
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    assert [r["n_states"] for r in json.loads(proc.stdout)["rows"]] == [16, 32]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["--max-goals", "1000000"],
            "--max-goals 1_000_000 is out of reach: its longest task has 16_000_000 states",
        ),
        (["--max-goals", "1000", "--repeats", "1e9"], "--max-goals 1_000 is out of reach"),
    ],
)
def test_out_of_reach_studies_are_refused_up_front(capsys, argv, message):
    assert main(["scaling", *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"mdpkit scaling: error: {message}")


def test_the_suggested_length_is_the_longest_that_fits():
    from mdpkit.commands.scaling import MAX_WORK, _work, check_reach

    with pytest.raises(Exception, match="--max-goals 720 or less fits") as exc:
        check_reach(16, 10**6, 5)
    assert "lower --repeats" not in str(exc.value)
    assert _work(16, 720, 5) <= MAX_WORK < _work(16, 721, 5)
    check_reach(16, 720, 5)
    assert _work(16, 3, 2) == 2 * 16 * (1 + 4 + 9)
