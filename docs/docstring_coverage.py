"""Report which public functions and classes lack numpydoc sections.

Usage (from the repository root)::

    python docs/docstring_coverage.py            # counts per section
    python docs/docstring_coverage.py --missing  # also each name and what it lacks

"Public" is every function and class in the namespaces the API reference documents
(``docs/_apigen.py``), each counted once. ``Parameters`` is not expected of a function without
parameters, ``Returns`` not of a class; ``Raises`` and ``References`` are counted but only
needed where a function raises or comes from a paper or book, so they are not "missing".
"""

from __future__ import annotations

import argparse
import importlib
import inspect
import os
import sys
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")
sys.path.insert(0, str(Path(__file__).resolve().parent))

import _apigen  # noqa: E402
from numpydoc.docscrape import ClassDoc, FunctionDoc  # noqa: E402

SECTIONS = ("Parameters", "Returns", "Raises", "Examples", "References")
REQUIRED = ("Parameters", "Returns", "Examples")


def public_objects() -> list[tuple[str, object]]:
    """Return ``(qualified name, object)`` for every public function and class, once each."""
    seen: set[int] = set()
    found = []
    for namespace, _ in _apigen.NAMESPACES:
        try:
            module = importlib.import_module(namespace)
        except ImportError:
            continue
        for member in getattr(module, "__all__", []):
            obj = getattr(module, member)
            if inspect.ismodule(obj) or _apigen._kind(obj) == "data" or id(obj) in seen:
                continue
            seen.add(id(obj))
            found.append((f"{namespace}.{member}", obj))
    return found


def _takes_parameters(obj: object) -> bool:
    try:
        signature = inspect.signature(obj)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return True
    return any(p.name not in ("self", "cls") for p in signature.parameters.values())


def missing_sections(obj: object) -> tuple[dict[str, bool], list[str]]:
    """Return which sections the docstring has and which required ones it lacks."""
    doc = ClassDoc(obj) if inspect.isclass(obj) else FunctionDoc(obj)
    has = {s: bool(doc[s]) for s in SECTIONS}
    lacks = []
    for section in REQUIRED:
        if has[section]:
            continue
        if section == "Parameters" and not _takes_parameters(obj):
            continue
        if section == "Returns" and inspect.isclass(obj):
            continue
        lacks.append(section)
    return has, lacks


def main(argv: list[str] | None = None) -> int:
    """Print the coverage table; return 0."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--missing", action="store_true", help="list each name and its gaps")
    args = parser.parse_args(argv)
    objects = public_objects()
    counts = dict.fromkeys(SECTIONS, 0)
    gaps = []
    for name, obj in objects:
        has, lacks = missing_sections(obj)
        for section, present in has.items():
            counts[section] += present
        if lacks:
            gaps.append((name, lacks))
    print(f"{len(objects)} public functions and classes")
    for section in SECTIONS:
        print(f"  {section:<10} {counts[section]:4d}")
    print(f"{len(gaps)} lack a required section ({', '.join(REQUIRED)})")
    if args.missing:
        for name, lacks in gaps:
            print(f"  {name}: {', '.join(lacks)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
