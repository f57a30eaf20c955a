"""The ``mdpkit`` command line: parsing and wiring only; subcommands live in ``mdpkit.commands``."""

from __future__ import annotations

import argparse
import errno
import importlib
import io
import os
import signal
import sys
import threading
from collections.abc import Iterable, Sequence

from mdpkit import __version__
from mdpkit.errors import MDPKitError

__all__ = ["COMMANDS", "build_parser", "main", "requested_command"]

#: Subcommand modules under ``mdpkit.commands``, in the order ``mdpkit --help`` lists them,
#: with their one-line summaries (``mdpkit --help`` prints them without importing a module;
#: each module's parser takes its ``help`` from here).
COMMANDS: dict[str, str] = {
    "solve": "solve a lab world or model file with any planner (--method)",
    "scaling": "time sequential tasks of length 1..K (assignment 1.3 f)",
    "irl": "recover a reward from a policy (LP) or from demonstrations (ML, MaxEnt)",
    "learn": "learn values or a policy from samples (TD(0), TD(λ), Q-learning, RTDP)",
    "lab": "run all 13 assignments of the lab and write one report (HTML, Markdown, JSON)",
    "pomdp": "evaluate a belief rule (MLS, QMDP, point-based) or an online planner on a POMDP",
}


def requested_command(argv: Sequence[str] | None) -> str | None:
    """The subcommand ``argv`` (default ``sys.argv[1:]``) names: its first word not an option."""
    words = list(sys.argv[1:] if argv is None else argv)
    word = next((w for w in words if not w.startswith("-")), None)
    return word if word in COMMANDS else None


def build_parser(commands: Iterable[str] | None = None) -> argparse.ArgumentParser:
    """Build the ``mdpkit`` parser; the subcommands in ``commands`` (default all) are complete.

    Only those modules of :data:`COMMANDS` are imported (with the libraries they need); the
    others are registered with their summary alone, which is all ``mdpkit --help`` prints.
    """
    parser = argparse.ArgumentParser(
        prog="mdpkit",
        description="Finite MDPs: solve, learn, POMDPs, inverse RL, and the lab report.",
    )
    parser.add_argument("--version", action="version", version=f"mdpkit {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    full = set(COMMANDS if commands is None else commands)
    for name, summary in COMMANDS.items():
        if name in full:
            importlib.import_module(f"mdpkit.commands.{name}").register(sub)
        else:
            sub.add_parser(name, help=summary)
    for command_parser in (parser, *sub.choices.values()):
        command_parser.exit_on_error = False
    return parser


def _usage_error(
    parser: argparse.ArgumentParser, argv: Sequence[str] | None, exc: argparse.ArgumentError
) -> int:
    """Report a bad option value: one line for a count (``--steps 1e30``), else argparse's usage.

    Returns exit status 2 (argparse's own path exits with 2 as well).
    """
    words = list(sys.argv[1:] if argv is None else argv)
    command = next((w for w in words if w in COMMANDS), None)
    target = parser
    if command is not None:
        for action in parser._subparsers._group_actions if parser._subparsers else ():
            target = getattr(action, "choices", {}).get(command, target)
    name = exc.argument_name or ""
    if name == "COMMAND":  # an unknown subcommand
        return _no_command(words)
    is_checked = any(
        getattr(action.type, "__name__", "") in ("count", "number")
        and name in action.option_strings
        for action in target._actions
    )
    if not is_checked:
        target.error(str(exc))
    print(f"mdpkit {command}: error: {name} {exc.message}", file=sys.stderr)
    return 2


def _no_command(words: Sequence[str]) -> int:
    """One line for a missing or unknown subcommand; returns exit status 2."""
    given = next((w for w in words if not w.startswith("-")), None)
    what = "no command given" if given is None else f"unknown command {given!r}"
    print(
        f"mdpkit: error: {what}; expected one of {', '.join(COMMANDS)} (mdpkit --help)",
        file=sys.stderr,
    )
    return 2


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``mdpkit`` with ``argv`` (default ``sys.argv[1:]``); return the exit status.

    Library errors (:class:`~mdpkit.errors.MDPKitError`), unreadable files, running out of
    memory and bad option values (``--steps 1e30``) become one line on stderr and exit
    status 2; Ctrl-C gives exit status 130 (a second Ctrl-C ends the process at once); a
    closed standard output gives one line and status 2 when the command writes to it; a
    pipe closed early (``mdpkit ... | head``) ends quietly with status 141; nothing prints
    a traceback.
    """
    interrupted = False

    def on_sigint(signum: int, frame: object) -> None:
        nonlocal interrupted
        if interrupted:  # a second Ctrl-C while the first is being handled
            os._exit(130)
        interrupted = True
        raise KeyboardInterrupt

    in_main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, on_sigint) if in_main_thread else None
    if previous is None:  # a handler set outside Python, or not the main thread
        previous = signal.default_int_handler
    stdout = sys.stdout
    if stdout is None:  # started with stdout closed (``>&-``): writing fails, with a message
        sys.stdout = _ClosedStream()
    try:
        status = _main(argv)
        sys.stdout.flush()  # a reader that went away is seen here, not at the exit
        return 130 if interrupted else status
    except BrokenPipeError:
        return _pipe_closed()
    except BaseException as exc:
        # An interrupt can surface as another error (an extension module's ImportError).
        if isinstance(exc, SystemExit) or not (interrupted or isinstance(exc, KeyboardInterrupt)):
            raise
        print("mdpkit: interrupted", file=sys.stderr)
        return 130
    finally:
        sys.stdout = stdout
        if in_main_thread:
            # Run as the command and interrupted: a Ctrl-C during the exit ends it with 130 too.
            keep = interrupted and argv is None
            signal.signal(signal.SIGINT, on_sigint if keep else previous)


class _ClosedStream(io.TextIOBase):
    """``sys.stdout`` when file descriptor 1 was closed: every write fails with ``EBADF``."""

    name = "<stdout>"

    def write(self, text: str) -> int:
        raise OSError(errno.EBADF, "standard output is closed", "<stdout>")


def _pipe_closed() -> int:
    """The reader of stdout went away: end quietly with 128 + SIGPIPE, as Unix tools do."""
    try:  # point stdout at /dev/null so that flushing it at exit fails no more
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):
        pass
    return 141


def _main(argv: Sequence[str] | None) -> int:
    """:func:`main` without the signal and stream handling."""
    try:
        parser = build_parser([requested_command(argv) or ""])
    except KeyboardInterrupt:
        print("mdpkit: interrupted", file=sys.stderr)
        return 130
    words = list(sys.argv[1:] if argv is None else argv)
    if not any(w in COMMANDS or w in ("-h", "--help", "--version") for w in words):
        return _no_command(words)
    try:
        args = parser.parse_args(argv)
    except argparse.ArgumentError as exc:
        return _usage_error(parser, argv, exc)
    try:
        return int(args.run(args) or 0)
    except MDPKitError as exc:
        one_line = " ".join(str(exc).split())
        print(f"mdpkit {args.command}: error: {one_line}", file=sys.stderr)
        return 2
    except MemoryError:
        print(
            f"mdpkit {args.command}: error: out of memory: the model or the run is too large "
            "for this machine",
            file=sys.stderr,
        )
        return 2
    except BrokenPipeError:
        return _pipe_closed()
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
