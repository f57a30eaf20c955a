"""Lazy public namespaces in the Scientific Python way (SPEC 1, as ``lazy_loader.attach_stub``).

A package lists its public names once, as imports inside ``if TYPE_CHECKING:`` (which type
checkers read), and calls :func:`attach`; the names are then imported on first access
(PEP 562), and ``dir()`` lists them all. ``import mdpkit`` thus costs only the modules a
program uses: numba, scipy, matplotlib and the file readers arrive with the first name
that needs them.
"""

from __future__ import annotations

import ast
import importlib
import sys
import types
from collections.abc import Callable

__all__ = ["attach", "lazy_names"]

_TYPE_CHECKING = ast.dump(ast.Name("TYPE_CHECKING", ast.Load()))


def lazy_names(package: str, init_file: str) -> tuple[dict[str, tuple[str, str]], set[str]]:
    """Read the ``if TYPE_CHECKING:`` imports of ``init_file`` (a package's ``__init__.py``).

    Returns ``(attributes, submodules)``: ``attributes[name] = (module, name in module)``
    for every ``from module import name [as alias]``, and the submodules imported as
    ``from package import sub``. Cost: one parse of the file (about a millisecond).
    """
    with open(init_file, encoding="utf-8") as fh:
        tree = ast.parse(fh.read())
    attributes: dict[str, tuple[str, str]] = {}
    submodules: set[str] = set()
    for node in tree.body:
        if not isinstance(node, ast.If) or ast.dump(node.test) != _TYPE_CHECKING:
            continue
        for stmt in node.body:
            if not isinstance(stmt, ast.ImportFrom) or stmt.module is None or stmt.level:
                continue
            for alias in stmt.names:
                public = alias.asname or alias.name
                if stmt.module == package:
                    submodules.add(public)
                else:
                    attributes[public] = (stmt.module, alias.name)
    return attributes, submodules


class _LazyModule(types.ModuleType):
    """A package module whose lazy functions are not replaced by same-named submodules.

    Importing ``mdpkit.planning.solve`` (the module) sets the attribute ``solve`` of
    ``mdpkit.planning``; where that name is a lazy function of the same module, the function
    is kept instead (an eager ``from .solve import solve`` in ``__init__`` did the same).
    """

    _lazy_attributes: dict[str, tuple[str, str]]

    def __setattr__(self, name: str, value: object) -> None:
        target = self.__dict__.get("_lazy_attributes", {}).get(name)
        if isinstance(value, types.ModuleType) and target == (value.__name__, name):
            value = getattr(value, name)
        super().__setattr__(name, value)


def attach(
    package: str, init_file: str, extra_submodules: tuple[str, ...] = ()
) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """Make the ``TYPE_CHECKING`` imports of ``package`` lazy; return its ``__getattr__, __dir__``.

    ``extra_submodules`` are further submodules imported on first access (``mdpkit.plot``).

    Raises
    ------
    AttributeError
        From ``__getattr__``, for a name the package does not have.
    """
    attributes, submodules = lazy_names(package, init_file)
    submodules |= set(extra_submodules)
    module = sys.modules[package]
    module.__dict__["_lazy_attributes"] = attributes
    module.__class__ = _LazyModule

    def __getattr__(name: str) -> object:
        if name in attributes:
            source, original = attributes[name]
            value = getattr(importlib.import_module(source), original)
            module.__dict__[name] = value
            return value
        if name in submodules:
            return importlib.import_module(f"{package}.{name}")
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__() -> list[str]:
        return sorted(set(module.__dict__) | set(attributes) | submodules)

    return __getattr__, __dir__
