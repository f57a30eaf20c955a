# mypy: allow-untyped-calls
"""The one place that decides how mdpkit's numba kernels are compiled and cached on disk.

Every kernel module imports :func:`njit` from here instead of from numba. ``cache=True``
keeps numba's on-disk cache where one can be used, and degrades instead of failing:

- no writable cache folder (a read-only install, a read-only ``HOME``, a read-only or
  non-folder ``NUMBA_CACHE_DIR``): entries already in the package's ``__pycache__`` are
  still read, anything else is compiled in memory; one :class:`RuntimeWarning` at most;
- an entry that cannot be read (a truncated ``.nbc``, a garbage ``.nbi``): the function is
  compiled again and the entry rewritten where the folder is writable.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Callable
from typing import Any

from numba import njit as _numba_njit
from numba.core.caching import CompileResultCacheImpl, FunctionCache, InTreeCacheLocator

__all__ = ["njit"]

_warned = False


def _warn_once(reason: str) -> None:
    """Say once per process that compiled kernels are kept in memory only."""
    global _warned
    if not _warned:
        _warned = True
        # Attributed to "mdpkit" rather than a line of numba's, so that it prints as one line.
        warnings.warn_explicit(
            f"{reason}; numba kernels are compiled in memory for this run "
            "(set NUMBA_CACHE_DIR to a writable folder to keep them)",
            RuntimeWarning,
            "mdpkit",
            0,
        )


class _ReadOnlyInTreeLocator(InTreeCacheLocator):
    """The package's own ``__pycache__`` read as it is, when no locator can write.

    Lets a read-only installation whose cache was warmed at install time load its kernels.
    """

    def ensure_cache_path(self) -> None:
        if not os.path.isdir(self.get_cache_path()):
            raise OSError(f"{self.get_cache_path()!r} is not a folder")


class _Impl(CompileResultCacheImpl):
    _locator_classes = [*CompileResultCacheImpl._locator_classes, _ReadOnlyInTreeLocator]


class _Cache(FunctionCache):
    """numba's per-function cache, which recompiles when an entry cannot be read or written."""

    _impl_class = _Impl

    def load_overload(self, sig: Any, target_context: Any) -> Any:
        try:
            return super().load_overload(sig, target_context)
        except Exception:  # any unreadable entry (bad pickle, truncated file): compile again
            try:
                self.flush()  # an empty index, so that the next save writes a fresh entry
            except OSError:
                pass
            return None

    def save_overload(self, sig: Any, data: Any) -> None:
        try:
            super().save_overload(sig, data)
        except Exception:  # a read-only or full folder, or an index that cannot be read
            _warn_once(f"cannot write numba's cache in {self.cache_path!r}")


def njit(**options: Any) -> Callable[[Callable[..., Any]], Any]:
    """``numba.njit(**options)``, with ``cache=True`` handled as this module describes."""
    cache = bool(options.pop("cache", False))

    def decorate(func: Callable[..., Any]) -> Any:
        dispatcher = _numba_njit(**options)(func)
        if cache:
            try:
                dispatcher._cache = _Cache(dispatcher.py_func)
            except (RuntimeError, OSError):  # numba found no folder to cache in
                _warn_once("no folder to cache numba's compiled kernels in")
        return dispatcher

    return decorate
