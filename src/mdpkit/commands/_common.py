"""Helpers shared by the subcommands: world arguments, JSON output, plot files."""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections.abc import Callable
from decimal import Decimal
from pathlib import Path
from typing import Any

from mdpkit._util import to_jsonable
from mdpkit._validate import real
from mdpkit.errors import ValidationError
from mdpkit.model import MDP, POMDP
from mdpkit.worlds import LAB_WORLDS, lab

__all__ = [
    "MAX_COUNT",
    "MAX_SEED",
    "add_world_argument",
    "check_plot_path",
    "count",
    "emit_json",
    "labels",
    "load_world",
    "number",
    "to_jsonable",
]

MODEL_SUFFIXES = (".npz", ".mdp", ".pomdp")
#: Default upper bound of a count option: larger runs would take days, and the arrays sized
#: by the count (episodes, demonstrations, learning curves) would not fit in memory.
MAX_COUNT = 10**9
#: Largest seed: seeds are kept within a signed 64-bit integer.
MAX_SEED = 2**63 - 1
_WHOLE = re.compile(r"[0-9]+(?:_[0-9]+)*", re.ASCII)
_SCIENTIFIC = re.compile(r"[0-9]+(?:\.[0-9]+)?[eE]\+?[0-9]+", re.ASCII)


def count(minimum: int = 1, maximum: int = MAX_COUNT) -> Callable[[str], int]:
    """The argparse ``type`` of every count option (``--steps``, ``--episodes``, ``--demos``, ...).

    Accepts ASCII whole numbers, with ``_`` between digit groups (``2_000_000``), or in
    scientific notation when the value is whole (``2e6``); refuses everything else (``1.5``,
    ``²``, ``nan``) and any value outside ``minimum..maximum``, before the value can size an
    allocation. :func:`mdpkit.cli.main` prints the refusal as one line, e.g.
    ``mdpkit learn: error: --steps is 1e30, expected at most 1_000_000_000_000``, and
    returns exit status 2.

    Parameters
    ----------
    minimum, maximum : int
        The accepted range (inclusive).

    Returns
    -------
    callable
        ``parse(text) -> int``, raising ``argparse.ArgumentTypeError``.

    Examples
    --------
    >>> parse = count()
    >>> parse("2e6"), parse("2_000_000"), parse("17")
    (2000000, 2000000, 17)
    >>> parse("1e30")
    Traceback (most recent call last):
    ...
    argparse.ArgumentTypeError: is 1e30, expected at most 1_000_000_000
    """

    def parse(text: str) -> int:
        t = text.strip()
        shown = text if len(text) <= 40 else text[:37] + "..."
        digits = t[1:] if t[:1] == "-" else t
        if _WHOLE.fullmatch(digits) or _SCIENTIFIC.fullmatch(digits):
            value = Decimal(digits.replace("_", ""))
        else:
            raise argparse.ArgumentTypeError(
                f"{shown!r}: expected a whole number like 2000000, 2_000_000 or 2e6"
            )
        if t[:1] == "-":
            value = -value
        if value != value.to_integral_value():
            raise argparse.ArgumentTypeError(f"is {shown}, expected a whole number")
        if value < minimum:
            raise argparse.ArgumentTypeError(f"is {shown}, expected at least {minimum:_}")
        if value > maximum:
            raise argparse.ArgumentTypeError(f"is {shown}, expected at most {maximum:_}")
        return int(value)

    parse.__name__ = "count"
    return parse


def number(
    *, low: float | None = None, low_open: bool = False, high: float | None = None
) -> Callable[[str], float]:
    """The argparse ``type`` of every real-valued option (``--gap``, ``--max-seconds``, ...).

    A finite float within the bounds (checked by :func:`mdpkit._validate.real`);
    :func:`mdpkit.cli.main` prints a refusal as one line naming the option, e.g.
    ``mdpkit pomdp: error: --gap must be a finite number >= 0, got -1.0``.

    Examples
    --------
    >>> number(low=0)("0.5")
    0.5
    >>> number(low=0)("-1")
    Traceback (most recent call last):
    ...
    argparse.ArgumentTypeError: must be a finite number >= 0, got -1.0
    """

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            shown = text if len(text) <= 40 else text[:37] + "..."
            raise argparse.ArgumentTypeError(f"{shown!r}: expected a number") from None
        try:
            return real(value, "", low=low, low_open=low_open, high=high)
        except ValidationError as exc:
            raise argparse.ArgumentTypeError(str(exc).strip()) from None

    parse.__name__ = "number"
    return parse


def labels(text: str, option: str) -> list[int]:
    """Comma-separated 1-based labels (``"10,16"``) as 0-based indices (``[9, 15]``).

    Each label is read by the shared :func:`count` parser, so ``²`` or ``1.5`` are refused
    with the option named.
    """
    items = [t.strip() for t in text.split(",")]
    if not text.strip() or any(not t for t in items):
        raise ValidationError(
            f"{option} {text!r}: expected comma-separated state labels like 10,16"
        )
    parse = count(minimum=1)
    out = []
    for t in items:
        try:
            out.append(parse(t) - 1)
        except argparse.ArgumentTypeError:
            raise ValidationError(
                f"{option}: {t!r} is not a state label (whole numbers from 1)"
            ) from None
    return out


def add_world_argument(parser: argparse.ArgumentParser, *, default: str | None = None) -> None:
    parser.add_argument(
        "world",
        metavar="WORLD",
        nargs="?" if default is not None else None,
        default=default,
        help=f"a lab world ({', '.join(LAB_WORLDS)}) or a model file (.npz, .MDP, .POMDP)",
    )


def load_world(name: str) -> MDP:
    """A lab world by name, or an MDP read from a model file (``.npz``, ``.MDP``, ``.POMDP``)."""
    if name in LAB_WORLDS:
        return lab(name)
    path = Path(name)
    if path.suffix.lower() in MODEL_SUFFIXES:
        if not path.is_file():
            raise ValidationError(f"model file {name!r} does not exist")
        from mdpkit import io

        suffix = path.suffix.lower()
        if suffix == ".npz":
            model = io.load(path)
            return model.mdp if isinstance(model, POMDP) else model
        if suffix == ".mdp":
            return io.read_mdp(path)
        return io.read_pomdp(path).mdp
    raise ValidationError(
        f"unknown world {name!r}; valid worlds: {', '.join(LAB_WORLDS)} "
        "(or a path to a .npz, .MDP or .POMDP model file)"
    )


def emit_json(obj: Any) -> None:
    """Print one JSON object on stdout."""
    json.dump(to_jsonable(obj), sys.stdout, allow_nan=False)
    sys.stdout.write("\n")


def check_plot_path(path: str | None) -> Path | None:
    """Validate a ``--plot`` target before any work is done."""
    if path is None:
        return None
    p = Path(path)
    if p.suffix.lower() != ".png":
        raise ValidationError(f"--plot file must end in .png, got {path!r}")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise ValidationError(f"--plot folder {str(parent)!r} does not exist")
    return p
