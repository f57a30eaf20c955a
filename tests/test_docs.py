"""Every docstring example in the package runs, and every public name is documented."""

from __future__ import annotations

import doctest
import importlib
import pkgutil

import mdpkit


def _modules():
    for info in pkgutil.walk_packages(mdpkit.__path__, "mdpkit."):
        yield importlib.import_module(info.name)


def test_doctests_in_the_package():
    failures = 0
    for mod in _modules():
        failures += doctest.testmod(mod, optionflags=doctest.ELLIPSIS).failed
    assert failures == 0


def test_every_public_name_has_a_docstring():
    missing = [n for n in mdpkit.__all__ if not (getattr(mdpkit, n).__doc__ or "").strip()]
    assert missing == []


def test_the_readme_example_runs(tmp_path, monkeypatch, pomdp_data):
    import shutil
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    start = readme.index("```python") + len("```python")
    code = readme[start : readme.index("```", start)]
    shutil.copy(pomdp_data / "tiger.95.POMDP", tmp_path)
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "README.md", "exec"), {"__name__": "readme"})
    assert (tmp_path / "policy.png").stat().st_size > 0


#: The files that hold the method table, between these two markers.
METHOD_TABLE_FILES = ("README.md", "docs/guide/planning-at-scale.md")
TABLE_START = (
    "<!-- methods: generated from mdpkit.planning.METHODS; tests/test_docs.py checks it -->"
)
TABLE_END = "<!-- /methods -->"


def stale_method_tables() -> list[str]:
    """The files whose method table differs from :func:`mdpkit.planning.method_table`."""
    from pathlib import Path

    from mdpkit.planning import method_table

    root = Path(__file__).resolve().parents[1]
    stale = []
    for name in METHOD_TABLE_FILES:
        text = (root / name).read_text(encoding="utf-8")
        start = text.index(TABLE_START) + len(TABLE_START)
        if text[start : text.index(TABLE_END, start)].strip() != method_table():
            stale.append(name)
    return stale


def test_the_method_tables_match_the_registry():
    assert stale_method_tables() == []
