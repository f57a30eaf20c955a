"""Progress bars: a rich bar on a terminal, silence when piped."""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager

__all__ = ["progress", "is_terminal"]


def is_terminal() -> bool:
    """Whether stderr is an interactive terminal (where progress bars are drawn)."""
    return bool(getattr(sys.stderr, "isatty", lambda: False)())


@contextmanager
def progress(
    total: float, description: str, *, enabled: bool | None = None
) -> Iterator[Callable[[float], None]]:
    """Context manager yielding ``advance(n)``; draws a rich bar on stderr only on a terminal."""
    if not (is_terminal() if enabled is None else enabled):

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
