"""Helpers shared by the subcommands: world arguments, JSON output, plot files."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from mdpkit._util import to_jsonable
from mdpkit.errors import ValidationError
from mdpkit.model import MDP, POMDP
from mdpkit.worlds import LAB_WORLDS, lab

__all__ = ["add_world_argument", "load_world", "emit_json", "to_jsonable", "check_plot_path"]

MODEL_SUFFIXES = (".npz", ".mdp", ".pomdp")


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
