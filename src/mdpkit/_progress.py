"""Progress: a rich bar on a terminal; elsewhere quiet, but for a line now and then in long runs."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

__all__ = ["progress", "is_terminal"]


def is_terminal() -> bool:
    """Whether stderr is an interactive terminal (where progress bars are drawn)."""
    return bool(getattr(sys.stderr, "isatty", lambda: False)())


#: Seconds before a run away from a terminal reports its progress: shorter runs stay quiet.
QUIET_SECONDS = 5.0
#: Longest pause between two of those reports.
MAX_REPORT_GAP = 600.0


def _duration(seconds: float) -> str:
    """``3 s``, ``4 min``, ``2.5 h`` or ``3.1 days``."""
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    if seconds < 172800:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.1f} days"


def _lines(
    total: float, description: str, clock: Callable[[], float] = time.monotonic
) -> Callable[[float], None]:
    """``advance(n)`` writing a line to stderr now and then, once the run is long.

    The first line comes :data:`QUIET_SECONDS` after the first advance (a compilation before
    the first units does not count), the next ones each time the elapsed time doubles (at
    most :data:`MAX_REPORT_GAP` apart), until the work is done. The estimate of the time
    left is ``(total - done) / rate``, the rate measured after the first advance.
    """
    start = clock()
    state = {"done": 0.0, "first_at": -1.0, "first_done": 0.0, "next": 0.0}

    def advance(n: float = 1) -> None:
        now = clock()
        state["done"] += n
        if state["first_at"] < 0:
            state["first_at"], state["first_done"] = now, state["done"]
            state["next"] = now + QUIET_SECONDS
        if now < state["next"] or state["done"] >= total:
            return
        elapsed = now - start
        state["next"] = now + min(max(elapsed, QUIET_SECONDS), MAX_REPORT_GAP)
        done, span = state["done"], now - state["first_at"]
        rate = (done - state["first_done"]) / span if span > 0 else 0.0
        left = f"about {_duration((total - done) / rate)} left" if rate > 0 else "time left unknown"
        pct = 100.0 * done / total if total else 100.0
        print(
            f"{description}: {done:,.0f} of {total:,.0f} ({pct:.1f} %) in "
            f"{_duration(elapsed)}, {left}",
            file=sys.stderr,
            flush=True,
        )

    return advance


@contextmanager
def progress(
    total: float, description: str, *, enabled: bool | None = None
) -> Iterator[Callable[[float], None]]:
    """Context manager yielding ``advance(n)``.

    On a terminal, a rich bar on stderr with the time left. Elsewhere (``enabled=None``), a
    run longer than :data:`QUIET_SECONDS` writes a line now and then with the time left (see
    :func:`_lines`); ``enabled=False`` is silent.
    """
    if enabled is False or (enabled is None and not is_terminal()):
        if enabled is None:
            yield _lines(total, description)
            return

        def skip(n: float = 1) -> None:
            return None

        yield skip
        return
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    bar = Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TextColumn("{task.percentage:>5.1f}%"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=Console(file=sys.stderr),
        transient=True,
    )
    with bar:
        task = bar.add_task(description, total=total)

        def advance(n: float = 1) -> None:
            bar.advance(task, n)

        yield advance
