"""Sharded model folders: one ``.npz`` per contiguous block of states, plus a manifest.

Written by :func:`save_sharded` for models solved over MPI (:mod:`mdpkit.distributed`), where
each rank reads only the shards overlapping its own block of states. A folder holds

``manifest.json``
    ``format`` (``"mdpkit-shards"``), ``version`` (1), ``model_id`` (SHA-256 of the model's
    arrays), ``n_states``, ``n_actions``, ``gamma``, ``nnz``, ``action_labels`` and, per
    shard, ``file``, ``start``, ``stop``, ``nnz`` and ``bytes``. It is written last, so a
    folder without it is incomplete.
``shard-00000.npz`` ...
    ``model_id``, ``start``, ``stop``, the CSR arrays ``P_data``, ``P_indices``, ``P_indptr``
    of rows ``start*A .. stop*A - 1`` (global column indices), ``r`` ``(stop-start, A)`` and
    ``state_labels``.

Every file is written atomically. :func:`check_shards` refuses a folder whose manifest is
missing, whose shard is missing, truncated, replaced or from another model.
"""

from __future__ import annotations

import hashlib
import json
import os
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp

from mdpkit._typing import FloatArray
from mdpkit._util import atomic_write, atomic_write_text
from mdpkit._validate import boolean, integer, require_mdp
from mdpkit._validate import path as check_path
from mdpkit.errors import ParseError, ValidationError
from mdpkit.model import MDP

__all__ = ["ShardManifest", "check_shards", "load_sharded", "read_rows", "save_sharded"]

FORMAT = "mdpkit-shards"
VERSION = 1
MANIFEST = "manifest.json"
_READ_ERRORS = (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error)


@dataclass(frozen=True)
class ShardManifest:
    """The parsed ``manifest.json`` of a shard folder.

    Attributes
    ----------
    folder : Path
    model_id : str
    n_states, n_actions : int
    gamma : float
    action_labels : tuple of str
    files : tuple of str
        Shard file names, in state order.
    bounds : tuple of (int, int)
        ``(start, stop)`` of each shard.
    nbytes : tuple of int
        Size of each shard file.
    """

    folder: Path
    model_id: str
    n_states: int
    n_actions: int
    gamma: float
    action_labels: tuple[str, ...]
    files: tuple[str, ...]
    bounds: tuple[tuple[int, int], ...]
    nbytes: tuple[int, ...]


def model_id(mdp: MDP) -> str:
    """SHA-256 (hex, first 32 digits) of ``S, A, gamma, P`` (CSR arrays) and ``r``."""
    h = hashlib.sha256()
    h.update(np.array([mdp.n_states, mdp.n_actions], dtype=np.int64).tobytes())
    h.update(np.float64(mdp.gamma).tobytes())
    for arr in (mdp.P.indptr, mdp.P.indices, mdp.P.data, mdp.r):
        h.update(np.ascontiguousarray(arr).tobytes())
    return h.hexdigest()[:32]


def _saver(arrays: dict[str, Any]) -> Any:
    """Return a writer for :func:`~mdpkit._util.atomic_write` saving ``arrays`` as one ``.npz``."""
    return lambda fh: np.savez(fh, **arrays)


def _shard_name(i: int) -> str:
    return f"shard-{i:05d}.npz"


