"""Write the API reference pages from the package's ``__all__`` lists.

Run from ``conf.py`` before Sphinx reads the sources, so a name added to any public
namespace's ``__all__`` appears in the reference without editing the docs. Each object is
listed once, under the first namespace (in :data:`NAMESPACES` order) that exports it, and
each page is grouped by area: the subpackage that defines the object.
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
    ("mdpkit.online", "Online planning from a generative model"),
    ("mdpkit.irl", "Inverse RL building blocks"),
    ("mdpkit.envs", "Gymnasium environments"),
    ("mdpkit.scaling", "The sequential-task scaling study"),
    ("mdpkit.lab", "The lab report"),
    ("mdpkit.testing", "Conformance checks and random models"),
    ("mdpkit.errors", "Errors and warnings"),
    ("mdpkit.distributed", "Distributed solving (MPI)"),
    ("mdpkit._typing", "Type aliases"),
)

#: Section titles by defining subpackage (``mdpkit.<area>...``); others use the area's name.
AREAS: dict[str, str] = {
    "model": "Models",
    "worlds": "Worlds",
    "planning": "Planning",
    "learning": "Learning from samples",
    "pomdp": "POMDPs",
    "irl": "Inverse reinforcement learning",
    "io": "Files and other libraries",
    "errors": "Errors and warnings",
    "_result": "Results and progress",
}

KINDS = (("class", "class.rst"), ("function", "base.rst"), ("data", ""))


def _kind(obj: object) -> str:
    if isinstance(obj, types.GenericAlias):
        return "data"
    if inspect.isclass(obj):
        return "class"
    if callable(obj) and type(obj).__module__ != "typing":
        return "function"
    return "data"


def _area(obj: object, namespace: str) -> str:
    module = getattr(obj, "__module__", None) if _kind(obj) != "data" else None
    if not isinstance(module, str) or not module.startswith("mdpkit."):
        module = namespace
    parts = module.split(".")
    key = parts[1] if len(parts) > 1 else ""
    return AREAS.get(key, key.strip("_").replace("_", " ").capitalize() or "Other")


def _section(name: str, kind: str, members: list[str]) -> list[str]:
    if kind == "data":
        return [f".. autodata:: {name}.{m}\n   :no-value:\n" for m in members]
    template = dict(KINDS)[kind]
    lines = [".. autosummary::", "   :toctree: generated", f"   :template: {template}", ""]
    return [*lines, *(f"   {m}" for m in members), ""]


def write(out: Path) -> list[str]:
    """Write ``out/index.rst`` and one page per namespace; return the pages written."""
    out.mkdir(parents=True, exist_ok=True)
    seen: set[object] = set()
    pages: list[str] = []
    for name, title in NAMESPACES:
        try:
            module = importlib.import_module(name)
        except ImportError:
            continue
        groups: dict[str, dict[str, list[str]]] = {}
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
            kinds = groups.setdefault(_area(obj, name), {k: [] for k, _ in KINDS})
            kinds[_kind(obj)].append(member)
        if not groups:
            continue
        page = name.replace("._", ".").replace(".", "-")
        lines = [title, "=" * len(title), "", f".. currentmodule:: {name}", ""]
        if name == "mdpkit._typing":
            lines += [
                "What the functions accept, for type checkers; defined in ``mdpkit._typing``.",
                "",
            ]
        single = len(groups) == 1
        order = list(AREAS.values())
        for area in sorted(groups, key=lambda a: order.index(a) if a in order else len(order)):
            kinds = groups[area]
            if not single:
                lines += [area, "-" * len(area), ""]
            for kind, _ in KINDS:
                if kinds[kind]:
                    lines += _section(name, kind, kinds[kind])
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
