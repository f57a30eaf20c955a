"""``mdpkit solve`` and the CLI's error handling (src/mdpkit/cli.py, commands/solve.py)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

import mdpkit
from mdpkit import worlds
from mdpkit.cli import main


def test_text_output_has_the_handout_summary_and_the_policy(capsys):
    assert main(["solve", "stochastic", "--method", "vi"]) == 0
    out = capsys.readouterr().out
    for line in (
        "Running value iteration... Done.",
        "Total running time:",
        "Total iterations:",
        "Average iteration time:",
    ):
        assert line in out
    grid = out.split("NoOp):\n")[1].splitlines()[:4]
    assert grid[3].split()[3] == "○"


@pytest.mark.parametrize("method", ["vi", "pi"])
def test_json_output(capsys, method, lab_world):
    name, m = lab_world
    assert main(["solve", name, "--method", method, "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    exact = mdpkit.policy_iteration(m)
    np.testing.assert_allclose(data["V"], exact.V, atol=1e-8)
    assert data["policy"] == exact.policy.tolist()
    assert data["iterations"] >= 1 and data["seconds"] >= 0


def test_plot_option_writes_a_png(tmp_path, capsys):
    target = tmp_path / "policy.png"
    assert main(["solve", "hard_obstacle", "--plot", str(target)]) == 0
    assert target.read_bytes()[:4] == b"\x89PNG"
    assert str(target) in capsys.readouterr().out


def test_unknown_world_is_one_line_and_exit_2(capsys):
    assert main(["solve", "maze"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "unknown world 'maze'" in err and "deterministic, stochastic, hard_obstacle" in err


def test_bad_plot_path_fails_before_any_work(capsys, tmp_path):
    assert main(["solve", "stochastic", "--plot", str(tmp_path / "nope" / "p.png")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["solve", "stochastic", "--plot", str(tmp_path / "p.jpg")]) == 2


def test_missing_model_file(capsys, tmp_path):
    assert main(["solve", str(tmp_path / "model.npz")]) == 2
    assert "does not exist" in capsys.readouterr().err


@pytest.mark.parametrize("goals", ["ten", "0", "²", "1,²", "1.5", "-3", "1,,2", ""])
def test_bad_goals_argument(capsys, goals):
    assert main(["solve", "deterministic", "--goals", goals]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("mdpkit solve: error: --goals")


def test_goals_and_max_iter_are_read_as_counts(capsys):
    argv = ["solve", "deterministic", "--json", "--goals", "1_0,16", "--max-iter", "2e6"]
    assert main(argv) == 0
    assert json.loads(capsys.readouterr().out)["goals"] == [9, 15]
    assert main(["solve", "deterministic", "--max-iter", "2.5"]) == 2
    assert capsys.readouterr().err.startswith("mdpkit solve: error: --max-iter '2.5'")


def test_real_subprocess_json_and_error():
    ok = subprocess.run(
        [sys.executable, "-m", "mdpkit.cli", "solve", "deterministic", "--json"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert ok.returncode == 0, ok.stderr
    assert json.loads(ok.stdout)["policy"][15] == 4
    bad = subprocess.run(
        [sys.executable, "-m", "mdpkit.cli", "solve", "nowhere"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert bad.returncode == 2 and "Traceback" not in bad.stderr and bad.stdout == ""


def test_gamma_one_model_file_gives_a_clean_error(tmp_path, capsys):
    pytest.importorskip("mdpkit.io")
    from mdpkit import io

    m = worlds.lab("deterministic").with_gamma(1.0)
    io.save(m, tmp_path / "undiscounted.npz")
    assert main(["solve", str(tmp_path / "undiscounted.npz")]) == 2
    assert "gamma = 1 is not supported" in capsys.readouterr().err


def test_goals_solve_the_sequential_task_stage_by_stage(capsys, tmp_path):
    target = tmp_path / "stages.png"
    assert main(["solve", "deterministic", "--goals", "10,16", "--plot", str(target)]) == 0
    out = capsys.readouterr().out
    assert "32 states" in out
    head = out.split("NoOp):\n")[1].splitlines()[0]
    assert "to goal 10" in head and "to goal 16" in head
    assert target.read_bytes()[:4] == b"\x89PNG"
    assert main(["solve", "deterministic", "--goals", "10,16", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["n_states"] == 32 and data["goals"] == [9, 15]
    assert data["policy"][16 + 15] == 4  # NoOp at 16 in the second stage


def test_goal_label_out_of_range_is_reported_as_a_label(capsys):
    assert main(["solve", "hard_obstacle", "--goals", "10,16"]) == 2
    assert "16 is not a state label of hard_obstacle (valid 1..15)" in capsys.readouterr().err


def test_a_model_file_without_a_grid_lists_actions_by_label(capsys, pomdp_data):
    assert main(["solve", str(pomdp_data / "tiger.95.POMDP"), "--method", "pi"]) == 0
    out = capsys.readouterr().out
    assert "Policy:\n" in out and "↑" not in out
    policy_lines = out.split("Policy:\n")[1].splitlines()[:2]
    assert [line.split()[0] for line in policy_lines] == ["tiger-left", "tiger-right"]
    assert all(line.split()[1] in ("listen", "open-left", "open-right") for line in policy_lines)


@pytest.mark.parametrize(
    ("method", "name"),
    [
        ("auto", "modified_policy_iteration"),
        ("vi", "value_iteration"),
        ("gs", "gauss_seidel"),
        ("pi", "policy_iteration"),
        ("mpi", "modified_policy_iteration"),
        ("lp", "linear_program"),
        ("modified_policy_iteration", "modified_policy_iteration"),
    ],
)
def test_every_method_is_accepted(capsys, method, name):
    assert main(["solve", "stochastic", "--method", method, "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    exact = mdpkit.policy_iteration(worlds.lab("stochastic"))
    assert data["method"] == name and data["converged"]
    np.testing.assert_allclose(data["V"], exact.V, atol=1e-8)
    assert data["error_bound"] <= 1e-8 and data["policy"] == exact.policy.tolist()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--method", "simplex"], "unknown method 'simplex'; valid: auto, vi, gs, pi, mpi, lp"),
        (["--tol", "0"], "error: --tol must be a finite number > 0, got 0.0"),
        (["--tol=-1e-3"], "error: --tol must be a finite number > 0, got -0.001"),
        (["--max-iter", "0"], "error: --max-iter is 0, expected at least 1"),
        (["--method", "lp", "--max-iter", "-2"], "error: --max-iter is -2, expected at least 1"),
    ],
)
def test_bad_options_are_one_clear_line(capsys, args, message):
    assert main(["solve", "stochastic", *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err


@pytest.mark.parametrize("method", ["vi", "gs", "pi", "mpi", "lp", "auto"])
def test_gamma_one_refused_by_every_discounted_method(tmp_path, capsys, method):
    from mdpkit import io

    io.save(worlds.lab("deterministic").with_gamma(1.0), tmp_path / "undiscounted.npz")
    assert main(["solve", str(tmp_path / "undiscounted.npz"), "--method", method]) == 2
    assert "gamma = 1 is not supported" in capsys.readouterr().err


def test_text_output_reports_the_certified_bound(capsys):
    assert main(["solve", "soft_obstacle", "--method", "mpi"]) == 0
    out = capsys.readouterr().out
    assert "Running modified policy iteration... Done." in out and "certified max |V - V*|" in out
