"""The method registry (planning/methods.py): one entry reaches solve, the CLI and the docs."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import mdpkit
from mdpkit import MDPKitError, worlds
from mdpkit.cli import main
from mdpkit.planning import ALIASES, METHODS, Method, auto_method, method_table
from mdpkit.planning.evaluation import LU_MAX_STATES

from ..test_docs import stale_method_tables


def halving_planner(mdp, *, tol=1e-8, max_iter=1000):
    """A planner outside the package: value iteration, recorded under its own name."""
    sol = mdpkit.value_iteration(mdp, tol=tol, max_iter=max_iter)
    return dataclasses.replace(sol, method="halving_planner")


@pytest.fixture
def dummy(monkeypatch):
    """Register one method at runtime, removed again after the test."""
    entry = Method("halve", halving_planner, "a test planner", aliases=("halving",))
    monkeypatch.setitem(METHODS, "halve", entry)
    return entry


def test_a_registered_method_is_solved_listed_and_documented(dummy, capsys):
    m = worlds.lab("stochastic")
    for name in ("halve", "halving_planner", "halving"):
        sol = mdpkit.solve(m, name, tol=1e-9)
        assert sol.method == "halving_planner"
        np.testing.assert_allclose(sol.V, mdpkit.policy_iteration(m).V, atol=1e-9)
    assert ALIASES["halving"] == "halve" and "halving_planner" in ALIASES
    with pytest.raises(MDPKitError, match="unknown option 'n_eval' for method 'halve'"):
        mdpkit.solve(m, "halve", n_eval=3)
    with pytest.raises(SystemExit):
        main(["solve", "--help"])
    help_text = " ".join(capsys.readouterr().out.split())
    assert "halve = halving_planner, a test planner" in help_text
    assert "| `halve` | `halving_planner` | a test planner | no |" in method_table()
    assert stale_method_tables() == ["README.md", "docs/guide/planning-at-scale.md"]
    assert main(["solve", "stochastic", "--method", "halve", "--json"]) == 0
    assert '"method": "halving_planner"' in capsys.readouterr().out


def test_an_entry_names_its_solver_lazily(monkeypatch):
    lazy = Method("later", "no_such_module.anywhere:plan", "imported on first call")
    monkeypatch.setitem(METHODS, "later", lazy)
    assert lazy.function_name == "plan" and lazy.names == ("later", "plan")
    assert "`later` | `plan`" in method_table()
    with pytest.raises(ModuleNotFoundError):
        mdpkit.solve(worlds.lab("deterministic"), "later")


def test_every_entry_loads_and_records_its_function_name():
    for key, entry in METHODS.items():
        assert entry.name == key and entry.load().__name__ == entry.function_name
        if entry.distributed is not None:
            assert entry.load_distributed().__name__ == entry.function_name


def test_auto_means_one_rule(monkeypatch):
    slow = worlds.lab("stochastic").with_gamma(0.9995)
    assert auto_method(slow) == "pi" and auto_method(slow, distributed=True) == "mpi"
    assert auto_method(worlds.lab("stochastic")) == "mpi"
    big = mdpkit.testing.random_mdp(LU_MAX_STATES + 1, 2, 2, 0, gamma=0.9995)
    assert auto_method(big) == "mpi"


def test_the_distributed_auto_runs_mpi_where_the_rule_picks_pi():
    from mdpkit.distributed import from_mdp, gather_solution, solve

    m = worlds.lab("stochastic").with_gamma(0.999)
    block = from_mdp(m)
    part = solve(block, tol=1e-8)
    assert part.method == "modified_policy_iteration"
    sol = gather_solution(part, block.comm)
    assert sol is not None
    np.testing.assert_allclose(sol.V, mdpkit.policy_iteration(m).V, atol=1e-8)


def test_the_cli_default_is_auto(capsys):
    assert main(["solve", "stochastic", "--json"]) == 0
    out = capsys.readouterr().out
    assert '"method": "modified_policy_iteration"' in out
