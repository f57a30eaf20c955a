"""Imports cost only what is used (issue 26): lazy namespaces (src/mdpkit/_lazy.py) and the CLI.

Each check runs in a fresh interpreter, since this one has imported everything already.
"""

from __future__ import annotations

import importlib
import json
import os
import subprocess
import sys

import pytest

from mdpkit import _lazy
from mdpkit.cli import COMMANDS, build_parser

#: Modules ``import mdpkit`` must not import.
HEAVY = (
    "numba",
    "scipy",
    "matplotlib",
    "rich",
    "gymnasium",
    "mpi4py",
    "mdpkit.io.cassandra",
    "mdpkit.irl",
    "mdpkit.pomdp._search",
)

#: The lazy public namespaces.
LAZY = ("mdpkit", "mdpkit.planning", "mdpkit.plot", "mdpkit.pomdp")


def imported_after(code: str) -> set[str]:
    """The modules loaded in a fresh interpreter after running ``code``."""
    script = f"import sys, json\n{code}\nprint(json.dumps(sorted(sys.modules)))"
    env = dict(os.environ, MPLBACKEND="Agg")
    out = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, env=env, check=True
    )
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


def test_import_mdpkit_loads_no_heavy_dependency():
    loaded = imported_after("import mdpkit")
    assert not loaded & set(HEAVY), loaded & set(HEAVY)
    assert not any(m.startswith(("numba.", "scipy.", "matplotlib.")) for m in loaded)


def test_help_imports_no_subcommand():
    loaded = imported_after(
        "from mdpkit.cli import main\ntry:\n    main(['--help'])\nexcept SystemExit:\n    pass"
    )
    assert not {m for m in loaded if m.startswith("mdpkit.commands.")}
    assert "numpy" not in loaded


def test_solve_on_a_small_world_needs_no_compiler_nor_plotting():
    loaded = imported_after("from mdpkit.cli import main\nmain(['solve', 'stochastic'])")
    assert not loaded & {"numba", "matplotlib", "rich", "scipy.optimize", "mdpkit.pomdp"}
    assert {m for m in loaded if m.startswith("mdpkit.commands.")} <= {
        "mdpkit.commands",
        "mdpkit.commands._common",
        "mdpkit.commands.distributed",
        "mdpkit.commands.solve",
    }


def test_pomdp_lab_with_a_belief_rule_needs_no_compiler():
    loaded = imported_after("from mdpkit.cli import main\nmain(['pomdp', 'lab'])")
    assert not loaded & {"numba", "matplotlib", "scipy.optimize", "mdpkit.pomdp.pointbased"}


@pytest.mark.parametrize("name", LAZY)
def test_lazy_namespaces_list_and_resolve_every_public_name(name):
    module = importlib.import_module(name)
    attributes, submodules = _lazy.lazy_names(name, module.__file__)
    assert set(attributes) | submodules == set(module.__all__)
    assert set(module.__all__) <= set(dir(module))
    for public in module.__all__:
        value = getattr(module, public)
        if public in attributes:
            source, original = attributes[public]
            assert value is getattr(importlib.import_module(source), original)


def test_unknown_names_still_raise_attribute_error():
    import mdpkit

    with pytest.raises(AttributeError, match="no attribute 'no_such_name'"):
        _ = mdpkit.no_such_name


def test_a_function_keeps_its_name_when_its_same_named_module_is_imported_later():
    loaded = imported_after(
        "import mdpkit.planning.solve, mdpkit.planning.finite_horizon\n"
        "from mdpkit.planning import solve, finite_horizon\n"
        "assert callable(solve) and callable(finite_horizon), (solve, finite_horizon)"
    )
    assert "mdpkit.planning.solve" in loaded


def test_the_help_summaries_are_the_subcommands_own():
    parser = build_parser()
    sub = parser._subparsers._group_actions[0]
    helps = {action.dest: action.help for action in sub._choices_actions}
    assert helps == COMMANDS
