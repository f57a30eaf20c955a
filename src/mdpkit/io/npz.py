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
import math
import os
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from mdpkit._util import atomic_write
from mdpkit._validate import path as check_path
from mdpkit.errors import MDPKitError, ParseError, ValidationError
from mdpkit.model import MDP, POMDP, Grid, csr_from_arrays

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


#: Largest ratio of a member's uncompressed to compressed size accepted (deflate's own
#: ceiling is about 1032; a member claiming more is corrupt or hostile).
MAX_INFLATION = 1100
#: The compressed members of one archive may together expand to at most ``MAX_EXPANSION``
#: times the archive's size plus :data:`EXPANSION_ALLOWANCE` bytes. :func:`save` stores its
#: members uncompressed; a grid world compressed by ``numpy.savez_compressed`` expands about
#: 18 times (its labels and regular indices compress well), a random model 2 to 4 times.
MAX_EXPANSION = 64
EXPANSION_ALLOWANCE = 64 * 2**20


def _grid_value(arr: np.ndarray, name: str) -> Any:
    if arr.ndim == 0:
        return arr.item()
    if name == "cells" or arr.ndim > 1:
        return np.array(arr)
    return tuple(arr.tolist())


class Members:
    """The ``.npy`` members of an open ``.npz`` archive, each declared size checked first.

    Every read checks, before anything is inflated or allocated, that the member's header
    declares no Python objects, that ``prod(shape) * itemsize`` fits in the member's stored
    size, that the stored size fits in what its compressed bytes can expand to
    (:data:`MAX_INFLATION`), and, when the caller gives one, the shape it must have. On
    opening, the stored sizes of all compressed members together must fit in
    ``MAX_EXPANSION * archive size + EXPANSION_ALLOWANCE`` bytes. So a small file cannot make
    the reader allocate more than a small multiple of its own size. Errors are
    :class:`~mdpkit.errors.ParseError` naming the file (``name``) and the key; ``what`` says
    what the archive should be, for a missing key.
    """

    def __init__(
        self, zf: zipfile.ZipFile, name: str, archive_bytes: int, what: str = "an mdpkit model file"
    ) -> None:
        self.zf = zf
        self.name = name
        self.what = what
        self.keys = frozenset(n[:-4] for n in zf.namelist() if n.endswith(".npy"))
        inflated = sum(i.file_size for i in zf.infolist() if i.compress_type)
        limit = MAX_EXPANSION * archive_bytes + EXPANSION_ALLOWANCE
        if inflated > limit:
            raise ParseError(
                f"{name}: its compressed members expand to {inflated} bytes, more than "
                f"{MAX_EXPANSION} times the file's {archive_bytes} bytes plus "
                f"{EXPANSION_ALLOWANCE} (corrupt or hostile archive)"
            )

    def _info(self, key: str) -> zipfile.ZipInfo:
        if key not in self.keys:
            raise ParseError(f"{self.name}: missing key {key!r} (not {self.what}?)")
        return self.zf.getinfo(key + ".npy")

    def header(self, key: str) -> tuple[tuple[int, ...], np.dtype]:
        """The shape and dtype declared by member ``key``'s header, read without its data."""
        info = self._info(key)
        try:
            with self.zf.open(info) as fh:
                version = np.lib.format.read_magic(fh)
                if version == (1, 0):
                    shape, _, dtype = np.lib.format.read_array_header_1_0(fh)
                else:
                    shape, _, dtype = np.lib.format.read_array_header_2_0(fh)
        except _READ_ERRORS as exc:
            raise ParseError(f"{self.name}: cannot read key {key!r} ({exc})") from None
        if dtype.hasobject:
            raise ParseError(
                f"{self.name}: cannot read key {key!r} (it holds Python objects: pickles are "
                "refused)"
            )
        return tuple(int(n) for n in shape), dtype

    def get(self, key: str, shape: tuple[int, ...] | None = None) -> np.ndarray:
        """Member ``key``; with ``shape``, refused unless its header declares that shape."""
        info = self._info(key)
        declared_shape, dtype = self.header(key)
        if shape is not None and declared_shape != shape:
            raise ParseError(
                f"{self.name}: key {key!r} declares shape {declared_shape}, expected {shape}"
            )
        declared = math.prod(declared_shape) * dtype.itemsize
        limit = info.compress_size * (MAX_INFLATION if info.compress_type else 1)
        if declared > info.file_size or info.file_size > limit + 1024:
            raise ParseError(
                f"{self.name}: key {key!r} declares shape {declared_shape} ({declared} bytes) "
                f"but the archive holds {info.file_size} bytes for it (corrupt or truncated file)"
            )
        try:
            with self.zf.open(info) as fh:
                arr = np.lib.format.read_array(fh, allow_pickle=False)
        except _READ_ERRORS as exc:
            raise ParseError(f"{self.name}: cannot read key {key!r} ({exc})") from None
        return np.asarray(arr)

    def text(self, key: str) -> str:
        """Member ``key`` as one string."""
        arr = self.get(key) if self.header(key)[0] == () else None
        if arr is None or arr.dtype.kind != "U":
            raise ParseError(f"{self.name}: key {key!r} must be a string")
        return str(arr)

    def labels(self, key: str, n: int | None = None) -> tuple[str, ...]:
        """Member ``key`` as a tuple of strings (``n`` of them when given)."""
        arr = self.get(key, None if n is None else (n,))
        if arr.dtype.kind != "U" or arr.ndim != 1:
            raise ParseError(f"{self.name}: key {key!r} must be a 1-D array of strings")
        return tuple(arr.tolist())

    def integers(self, key: str, shape: tuple[int, ...] | None = None) -> np.ndarray:
        """Member ``key`` as a 1-D integer array (of ``shape`` when given); floats refused."""
        arr = self.get(key, shape)
        if arr.dtype.kind not in "iu" or arr.ndim != 1:
            raise ParseError(
                f"{self.name}: key {key!r} must be a 1-D integer array, got dtype {arr.dtype} "
                f"and shape {arr.shape}"
            )
        return arr

    def integer(self, key: str) -> int:
        """Member ``key`` as one integer."""
        if self.header(key)[0] != ():
            raise ParseError(f"{self.name}: key {key!r} must be one integer")
        arr = self.get(key)
        if arr.dtype.kind not in "iu":
            raise ParseError(f"{self.name}: key {key!r} must be one integer, got dtype {arr.dtype}")
        return int(arr)


