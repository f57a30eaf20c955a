"""Sharded model folders: one ``.npz`` per contiguous block of states, plus a manifest.

Written by :func:`save_sharded` for models solved over MPI (:mod:`mdpkit.distributed`), where
each rank reads only the shards overlapping its own block of states. A folder holds

``manifest.json``
    ``format`` (``"mdpkit-shards"``), ``version`` (2), ``model_id`` (SHA-256 of the model's
    arrays, 32 hex digits), ``n_states``, ``n_actions``, ``gamma``, ``nnz``,
    ``action_labels`` and, per shard, ``file`` (a file name in the folder), ``start``,
    ``stop``, ``nnz``, ``bytes`` and ``sha256`` (of the whole shard file, 64 hex digits).
    It is written last, so a folder without it is incomplete.
``shard-00000.npz`` ...
    ``model_id``, ``start``, ``stop``, the CSR arrays ``P_data``, ``P_indices``, ``P_indptr``
    of rows ``start*A .. stop*A - 1`` (global column indices), ``r`` ``(stop-start, A)`` and
    ``state_labels``.

Every file is written atomically. Every reader (:func:`load_sharded` and
:func:`mdpkit.distributed.from_shards`, on one rank or many) goes through one loader with one
set of checks:

* the manifest (at most :data:`MAX_MANIFEST_BYTES`) is checked against one schema: types,
  ranges, labels per action, shards covering the states in order, ``nnz`` equal to the
  shards' sum; a shard ``file`` must be a plain name in the folder, and a symbolic link out
  of the folder, a FIFO or a device is refused without opening it or saying anything about
  its target;
* :func:`check_shards` (cheap) refuses a missing, truncated, replaced or foreign shard and
  one whose arrays' declared shapes disagree with the manifest;
* each shard read is hashed once and compared with the manifest's SHA-256, then its CSR
  arrays are checked as :func:`mdpkit.model.csr_from_arrays` checks every model (integer
  ``indptr``/``indices``, structure, indices in range) before scipy touches them, and the
  rows then go through the model invariants (finite, non-negative, rows summing to 1).

The SHA-256 catches corruption, partial copies and folders mixing two saves; it does not
guard against someone who rewrites the manifest as well (it is not a signature).
"""

from __future__ import annotations

import hashlib
import json
import os
import stat
import zipfile
import zlib
from dataclasses import dataclass
from io import BufferedReader
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import scipy.sparse as sp

from mdpkit._typing import FloatArray
from mdpkit._util import atomic_write, atomic_write_text, block_offsets
from mdpkit._validate import boolean, discount, integer, require_mdp
from mdpkit._validate import path as check_path
from mdpkit.errors import MDPKitError, ParseError, ValidationError
from mdpkit.io.npz import Members
from mdpkit.model import MDP, csr_from_arrays

__all__ = ["ShardManifest", "check_shards", "load_sharded", "read_rows", "save_sharded"]

FORMAT = "mdpkit-shards"
VERSION = 2
MANIFEST = "manifest.json"
#: Largest manifest read (about 150 bytes per shard: room for 400,000 shards).
MAX_MANIFEST_BYTES = 64 * 2**20
_READ_ERRORS = (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error)
_TOP_KEYS = frozenset(
    {"format", "version", "model_id", "n_states", "n_actions", "gamma", "nnz"}
    | {"action_labels", "shards"}
)
_SHARD_KEYS = frozenset({"file", "start", "stop", "nnz", "bytes", "sha256"})


