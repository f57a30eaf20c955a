"""``mdpkit lab [--out DIR] [--quick] [--seed S] [--only IDS]``: every assignment, one report."""

from __future__ import annotations

import argparse
from pathlib import Path

from mdpkit._progress import is_terminal, progress
from mdpkit.cli import COMMANDS
from mdpkit.errors import ValidationError
from mdpkit.lab import SECTION_IDS, Section, run_lab

__all__ = ["register"]


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``lab`` subcommand to ``sub``."""
    p = sub.add_parser(
        "lab",
        help=COMMANDS["lab"],
        description=(
            "Work through the lab handout's assignments in order and write DIR/index.html (one "
            "self-contained page), DIR/report.md, DIR/results.json (every number shown) and "
            "the figures as PNG files."
        ),
    )
    p.add_argument(
        "--out",
        default="lab-report",
        metavar="DIR",
        help="report folder, created if needed (default: lab-report)",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="smaller experiments (a few seconds); every section and figure is kept",
    )
    p.add_argument(
        "--seed",
        type=int,
        default=0,
        metavar="S",
        help="seed of every random experiment (default: 0)",
    )
    p.add_argument(
        "--only",
        metavar="IDS",
        help=f"comma-separated assignments to run, e.g. 1.1,3.2 (of {', '.join(SECTION_IDS)})",
    )
    p.set_defaults(run=_run)


def _done(k: int, total: int, section: Section) -> None:
    width = len(str(total))
    print(
        f"[{k:>{width}}/{total}] {section.id} {section.title}: done in {section.seconds:.1f} s",
        flush=True,
    )


def _run(args: argparse.Namespace) -> int:
    if not args.out.strip():
        raise ValidationError(f"--out must name a folder, got {args.out!r}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ValidationError(f"--out {args.out!r} exists and is not a folder")
    only = None if args.only is None else [t for t in args.only.split(",") if t.strip()]
    report = run_lab(
        out,
        quick=args.quick,
        seed=args.seed,
        only=only,
        on_section=_done,
        progress=progress if is_terminal() else None,
    )
    print(
        f"Report: {report.index_html} (also report.md, results.json and "
        f"{len(report.figures)} figures in {out}), {report.seconds:.1f} s in all"
    )
    return 0
