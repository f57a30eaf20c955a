"""``mdpkit pomdp``: the evaluation table, --json, the solver's bounds, --plot, errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from mdpkit.cli import main
from mdpkit.errors import ConvergenceWarning

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "pomdp"


def data_file(name: str) -> str:
    path = DATA / name
    if not path.is_file():
        pytest.skip(f"shared POMDP data file not found: {path}")
    return str(path)


def test_default_is_mls_on_the_lab_pomdp_with_the_side_by_side_table(capsys):
    assert main(["pomdp", "--episodes", "300"]) == 0
    out = capsys.readouterr().out
    assert "goal-sensor POMDP on the stochastic world" in out
    assert "300 episodes of 50 steps, seed 0" in out
    rule = next(line for line in out.splitlines() if line.startswith("POMDP MLS"))
    mdp = next(line for line in out.splitlines() if line.startswith("MDP optimal"))
    mean_rule, mean_mdp = float(rule.split()[2]), float(mdp.split()[4])
    assert mean_rule < mean_mdp
    assert rule.endswith("%") and mdp.endswith("%")


def test_json_for_qmdp(capsys):
    assert (
        main(
            [
                "pomdp",
                "lab",
                "--rule",
                "qmdp",
                "--episodes",
                "200",
                "--horizon",
                "30",
                "--seed",
                "4",
                "--json",
            ]
        )
        == 0
    )
    data = json.loads(capsys.readouterr().out)
    assert data["rule"] == "qmdp" and data["episodes"] == 200 and data["horizon"] == 30
    assert data["mean"] < data["mdp"]["mean"] and 0 <= data["success_rate"] <= 1
    assert data["goal_states"] == [15] and "solver" not in data


def test_the_solver_prints_its_bounds_on_a_file(capsys):
    path = data_file("tiger.95.POMDP")
    assert main(["pomdp", path, "--rule", "pbvi", "--episodes", "200"]) == 0
    out = capsys.readouterr().out
    assert "HSVI: value at start in [19.3" in out and "FIB 87.1" in out
    assert "n/a" in out and "no goal states" in out
    assert main(["pomdp", path, "--rule", "pbvi", "--episodes", "100", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    solver = data["solver"]
    assert solver["value"] <= 19.3714 <= solver["upper"] and solver["converged"] is True
    assert data["success_rate"] is None and data["mdp"]["success_rate"] is None


def test_budgets_on_the_command_line(capsys):
    path = data_file("hallway.POMDP")
    argv = ["pomdp", path, "--rule", "pbvi", "--episodes", "20", "--json", "--seed", "4"]
    runs = []
    for _ in range(2):
        with pytest.warns(ConvergenceWarning, match="stopped at max_backups=60"):
            assert main([*argv, "--max-backups", "60", "--gap", "1e-6"]) == 0
        runs.append(json.loads(capsys.readouterr().out)["solver"])
    assert runs[0] == {**runs[1], "seconds": runs[0]["seconds"]}
    assert runs[0]["backups"] == 60 and runs[0]["converged"] is False
    with pytest.warns(ConvergenceWarning, match="stopped at max_seconds"):
        assert main([*argv, "--max-seconds", "0.5"]) == 0
    solver = json.loads(capsys.readouterr().out)["solver"]
    assert solver["seconds"] <= 0.5 * 1.1 + 2 and solver["value"] <= solver["upper"]
    tiger = data_file("tiger.95.POMDP")
    assert main(["pomdp", tiger, "--rule", "pbvi", "--gap", "1e-8", "--json"]) == 0
    solver = json.loads(capsys.readouterr().out)["solver"]
    gap = solver["upper"] - solver["value"]
    assert gap <= max(1e-8 * solver["upper"], 1e-6) and solver["converged"]  # atol 1e-6
    assert main(["pomdp", tiger, "--rule", "pbvi", "--gap", "-1"]) == 2
    err = capsys.readouterr().err
    assert err == "mdpkit pomdp: error: --gap must be a finite number >= 0, got -1.0\n"


def test_plot_draws_the_beliefs_of_one_episode(tmp_path, capsys):
    target = tmp_path / "beliefs.png"
    assert main(["pomdp", "--episodes", "50", "--plot", str(target)]) == 0
    assert target.read_bytes()[:4] == b"\x89PNG"
    assert str(target) in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["pomdp", "maze"], "unknown POMDP 'maze'"),
        (["pomdp", "rocksample-7"], "unknown POMDP 'rocksample-7'; give lab (default), a lab"),
        (["pomdp", "rocksample-1-2"], "k must be at most n^2 = 1 rocks, got 2"),
        (["pomdp", "missing.POMDP"], "model file 'missing.POMDP' does not exist"),
        (["pomdp", "--episodes", "0"], "--episodes is 0, expected at least 1"),
        (["pomdp", "--horizon", "-3"], "--horizon is -3, expected at least 1"),
        (["pomdp", "--plot", "beliefs.jpg"], "--plot file must end in .png"),
    ],
)
def test_errors_are_one_line_and_exit_2(capsys, argv, message):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err


def test_the_benchmark_worlds_are_named_on_the_command_line(capsys):
    argv = ["pomdp", "rocksample-4-4", "--rule", "pbvi", "--max-backups", "200"]
    with pytest.warns(ConvergenceWarning, match="stopped at max_backups=200"):
        assert main([*argv, "--episodes", "20", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert (out["n_states"], out["n_actions"], out["n_observations"]) == (257, 9, 3)
    assert out["solver"]["value"] <= out["solver"]["upper"]
    assert main(["pomdp", "tag", "--rule", "qmdp", "--episodes", "5", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert (out["n_states"], out["n_actions"], out["n_observations"]) == (870, 5, 30)
    assert main(["pomdp", "tag", "--plot", "b.png"]) == 2
    assert "--plot needs a grid model" in capsys.readouterr().err


def test_plot_needs_a_grid_and_undiscounted_files_are_refused(tmp_path, capsys):
    tiger = data_file("tiger.95.POMDP")
    assert main(["pomdp", tiger, "--plot", str(tmp_path / "b.png")]) == 2
    assert "--plot needs a grid model" in capsys.readouterr().err
    assert main(["pomdp", data_file("concert.POMDP"), "--rule", "pbvi"]) == 2
    assert "gamma = 1 is not supported by solve_pomdp" in capsys.readouterr().err


def test_as_a_real_subprocess():
    done = subprocess.run(
        [sys.executable, "-m", "mdpkit.cli", "pomdp", "lab", "--episodes", "100", "--json"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    data = json.loads(done.stdout)
    assert data["model"] == "lab" and data["mean"] < data["mdp"]["mean"]


@pytest.mark.parametrize(
    ("option", "value", "message"),
    [
        ("--gap", "nan", "--gap must be a finite number >= 0, got nan"),
        ("--gap", "x", "--gap 'x': expected a number"),
        ("--max-seconds", "0", "--max-seconds must be a finite number > 0, got 0.0"),
        ("--max-backups", "²", "--max-backups '²': expected a whole number"),
    ],
)
def test_solver_budgets_are_refused_naming_the_option(capsys, option, value, message):
    assert main(["pomdp", "--rule", "pbvi", option, value]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"mdpkit pomdp: error: {message}")


def test_max_backups_is_a_count(capsys):
    argv = ["pomdp", "--rule", "pbvi", "--episodes", "10", "--json"]
    with pytest.warns(ConvergenceWarning, match="stopped at max_backups=100"):
        assert main([*argv, "--max-backups", "1e2"]) == 0
    assert json.loads(capsys.readouterr().out)["solver"]["backups"] <= 100