def save_sharded(
    mdp: MDP, folder: str | os.PathLike[str], n_shards: int, *, overwrite: bool = False
) -> Path:
    """Write ``mdp`` as ``n_shards`` contiguous blocks of states into ``folder``.

    Parameters
    ----------
    mdp : MDP
    folder : path
        Created if missing; it must be empty unless ``overwrite`` is set.
    n_shards : int
        Number of blocks, ``1 <= n_shards <= S``; sizes differ by at most one state. The
        number of MPI ranks reading the folder later need not be the same.
    overwrite : bool
        Replace an existing shard folder (its manifest is removed first, so an interrupted
        rewrite leaves a folder that readers refuse as incomplete).

    Returns
    -------
    Path
        The folder.

    Raises
    ------
    ValidationError
        For a bad ``n_shards``, or a non-empty ``folder`` without ``overwrite``.

    Examples
    --------
    >>> import tempfile, mdpkit
    >>> world = mdpkit.worlds.lab("stochastic")
    >>> with tempfile.TemporaryDirectory() as d:
    ...     back = load_sharded(save_sharded(world, d, 3))
    >>> back.n_states, float(abs(back.P - world.P).max())
    (16, 0.0)
    """
    from mdpkit.distributed.partition import block_offsets

    m = require_mdp(mdp)
    k = integer(n_shards, "n_shards", maximum=m.n_states)
    boolean(overwrite, "overwrite")
    path = check_path(folder, "folder")
    if path.exists() and not path.is_dir():
        raise ValidationError(f"folder {str(path)!r} exists and is not a folder")
    if path.is_dir() and any(path.iterdir()):
        if not overwrite:
            raise ValidationError(
                f"folder {str(path)!r} is not empty; pass overwrite=True to replace a shard folder"
            )
        if not (path / MANIFEST).is_file():
            raise ValidationError(f"folder {str(path)!r} is not a shard folder; not overwriting")
        (path / MANIFEST).unlink()
        for old in path.glob("shard-*.npz"):
            old.unlink()
    path.mkdir(parents=True, exist_ok=True)
    ident = model_id(m)
    offsets = block_offsets(m.n_states, k)
    A = m.n_actions
    entries = []
    for i in range(k):
        start, stop = int(offsets[i]), int(offsets[i + 1])
        rows = m.P[start * A : stop * A]
        arrays = {
            "model_id": np.array(ident),
            "start": np.array(start, dtype=np.int64),
            "stop": np.array(stop, dtype=np.int64),
            "P_data": np.asarray(rows.data),
            "P_indices": np.asarray(rows.indices),
            "P_indptr": np.asarray(rows.indptr),
            "r": np.asarray(m.r[start:stop]),
            "state_labels": np.array(list(m.state_labels[start:stop]), dtype=str),
        }
        target = atomic_write(path / _shard_name(i), _saver(arrays))
        entries.append(
            {
                "file": target.name,
                "start": start,
                "stop": stop,
                "nnz": int(rows.nnz),
                "bytes": target.stat().st_size,
            }
        )
    manifest = {
        "format": FORMAT,
        "version": VERSION,
        "model_id": ident,
        "n_states": m.n_states,
        "n_actions": A,
        "gamma": m.gamma,
        "nnz": m.nnz,
        "action_labels": list(m.action_labels),
        "shards": entries,
    }
    atomic_write_text(path / MANIFEST, json.dumps(manifest, indent=1) + "\n")
    return path


