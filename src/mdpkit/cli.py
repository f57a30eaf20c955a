"""The ``mdpkit`` command line: parsing and wiring only; subcommands live in ``mdpkit.commands``."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from mdpkit import __version__
from mdpkit.errors import MDPKitError

__all__ = ["main", "build_parser"]

#: Subcommand modules under ``mdpkit.commands``, in the order ``mdpkit --help`` lists them.
COMMANDS: tuple[str, ...] = ("solve", "scaling", "irl", "learn", "lab", "pomdp")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mdpkit",
        description="Finite MDPs: solve, learn, POMDPs, inverse RL, and the lab report.",
    )
    parser.add_argument("--version", action="version", version=f"mdpkit {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"mdpkit.commands.{name}").register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``mdpkit`` with ``argv`` (default ``sys.argv[1:]``); return the exit status.

    Library errors (:class:`~mdpkit.errors.MDPKitError`) and unreadable files become one line
    on stderr and exit status 2; nothing prints a traceback.
    """
    try:
        parser = build_parser()
    except KeyboardInterrupt:
        print("mdpkit: interrupted", file=sys.stderr)
        return 130
    args = parser.parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except MDPKitError as exc:
        print(f"mdpkit {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        sys.stderr.close()
        return 141
    except OSError as exc:
        print(
            f"mdpkit {args.command}: error: {exc.strerror or exc}: {exc.filename or ''}".rstrip(
                ": "
            ),
            file=sys.stderr,
        )
        return 2
    except KeyboardInterrupt:
        print(f"mdpkit {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
