"""``mdpkit irl`` (src/mdpkit/commands/irl.py)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

import mdpkit
from mdpkit import worlds
from mdpkit.cli import main


def _table(out: str) -> list[list[str]]:
    lines = out.splitlines()
    head = next(i for i, line in enumerate(lines) if line.split()[:1] == ["state"])
    rows = []
    for line in lines[head + 1 :]:
        if not line.strip() or line.startswith("("):
            break
        rows.append(line.split())
    return rows


def test_lp_text_reports_rewards_and_match_state_by_state(capsys):
    assert main(["irl", "deterministic"]) == 0
    out, err = capsys.readouterr()
    assert err == ""
    assert "LP IRL" in out and "HiGHS status 0" in out and "objective F(r) - l1*|r|_1 =" in out
    rows = _table(out)
    assert len(rows) == 16
    assert rows[0][:5] == ["1", "0", "0", "S", "S"] and rows[0][5] == "yes"
    assert rows[15][:7] == ["16", "0", "0", "0", "0", "1", "1"]
    assert rows[15][7:] == ["NoOp", "S", "no", "(goal)"]
    assert "15/16 states take the original action" in out
    assert "assignment 4.1 i" in out
    assert out.rstrip().splitlines()[-1] == "→ → → ↓"


def test_soft_obstacle_text_shows_the_puddle_tie(capsys):
    assert main(["irl", "soft_obstacle", "--l1", "0"]) == 0
    rows = _table(capsys.readouterr().out)
    assert rows[8][-3:] == ["E", "S", "no"]  # state 9 steps into the puddle: a tie for r >= 0
    assert rows[9][1] == "-1" and rows[9][2] == "0"


@pytest.mark.parametrize("method", ["lp", "ml", "maxent"])
def test_json(capsys, method):
    argv = ["irl", "stochastic", "--method", method, "--json", "--seed", "3"]
    if method == "maxent":
        argv += ["--eta", "20", "--demos", "1600"]
    assert main(argv) == 0
    data = json.loads(capsys.readouterr().out)
    m = worlds.lab("stochastic")
    true = mdpkit.policy_iteration(m)
    assert data["method"] == method and data["world"] == "stochastic"
    assert data["policy_true"] == true.policy.tolist()
    again = mdpkit.policy_iteration(m.with_reward(np.array(data["r"])))
    assert data["policy"] == again.policy.tolist()
    np.testing.assert_allclose(data["V"], again.V, atol=1e-6)
    assert len(data["match"]) == 16 and data["goal_states"] == [15]
    assert data["n_match"] + data["n_tie"] == 16
    assert data["seconds"] > 0 and data["plot"] is None
    if method == "lp":
        assert np.array(data["r"]).shape == (16,) and data["status"] == 0
        assert data["objective"] == pytest.approx(data["F"] - data["l1"] * sum(data["r"]))
    else:
        assert np.array(data["r"]).shape == (16, 5)
        assert (data["eta"], data["seed"]) == (20.0 if method == "maxent" else 10.0, 3)
        assert data["n_demos"] == (1600 if method == "maxent" else 3200)


def test_same_seed_same_output(capsys):
    outs = []
    for _ in range(2):
        assert main(["irl", "hard_obstacle", "--method", "ml", "--seed", "9", "--json"]) == 0
        outs.append(json.loads(capsys.readouterr().out)["r"])
    assert outs[0] == outs[1]


def test_plot(tmp_path, capsys):
    target = tmp_path / "irl.png"
    assert main(["irl", "soft_obstacle", "--plot", str(target)]) == 0
    assert target.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"IRL plot written to {target}" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["irl", "deterministic", "--l1", "-1"], "l1 must be a finite number >= 0, got -1.0"),
        (["irl", "deterministic", "--method", "ml", "--demos", "5"], "n is 5, expected n >= S"),
        (
            ["irl", "deterministic", "--method", "ml", "--eta", "-1"],
            "eta must be a finite number > 0, got -1.0",
        ),
        (["irl", "deterministic", "--method", "ml", "--seed", "-1"], "rng seed must be >= 0"),
        (["irl", "nowhere"], "unknown world 'nowhere'"),
        (["irl", "deterministic", "--plot", "x.pdf"], "--plot file must end in .png"),
    ],
)
def test_errors_are_one_line_and_status_2(capsys, argv, message):
    assert main(argv) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.startswith("mdpkit irl: error: ") and message in err and err.count("\n") == 1


def test_real_subprocess():
    proc = subprocess.run(
        [sys.executable, "-m", "mdpkit.cli", "irl", "hard_obstacle", "--json"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert data["match"][:14] == ["yes"] * 14


def test_negative_lower_bound_option(capsys):
    assert main(["irl", "soft_obstacle", "--r-min", "-1", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["r_min"] == -1.0 and min(data["r"]) == pytest.approx(-1.0)
    assert main(["irl", "soft_obstacle", "--r-min", "2"]) == 2
    assert "r_min must be a finite number < 1, got 2.0" in capsys.readouterr().err
