"""Compilation is not work: the seconds spent compiling numba kernels, kept out of timings.

numba compiles a kernel on its first call with new argument types, or loads it from its
cache; either runs under numba's compiler lock, which :func:`watch` times (the outermost
holds only, so nested compiles count once). The first import of a kernel module (numba
itself takes about 0.4 s) is recorded the same way by :func:`loading`. A solver that
started its clock at ``start = time.perf_counter()`` reports
``work_seconds(start)``: the wall time since then less the compiling done since then.
Budgets such as ``max_seconds`` keep reading the wall clock, compilation included.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

__all__ = ["compile_seconds_since", "loading", "record", "watch", "work_seconds"]

#: ``(start, seconds)`` of every compilation (or kernel-module load) seen, in time order.
_spans: list[tuple[float, float]] = []
_state: dict[str, Any] = {"listener": None, "depth": 0, "since": 0.0}


def record(start: float, seconds: float) -> None:
    """Count ``seconds`` of compiling that began at ``start`` (a ``perf_counter`` reading)."""
    _spans.append((start, seconds))


def _on_start() -> None:
    if _state["depth"] == 0:
        _state["since"] = time.perf_counter()
    _state["depth"] += 1


def _on_end() -> None:
    _state["depth"] -= 1
    if _state["depth"] == 0:
        record(_state["since"], time.perf_counter() - _state["since"])


def watch() -> None:
    """Time numba's compiler from now on (once per process; nothing before numba is imported)."""
    if _state["listener"] is not None or "numba" not in sys.modules:
        return
    from numba.core import event

    class _Timer(event.Listener):
        def on_start(self, event: Any) -> None:
            _on_start()

        def on_end(self, event: Any) -> None:
            _on_end()

    _state["listener"] = _Timer()
    event.register("numba:compiler_lock", _state["listener"])  # type: ignore[no-untyped-call]


@contextmanager
def loading() -> Iterator[None]:
    """Count the enclosed import of a kernel module (numba's own import included) as compiling."""
    start = time.perf_counter()
    try:
        yield
    finally:
        if _state["depth"] == 0:
            record(start, time.perf_counter() - start)
        watch()


def compile_seconds_since(start: float) -> float:
    """Seconds of compiling (and kernel loading) that began at or after ``start``."""
    watch()
    return sum(seconds for begin, seconds in _spans if begin >= start)


def work_seconds(start: float) -> float:
    r"""Wall seconds since ``start`` less the compiling done since then.

    .. math:: t_\mathrm{work} = (t_\mathrm{now} - t_\mathrm{start}) - \sum_{c \ge start} t_c
    """
    now = time.perf_counter()
    return max(0.0, now - start - compile_seconds_since(start))