def load(path: str | os.PathLike[str]) -> MDP | POMDP:
    """Load a model written by :func:`save` (no pickles: nothing is executed).

    Every member's declared size is checked against the file before it is read, index arrays
    must be integers, ``gamma`` a real number, and the arrays go through the model's own
    validation (CSR structure, row sums, geometry), so what loads is a valid model.

    Parameters
    ----------
    path : str or path-like
        The ``.npz`` file.

    Returns
    -------
    MDP or POMDP
        The model saved, grid geometry included.

    Raises
    ------
    ParseError
        ``path: ...`` when the file is missing, is not an ``.npz`` archive, lacks a key
        (the message names it), declares arrays larger than the file holds, or holds arrays
        that do not make a valid model.
    """
    name = os.fspath(check_path(path, "path"))
    if not Path(path).is_file():
        raise ParseError(f"{name}: no such file")
    try:
        with open(path, "rb") as fh:
            if fh.read(6) == np.lib.format.MAGIC_PREFIX:
                raise ParseError(f"{name}: not an mdpkit .npz model file (a single .npy array)")
        zf = zipfile.ZipFile(path)
    except _READ_ERRORS as exc:
        raise ParseError(f"{name}: not an mdpkit .npz model file ({exc})") from None
    with zf:
        archive = Members(zf, name, Path(path).stat().st_size)
        members, get, text, labels = archive.keys, archive.get, archive.text, archive.labels
        integers = archive.integers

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
        gamma = get("gamma")
        if gamma.shape != () or gamma.dtype.kind not in "iuf":
            raise ParseError(
                f"{name}: key 'gamma' must be one real number, got dtype {gamma.dtype} and "
                f"shape {gamma.shape}"
            )
        shape_arr = integers("P_shape")
        if shape_arr.shape != (2,):
            raise ParseError(f"{name}: key 'P_shape' must hold 2 integers, got {shape_arr.size}")
        shape = (int(shape_arr[0]), int(shape_arr[1]))
        try:
            P = csr_from_arrays(get("P_data"), integers("P_indices"), integers("P_indptr"), shape)
            geometry = None
            if "grid_layout" in members:
                fields: dict[str, Any] = {}
                for f in dataclasses.fields(Grid):
                    key = f"grid_{f.name}"
                    if key in members:
                        fields[f.name] = _grid_value(get(key), f.name)
                    elif f.default is dataclasses.MISSING:
                        get(key)
                geometry = Grid(**fields)
            mdp = MDP(
                P,
                get("r"),
                gamma.item(),
                state_labels=labels("state_labels"),
                action_labels=labels("action_labels"),
                geometry=geometry,
            )
            if kind == "MDP":
                return mdp
            return POMDP(
                mdp, get("O"), start=get("start"), observation_labels=labels("observation_labels")
            )
        except ParseError:
            raise
        except (MDPKitError, TypeError, ValueError, IndexError) as exc:
            raise ParseError(f"{name}: the stored arrays make no valid model: {exc}") from None