@dataclass(frozen=True)
class ShardManifest:
    """The parsed and checked ``manifest.json`` of a shard folder.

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
    nnz : tuple of int
        Stored transitions of each shard.
    sha256 : tuple of str
        SHA-256 (hex) of each shard file.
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
    nnz: tuple[int, ...]
    sha256: tuple[str, ...]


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


def _file_sha256(fh: BufferedReader) -> str:
    """SHA-256 (hex) of an open file from its start, read in chunks (one pass)."""
    fh.seek(0)
    return hashlib.file_digest(fh, "sha256").hexdigest()


def _is_own_entry(path: Path) -> bool:
    """Whether ``path`` is a file :func:`save_sharded` writes.

    A shard, the manifest, or the temporary file of an interrupted atomic write of one.
    """
    name = path.name
    shard = name.startswith("shard-") and name.endswith(".npz") and name[6:-4].isdecimal()
    temp = name.startswith((".shard-", f".{MANIFEST}.")) and name.endswith(".tmp")
    return (shard or temp or name == MANIFEST) and path.is_file() and not path.is_symlink()


def _is_shard_archive(path: Path) -> bool:
    """Whether ``path``, if a shard or the manifest, is one of ours by its contents.

    A ``shard-*.npz`` must be a zip holding a ``model_id`` member, ``manifest.json`` a JSON
    object whose ``format`` is ``"mdpkit-shards"`` (any version).
    """
    try:
        if path.name.startswith("shard-"):
            with zipfile.ZipFile(path) as zf:
                return "model_id.npy" in zf.namelist()
        if path.name == MANIFEST:
            if path.stat().st_size > MAX_MANIFEST_BYTES:
                return False
            data = json.loads(path.read_text(encoding="utf-8"))
            return isinstance(data, dict) and data.get("format") == FORMAT
    except (*_READ_ERRORS, RecursionError):
        return False
    return True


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
        Replace an existing shard folder: one holding only the files this function writes
        (``manifest.json``, ``shard-NNNNN.npz`` archives, and the temporary files of an
        interrupted atomic write), so the folder of an interrupted save is replaced too.
        Its manifest is removed first, so an interrupted rewrite leaves a folder that
        readers refuse as incomplete.

    Returns
    -------
    Path
        The folder.

    Raises
    ------
    ValidationError
        For a bad ``n_shards``, a non-empty ``folder`` without ``overwrite``, or, with
        ``overwrite``, a folder holding anything else.

    Examples
    --------
    >>> import tempfile, mdpkit
    >>> world = mdpkit.worlds.lab("stochastic")
    >>> with tempfile.TemporaryDirectory() as d:
    ...     back = load_sharded(save_sharded(world, d, 3))
    >>> back.n_states, float(abs(back.P - world.P).max())
    (16, 0.0)
    """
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
        old = sorted(path.iterdir())
        if not all(_is_own_entry(p) for p in old) or not all(map(_is_shard_archive, old)):
            raise ValidationError(f"folder {str(path)!r} is not a shard folder; not overwriting")
        for p in sorted(old, key=lambda p: p.name != MANIFEST):  # the manifest first
            p.unlink()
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
        with open(target, "rb") as fh:
            digest = _file_sha256(fh)
        entries.append(
            {
                "file": target.name,
                "start": start,
                "stop": stop,
                "nnz": int(rows.nnz),
                "bytes": target.stat().st_size,
                "sha256": digest,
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


def _open_inside(folder: Path, name: str) -> BufferedReader:
    """Open ``folder/name`` for reading if it is a regular file inside ``folder``.

    A symbolic link is followed only when its target lies in ``folder`` itself; FIFOs,
    devices and folders are refused after an ``fstat`` of the opened descriptor (opened
    non-blocking, so a FIFO cannot hang the reader). Nothing about a target outside the
    folder is reported.

    Raises
    ------
    FileNotFoundError
        When there is no such file (the caller names what is missing).
    ParseError
        For a link out of the folder, a file that is not regular, or one that cannot be
        opened.
    """
    file = folder / name
    info = os.lstat(file)
    target = file
    flags = os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0)
    if stat.S_ISLNK(info.st_mode):
        real = Path(os.path.realpath(file))
        if real.parent != Path(os.path.realpath(folder)):
            raise ParseError(f"{file}: a symbolic link out of the shard folder (refused)")
        target, flags = real, flags | getattr(os, "O_NOFOLLOW", 0)
    try:
        fd = os.open(target, flags)
    except FileNotFoundError:
        raise
    except OSError as exc:
        raise ParseError(f"{file}: cannot be opened ({exc.strerror})") from None
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise ParseError(f"{file}: not a regular file (FIFOs, devices and folders are refused)")
    return os.fdopen(fd, "rb")


def _plain_name(name: Any) -> bool:
    """Whether ``name`` is a file name with no folder part (no path can leave the folder)."""
    return (
        isinstance(name, str)
        and 0 < len(name) <= 255
        and name not in (".", "..")
        and not any(c in name for c in "/\\\0")
        and not os.path.isabs(name)
    )


def _hex(value: Any, name: str, digits: int) -> str:
    if not isinstance(value, str) or len(value) != digits or set(value) - set("0123456789abcdef"):
        raise ValidationError(f"{name} must be {digits} lower-case hex digits, got {value!r:.80}")
    return value


def _entry(e: Any, i: int, S: int, A: int) -> tuple[str, int, int, int, int, str]:
    """One checked ``shards[i]`` entry: ``(file, start, stop, nnz, bytes, sha256)``."""
    where = f"shards[{i}]"
    if not isinstance(e, dict) or set(e) != _SHARD_KEYS:
        got = sorted(e) if isinstance(e, dict) else type(e).__name__
        raise ValidationError(f"{where} must hold the keys {sorted(_SHARD_KEYS)}, got {got}")
    if not _plain_name(e["file"]):
        raise ValidationError(
            f"{where}.file is {e['file']!r:.80}, expected a file name inside the folder "
            "(no folder part, not absolute)"
        )
    start = integer(e["start"], f"{where}.start", minimum=0, maximum=S - 1)
    stop = integer(e["stop"], f"{where}.stop", minimum=start + 1, maximum=S)
    rows = (stop - start) * A
    nnz = integer(e["nnz"], f"{where}.nnz", minimum=rows, maximum=rows * S)
    nbytes = integer(e["bytes"], f"{where}.bytes", minimum=1)
    return e["file"], start, stop, nnz, nbytes, _hex(e["sha256"], f"{where}.sha256", 64)


def _schema(data: Any, folder: Path) -> ShardManifest:
    """The manifest ``data`` (parsed JSON) checked against the one schema of version 2.

    Raises
    ------
    ValidationError
        Naming the field and the value (the caller adds the file name).
    """
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ValidationError(f"not an mdpkit shard manifest (format is not {FORMAT!r})")
    version = data.get("version")
    if type(version) is not int or version != VERSION:
        hint = "; save the model again with save_sharded" if version == 1 else ""
        raise ValidationError(f"version is {version!r:.40}, expected {VERSION}{hint}")
    if set(data) != _TOP_KEYS:
        missing, extra = sorted(_TOP_KEYS - set(data)), sorted(set(data) - _TOP_KEYS)
        raise ValidationError(f"malformed manifest (missing keys {missing}, unknown keys {extra})")
    S = integer(data["n_states"], "n_states")
    A = integer(data["n_actions"], "n_actions")
    gamma = discount(data["gamma"])
    labels = data["action_labels"]
    if not isinstance(labels, list) or not all(isinstance(s, str) for s in labels):
        raise ValidationError(f"action_labels must be a list of strings, got {labels!r:.80}")
    if len(labels) != A:
        raise ValidationError(f"action_labels has {len(labels)} entries, expected n_actions = {A}")
    shards = data["shards"]
    if not isinstance(shards, list) or not 1 <= len(shards) <= S:
        raise ValidationError(f"shards must be a list of 1..n_states = {S} entries")
    entries = [_entry(e, i, S, A) for i, e in enumerate(shards)]
    files = tuple(e[0] for e in entries)
    if len(set(files)) != len(files) or MANIFEST in files:
        raise ValidationError("two shards name the same file (or the manifest)")
    bounds = tuple((e[1], e[2]) for e in entries)
    chained = all(bounds[k][1] == bounds[k + 1][0] for k in range(len(bounds) - 1))
    if bounds[0][0] != 0 or bounds[-1][1] != S or not chained:
        raise ValidationError(f"shard bounds do not cover states 0..{S - 1}")
    nnz = integer(data["nnz"], "nnz", minimum=0)
    if nnz != sum(e[3] for e in entries):
        raise ValidationError(f"nnz is {nnz}, but the shards hold {sum(e[3] for e in entries)}")
    return ShardManifest(
        folder=folder,
        model_id=_hex(data["model_id"], "model_id", 32),
        n_states=S,
        n_actions=A,
        gamma=gamma,
        action_labels=tuple(labels),
        files=files,
        bounds=bounds,
        nbytes=tuple(e[4] for e in entries),
        nnz=tuple(e[3] for e in entries),
        sha256=tuple(e[5] for e in entries),
    )


def read_manifest(folder: str | os.PathLike[str]) -> ShardManifest:
    """Parse and check ``folder/manifest.json`` (no shard is opened).

    Raises
    ------
    ParseError
        When the folder or its manifest is missing, larger than :data:`MAX_MANIFEST_BYTES`,
        not JSON, or breaks the schema (the message names the field and its value).
    """
    path = check_path(folder, "folder")
    name = str(path)
    if not path.is_dir():
        raise ParseError(f"{name}: no such shard folder")
    file = path / MANIFEST
    try:
        with _open_inside(path, MANIFEST) as fh:
            text = fh.read(MAX_MANIFEST_BYTES + 1)
    except FileNotFoundError:
        raise ParseError(
            f"{name}: no {MANIFEST} (not a shard folder, or save_sharded did not finish)"
        ) from None
    except OSError as exc:
        raise ParseError(f"{file}: unreadable manifest ({exc.strerror})") from None
    if len(text) > MAX_MANIFEST_BYTES:
        raise ParseError(f"{file}: larger than {MAX_MANIFEST_BYTES} bytes (not a manifest)")
    try:
        data = json.loads(text.decode("utf-8"))
    except (ValueError, RecursionError) as exc:
        why = "nested too deeply" if isinstance(exc, RecursionError) else str(exc)
        raise ParseError(f"{file}: unreadable manifest ({why})") from None
    try:
        return _schema(data, path)
    except ValidationError as exc:
        raise ParseError(f"{file}: {exc}") from None


class _Shard(NamedTuple):
    P: sp.csr_array
    r: FloatArray
    state_labels: tuple[str, ...]


def _open_file(man: ShardManifest, i: int) -> BufferedReader:
    file = man.folder / man.files[i]
    try:
        fh = _open_inside(man.folder, man.files[i])
    except FileNotFoundError:
        raise ParseError(
            f"{file}: missing shard {i} of {len(man.files)} (incomplete folder)"
        ) from None
    size = os.fstat(fh.fileno()).st_size
    if size != man.nbytes[i]:
        fh.close()
        raise ParseError(
            f"{file}: {size} bytes, the manifest says {man.nbytes[i]} (truncated or replaced)"
        )
    return fh


def _members(man: ShardManifest, i: int, fh: BufferedReader) -> Members:
    """The shard's members, its id, bounds and declared shapes checked against the manifest."""
    file = man.folder / man.files[i]
    lo, hi = man.bounds[i]
    n, A, nnz = hi - lo, man.n_actions, man.nnz[i]
    try:
        members = Members(zipfile.ZipFile(fh), str(file), man.nbytes[i], "an mdpkit shard")
        ident = members.text("model_id")
        bounds = (members.integer("start"), members.integer("stop"))
    except ParseError:
        raise
    except _READ_ERRORS as exc:
        raise ParseError(f"{file}: not a readable shard ({type(exc).__name__}: {exc})") from None
    if ident != man.model_id:
        raise ParseError(
            f"{file}: belongs to another model (model id {ident:.40}, the manifest has "
            f"{man.model_id})"
        )
    if bounds != man.bounds[i]:
        raise ParseError(f"{file}: holds states {bounds}, the manifest says {man.bounds[i]}")
    shapes = {
        "P_indptr": (n * A + 1,),
        "P_indices": (nnz,),
        "P_data": (nnz,),
        "r": (n, A),
        "state_labels": (n,),
    }
    for key, shape in shapes.items():
        declared = members.header(key)[0]
        if declared != shape:
            raise ParseError(
                f"{file}: key {key!r} declares shape {declared}, the manifest implies {shape}"
            )
    return members


def _read_shard(man: ShardManifest, i: int) -> _Shard:
    """Shard ``i``: hashed and compared with the manifest, then every array checked.

    Cost: one read of the file for its SHA-256, one for its arrays, ``O(rows + nnz)`` checks.
    """
    file = man.folder / man.files[i]
    lo, hi = man.bounds[i]
    with _open_file(man, i) as fh:
        try:
            digest = _file_sha256(fh)
        except OSError as exc:
            raise ParseError(f"{file}: unreadable shard ({exc.strerror})") from None
        if digest != man.sha256[i]:
            raise ParseError(
                f"{file}: SHA-256 {digest[:16]}... differs from the manifest's "
                f"{man.sha256[i][:16]}... (corrupt, partly copied or replaced shard)"
            )
        fh.seek(0)
        members = _members(man, i, fh)
        r = members.get("r")
        if r.dtype.kind not in "iuf":
            raise ParseError(f"{file}: key 'r' must be a real array, got dtype {r.dtype}")
        labels = members.labels("state_labels")
        try:
            P = csr_from_arrays(
                members.get("P_data"),
                members.integers("P_indices"),
                members.integers("P_indptr"),
                ((hi - lo) * man.n_actions, man.n_states),
            )
        except ValidationError as exc:
            raise ParseError(f"{file}: {exc}") from None
    return _Shard(P, np.asarray(r, dtype=np.float64), labels)


def check_shards(folder: str | os.PathLike[str]) -> ShardManifest:
    """Refuse an incomplete or mixed shard folder before any solve starts.

    Checks the manifest, then opens every shard's zip directory and reads only its
    ``model_id``, bounds and the declared shapes of its arrays (cost: a few small reads per
    shard, not the rows). The rows' own checks, SHA-256 included, run as they are read
    (:func:`read_rows`).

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
        with _open_file(man, i) as fh:
            _members(man, i, fh)
    return man


def read_rows(manifest: ShardManifest, start: int, stop: int) -> tuple[sp.csr_array, FloatArray]:
    """Rows of states ``start .. stop - 1`` as ``(P_block (n*A, S) CSR, r_block (n, A))``.

    Reads only the shards overlapping the range, each checked as it is read (SHA-256, CSR
    structure, shapes; see the module docstring). Cost ``O(nnz)`` of those shards.

    Raises
    ------
    ParseError
        Naming the shard that fails a check.
    """
    man = manifest
    a = integer(start, "start", minimum=0, maximum=man.n_states - 1)
    b = integer(stop, "stop", minimum=a + 1, maximum=man.n_states)
    A = man.n_actions
    parts_P, parts_r = [], []
    for i, (lo, hi) in enumerate(man.bounds):
        if hi <= a or lo >= b:
            continue
        shard = _read_shard(man, i)
        x, y = max(a, lo) - lo, min(b, hi) - lo
        parts_P.append(shard.P[x * A : y * A])
        parts_r.append(shard.r[x:y])
    P = sp.csr_array(sp.vstack(parts_P, format="csr"))
    return P, np.concatenate(parts_r, axis=0)


def load_sharded(folder: str | os.PathLike[str]) -> MDP:
    """Load the whole model of a shard folder in one process, checked as the ranks check it.

    Returns
    -------
    MDP

    Raises
    ------
    ParseError
        When the folder fails a check (see the module docstring) or its rows make no valid
        model.

    Examples
    --------
    See :func:`save_sharded`.
    """
    man = check_shards(folder)
    shards = [_read_shard(man, i) for i in range(len(man.files))]
    P = sp.csr_array(sp.vstack([s.P for s in shards], format="csr"))
    r = np.concatenate([s.r for s in shards], axis=0)
    labels = [label for s in shards for label in s.state_labels]
    del shards
    try:
        return MDP._adopt(P, r, man.gamma, state_labels=labels, action_labels=man.action_labels)
    except MDPKitError as exc:
        raise ParseError(f"{man.folder}: the shards make no valid model: {exc}") from None
