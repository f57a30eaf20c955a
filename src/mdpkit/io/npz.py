"""Save and load models as ``.npz`` archives (NumPy's zip of ``.npy`` arrays, no pickles).

Keys of an archive written by :func:`save`:

``mdpkit_format`` (``"mdpkit-model"``), ``mdpkit_version`` (1), ``kind`` (``"MDP"`` or
``"POMDP"``); ``P_data``, ``P_indices``, ``P_indptr``, ``P_shape`` (the CSR arrays of
``P``, shape ``(S*A, S)``), ``r`` ``(S, A)``, ``gamma``, ``state_labels``,
``action_labels``; for a grid world ``grid_<field>`` for each field of
:class:`~mdpkit.model.Grid` (``layout``, ``cells``, ``n_stages``, ``stage_titles``, ...),
so a loaded world still plots; for a POMDP ``O`` ``(S, A, Z)``, ``start`` ``(S,)`` and
``observation_labels``. Labels are stored as fixed-width unicode arrays.
"""

from __future__ import annotations

import dataclasses
import os
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp

from mdpkit._util import atomic_write
from mdpkit.errors import MDPKitError, ParseError, ValidationError
from mdpkit.model import MDP, POMDP, Grid

__all__ = ["load", "save"]

_FORMAT = "mdpkit-model"
_VERSION = 1
_READ_ERRORS = (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error)


def _labels(labels: tuple[str, ...]) -> np.ndarray:
    return np.array(list(labels), dtype=str)


def _arrays(model: MDP | POMDP) -> dict[str, Any]:
    mdp = model.mdp if isinstance(model, POMDP) else model
    out: dict[str, Any] = {
        "mdpkit_format": np.array(_FORMAT),
        "mdpkit_version": np.array(_VERSION),
        "kind": np.array(type(model).__name__),
        "P_data": np.asarray(mdp.P.data),
        "P_indices": np.asarray(mdp.P.indices),
        "P_indptr": np.asarray(mdp.P.indptr),
        "P_shape": np.array(mdp.P.shape, dtype=np.int64),
        "r": np.asarray(mdp.r),
        "gamma": np.array(mdp.gamma),
        "state_labels": _labels(mdp.state_labels),
        "action_labels": _labels(mdp.action_labels),
    }
    if mdp.geometry is not None:
        for f in dataclasses.fields(Grid):
            value = getattr(mdp.geometry, f.name)
            out[f"grid_{f.name}"] = np.asarray(list(value) if isinstance(value, tuple) else value)
    if isinstance(model, POMDP):
        out["O"] = np.asarray(model.O)
        out["start"] = np.asarray(model.start)
        out["observation_labels"] = _labels(model.observation_labels)
    return out


def save(model: MDP | POMDP, path: str | os.PathLike[str]) -> Path:
    """Save an MDP or POMDP to ``path`` as an ``.npz`` archive, atomically.

    The path is used as given (no ``.npz`` suffix is added). Everything needed to rebuild
    the model exactly is stored (see the module docstring for the keys), including the
    grid geometry of a grid world.

    Returns
    -------
    Path
        The file written.

    Examples
    --------
    >>> import tempfile, pathlib, mdpkit
    >>> world = mdpkit.worlds.lab("stochastic")
    >>> with tempfile.TemporaryDirectory() as d:
    ...     back = load(save(world, pathlib.Path(d) / "w.npz"))
    >>> back.n_states, back.geometry.layout == world.geometry.layout
    (16, True)
    """
    if not isinstance(model, (MDP, POMDP)):
        raise ValidationError(f"model must be an mdpkit.MDP or POMDP, got {type(model).__name__}")
    arrays = _arrays(model)
    return atomic_write(path, lambda fh: np.savez(fh, **arrays))


def _grid_value(arr: np.ndarray, name: str) -> Any:
    if arr.ndim == 0:
        return arr.item()
    if name == "cells" or arr.ndim > 1:
        return np.array(arr, dtype=np.int64) if name == "cells" else np.array(arr)
    return tuple(arr.tolist())


def load(path: str | os.PathLike[str]) -> MDP | POMDP:
    """Load a model written by :func:`save` (``allow_pickle=False``: nothing is executed).

    Raises
    ------
    ParseError
        ``path: ...`` when the file is missing, is not an ``.npz`` archive, lacks a key
        (the message names it) or holds arrays that do not make a valid model.
    """
    name = os.fspath(path)
    if not Path(path).is_file():
        raise ParseError(f"{name}: no such file")
    try:
        archive = np.load(path, allow_pickle=False)
    except _READ_ERRORS as exc:
        raise ParseError(f"{name}: not an mdpkit .npz model file ({exc})") from None
    if not isinstance(archive, np.lib.npyio.NpzFile):
        raise ParseError(f"{name}: not an mdpkit .npz model file (a single .npy array)")
    with archive:
        def get(key: str) -> np.ndarray:
            if key not in archive.files:
                raise ParseError(f"{name}: missing key {key!r} (not an mdpkit model file?)")
            try:
                return archive[key]
            except _READ_ERRORS as exc:
                raise ParseError(f"{name}: cannot read key {key!r} ({exc})") from None

        def text(key: str) -> str:
            arr = get(key)
            if arr.dtype.kind != "U" or arr.ndim != 0:
                raise ParseError(f"{name}: key {key!r} must be a string")
            return str(arr)

        def labels(key: str) -> tuple[str, ...]:
            arr = get(key)
            if arr.dtype.kind != "U" or arr.ndim != 1:
                raise ParseError(f"{name}: key {key!r} must be a 1-D array of strings")
            return tuple(arr.tolist())

        if text("mdpkit_format") != _FORMAT:
            raise ParseError(f"{name}: not an mdpkit model file (mdpkit_format is wrong)")
        version = get("mdpkit_version")
        if version.shape != () or version.dtype.kind not in "iu" or int(version) != _VERSION:
            raise ParseError(
                f"{name}: mdpkit_version is {version!r}, expected {_VERSION} "
                "(written by another mdpkit version?)"
            )
        kind = text("kind")
        if kind not in ("MDP", "POMDP"):
            raise ParseError(f"{name}: kind is {kind!r}, expected 'MDP' or 'POMDP'")
        try:
            shape = tuple(int(n) for n in get("P_shape"))
            P = sp.csr_array((get("P_data"), get("P_indices"), get("P_indptr")), shape=shape)
            geometry = None
            if "grid_layout" in archive.files:
                fields: dict[str, Any] = {}
                for f in dataclasses.fields(Grid):
                    key = f"grid_{f.name}"
                    if key in archive.files:
                        fields[f.name] = _grid_value(get(key), f.name)
                    elif f.default is dataclasses.MISSING:
                        get(key)
                geometry = Grid(**fields)
            mdp = MDP(P, get("r"), float(get("gamma")), state_labels=labels("state_labels"),
                      action_labels=labels("action_labels"), geometry=geometry)
            if kind == "MDP":
                return mdp
            return POMDP(mdp, get("O"), start=get("start"),
                         observation_labels=labels("observation_labels"))
        except ParseError:
            raise
        except (MDPKitError, TypeError, ValueError, IndexError) as exc:
            raise ParseError(f"{name}: the stored arrays make no valid model: {exc}") from None
