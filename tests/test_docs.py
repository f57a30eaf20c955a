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


def _methods_script():
    """``docs/_methods.py``, which writes and checks the method tables."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "docs" / "_methods.py"
    spec = importlib.util.spec_from_file_location("_methods", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def stale_method_tables() -> list[str]:
    """The files whose method table differs from :func:`mdpkit.planning.method_table`."""
    return list(_methods_script().stale())


def test_the_method_tables_match_the_registry():
    assert stale_method_tables() == [], "run: python docs/_methods.py"
