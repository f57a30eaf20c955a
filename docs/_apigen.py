"""Write the API reference pages from the package's ``__all__`` lists.

Run from ``conf.py`` before Sphinx reads the sources, so a name added to any public
namespace's ``__all__`` appears in the reference without editing the docs. Each object is
listed once, under the first namespace (in :data:`NAMESPACES` order) that exports it.
"""

from __future__ import annotations

import importlib
import inspect
import types
from pathlib import Path

#: Public namespaces, each with the title of its page; optional ones are skipped when their
#: import fails (e.g. ``mdpkit.distributed`` without mpi4py).
NAMESPACES: tuple[tuple[str, str], ...] = (
    ("mdpkit", "Top level: models, planning, learning, POMDPs, inverse RL"),
    ("mdpkit.worlds", "Worlds: grid maps, the lab worlds, task augmentation"),
    ("mdpkit.io", "Model files and other libraries"),
    ("mdpkit.plot", "Plots and text renderings"),
    ("mdpkit.planning", "Planning building blocks"),
    ("mdpkit.learning", "Learning building blocks"),
    ("mdpkit.pomdp", "POMDP building blocks"),
    ("mdpkit.irl", "Inverse RL building blocks"),
    ("mdpkit.envs", "Gymnasium environments"),
    ("mdpkit.scaling", "The sequential-task scaling study"),
    ("mdpkit.lab", "The lab report"),
    ("mdpkit.testing", "Conformance checks and random models"),
    ("mdpkit.errors", "Errors and warnings"),
    ("mdpkit.distributed", "Distributed solving (MPI)"),
    ("mdpkit._typing", "Type aliases"),
)


def _kind(obj: object) -> str:
    if isinstance(obj, types.GenericAlias) or type(obj).__module__ == "typing":
        return "data"
    if inspect.isclass(obj):
        return "class"
    if callable(obj):
        return "function"
    return "data"


def write(out: Path) -> list[str]:
    """Write ``out/index.rst`` and one page per namespace; return the namespaces written."""
    out.mkdir(parents=True, exist_ok=True)
    seen: set[object] = set()
    pages: list[str] = []
    for name, title in NAMESPACES:
        try:
            module = importlib.import_module(name)
        except ImportError:
            continue
        entries: dict[str, list[str]] = {"class": [], "function": [], "data": []}
        for member in getattr(module, "__all__", []):
            obj = getattr(module, member)
            if inspect.ismodule(obj):
                continue
            # Each object is listed once however many namespaces export it; data (constants,
            # aliases) only when also exported under the same name, as equal small values
            # may be one object.
            key: object = id(obj) if _kind(obj) != "data" else (id(obj), member)
            if key in seen:
                continue
            seen.add(key)
            entries[_kind(obj)].append(member)
        if not any(entries.values()):
            continue
        page = name.replace("._", ".").replace(".", "-")
        lines = [title, "=" * len(title), "", f".. currentmodule:: {name}", ""]
        if name == "mdpkit._typing":
            lines += [
                "What the functions accept, for type checkers; defined in ``mdpkit._typing``.",
                "",
            ]
        for kind, heading in (("class", "Classes"), ("function", "Functions"), ("data", "Data")):
            if not entries[kind]:
                continue
            lines += [heading, "-" * len(heading), ""]
            if kind == "data":
                lines += [f".. autodata:: {name}.{m}\n   :no-value:\n" for m in entries[kind]]
                continue
            template = "class.rst" if kind == "class" else "base.rst"
            lines += [".. autosummary::", "   :toctree: generated", f"   :template: {template}", ""]
            lines += [f"   {m}" for m in entries[kind]]
            lines.append("")
        (out / f"{page}.rst").write_text("\n".join(lines), encoding="utf-8")
        pages.append(page)
    index = [
        "API reference",
        "=============",
        "",
        "Every public name, generated from the docstrings. Most users need only the top",
        "level (``import mdpkit``), :mod:`mdpkit.worlds`, :mod:`mdpkit.io` and",
        ":mod:`mdpkit.plot`; the building blocks below them are public too.",
        "",
        ".. toctree::",
        "   :maxdepth: 1",
        "",
    ]
    index += [f"   {p}" for p in pages]
    (out / "index.rst").write_text("\n".join(index) + "\n", encoding="utf-8")
    return pages