def read_manifest(folder: str | os.PathLike[str]) -> ShardManifest:
    """Parse ``folder/manifest.json`` (no shard is opened).

    Raises
    ------
    ParseError
        When the folder or its manifest is missing or malformed.
    """
    path = check_path(folder, "folder")
    name = str(path)
    if not path.is_dir():
        raise ParseError(f"{name}: no such shard folder")
    file = path / MANIFEST
    if not file.is_file():
        raise ParseError(
            f"{name}: no {MANIFEST} (not a shard folder, or save_sharded did not finish)"
        )
    try:
        data = json.loads(file.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ParseError(f"{file}: unreadable manifest ({exc})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ParseError(f"{file}: not an mdpkit shard manifest (format is not {FORMAT!r})")
    if data.get("version") != VERSION:
        raise ParseError(f"{file}: version is {data.get('version')!r}, expected {VERSION}")
    try:
        shards = data["shards"]
        man = ShardManifest(
            folder=path,
            model_id=str(data["model_id"]),
            n_states=int(data["n_states"]),
            n_actions=int(data["n_actions"]),
            gamma=float(data["gamma"]),
            action_labels=tuple(str(s) for s in data["action_labels"]),
            files=tuple(str(s["file"]) for s in shards),
            bounds=tuple((int(s["start"]), int(s["stop"])) for s in shards),
            nbytes=tuple(int(s["bytes"]) for s in shards),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise ParseError(f"{file}: malformed manifest ({type(exc).__name__}: {exc})") from None
    edges = [b for pair in man.bounds for b in pair]
    chained = all(man.bounds[i][1] == man.bounds[i + 1][0] for i in range(len(man.bounds) - 1))
    if not man.bounds or edges[0] != 0 or edges[-1] != man.n_states or not chained:
        raise ParseError(f"{file}: shard bounds do not cover states 0..{man.n_states - 1}")
    return man


def _open_shard(man: ShardManifest, i: int) -> Any:
    file = man.folder / man.files[i]
    if not file.is_file():
        raise ParseError(f"{file}: missing shard {i} of {len(man.files)} (incomplete folder)")
    size = file.stat().st_size
    if size != man.nbytes[i]:
        raise ParseError(
            f"{file}: {size} bytes, the manifest says {man.nbytes[i]} (truncated or replaced)"
        )
    try:
        archive = np.load(file, allow_pickle=False)
        ident = str(archive["model_id"])
        bounds = (int(archive["start"]), int(archive["stop"]))
    except _READ_ERRORS as exc:
        raise ParseError(f"{file}: not a readable shard ({type(exc).__name__}: {exc})") from None
    if ident != man.model_id:
        archive.close()
        raise ParseError(
            f"{file}: belongs to another model (model id {ident}, the manifest has {man.model_id})"
        )
    if bounds != man.bounds[i]:
        archive.close()
        raise ParseError(f"{file}: holds states {bounds}, the manifest says {man.bounds[i]}")
    return archive


def check_shards(folder: str | os.PathLike[str]) -> ShardManifest:
    """Refuse an incomplete or mixed shard folder before any solve starts.

    Opens every shard's zip directory and reads only its ``model_id`` and bounds (cost: a few
    small reads per shard, not the rows).

    Returns
    -------
    ShardManifest

    Raises
    ------
    ParseError
        ``path: ...`` naming the missing, truncated or foreign shard.
    """
    man = read_manifest(folder)
    for i in range(len(man.files)):
        _open_shard(man, i).close()
    return man


def read_rows(manifest: ShardManifest, start: int, stop: int) -> tuple[sp.csr_array, FloatArray]:
    """Rows of states ``start .. stop - 1`` as ``(P_block (n*A, S) CSR, r_block (n, A))``.

    Reads only the shards overlapping the range. Cost ``O(nnz)`` of those shards.
    """
    man = manifest
    A = man.n_actions
    parts_P, parts_r = [], []
    for i, (lo, hi) in enumerate(man.bounds):
        if hi <= start or lo >= stop:
            continue
        with _open_shard(man, i) as archive:
            try:
                rows = sp.csr_array(
                    (archive["P_data"], archive["P_indices"], archive["P_indptr"]),
                    shape=((hi - lo) * A, man.n_states),
                )
                r = archive["r"]
            except (*_READ_ERRORS, IndexError) as exc:
                raise ParseError(
                    f"{man.folder / man.files[i]}: corrupt shard arrays ({exc})"
                ) from None
        a, b = max(start, lo) - lo, min(stop, hi) - lo
        parts_P.append(rows[a * A : b * A])
        parts_r.append(np.asarray(r[a:b], dtype=np.float64))
    P = sp.csr_array(sp.vstack(parts_P, format="csr"))
    return P, np.concatenate(parts_r, axis=0)


def load_sharded(folder: str | os.PathLike[str]) -> MDP:
    """Load the whole model of a shard folder in one process (checked first, as by the ranks).

    Examples
    --------
    See :func:`save_sharded`.
    """
    man = check_shards(folder)
    P, r = read_rows(man, 0, man.n_states)
    labels: list[str] = []
    for i in range(len(man.files)):
        with _open_shard(man, i) as archive:
            labels += archive["state_labels"].tolist()
    return MDP(P, r, man.gamma, state_labels=labels, action_labels=man.action_labels)
