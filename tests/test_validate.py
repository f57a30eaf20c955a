"""The validation helpers (src/mdpkit/_validate.py): indices, the error's types, the layering."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

import mdpkit
from mdpkit import MDPKitError, ValidationError, worlds
from mdpkit._validate import index, index_array, integer, require_mdp

SRC = Path(mdpkit.__file__).parent


@pytest.mark.parametrize(
    ("value", "message"),
    [
        (True, r"goals\[0\] = True is not a state index \(an integer in 0\.\.15\)"),
        (np.bool_(False), r"goals\[0\] = False is not a state index"),
        (2.0, r"goals\[0\] = 2\.0 is not a state index"),
        ("3", r"goals\[0\] = '3' is not a state index"),
        (16, r"goals\[0\] = 16 is not a state \(valid 0\.\.15\)"),
        (-1, r"goals\[0\] = -1 is not a state \(valid 0\.\.15\)"),
    ],
)
def test_index_refuses_booleans_floats_and_strays(value, message):
    with pytest.raises(ValidationError, match=message):
        index(value, "goals[0]", 16)


def test_index_accepts_python_and_numpy_integers():
    assert index(np.int32(15), "x", 16) == 15 and type(index(np.int64(0), "x", 16)) is int
    np.testing.assert_array_equal(index_array([[0, 3]], "x", 4), [[0, 3]])
    assert index_array(np.array([]), "x", 4).dtype == np.int64
    with pytest.raises(ValidationError, match=r"x must hold integers in 0\.\.3, got bool"):
        index_array([True], "x", 4)
    with pytest.raises(ValidationError, match=r"x must hold integers in 0\.\.3, got \[4\]"):
        index_array([1, 4], "x", 4)


def test_true_is_refused_as_an_index_everywhere():
    m = worlds.lab("deterministic")
    with pytest.raises(ValidationError, match="action = True is not an action index"):
        m.transition(True)
    with pytest.raises(ValidationError, match="stop_action = True is not an action index"):
        worlds.sequential(m, [3], stop_action=True)
    with pytest.raises(ValidationError, match="max_iter must be an integer >= 1, got True"):
        integer(True, "max_iter")


def test_a_validation_error_is_a_value_error_and_a_type_error():
    for exc in (ValueError, TypeError, MDPKitError):
        with pytest.raises(exc, match="mdp must be an mdpkit.MDP, got dict"):
            require_mdp({})
    with pytest.raises(TypeError, match="tol must be a real number"):
        mdpkit.value_iteration(worlds.lab("deterministic"), tol="1e-3")


def test_validate_imports_no_model_at_run_time():
    """model.py builds on _validate.py, never the other way (type-checking imports aside)."""
    tree = ast.parse((SRC / "_validate.py").read_text(encoding="utf-8"))
    guarded = {
        id(n)
        for node in ast.walk(tree)
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)
        for n in ast.walk(node)
    }
    runtime = [
        ast.unparse(n)
        for n in ast.walk(tree)
        if isinstance(n, ast.ImportFrom) and id(n) not in guarded and "model" in (n.module or "")
    ]
    assert runtime == []
