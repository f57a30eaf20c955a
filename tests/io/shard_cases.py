"""Hostile shard folders, and a child process that reads each through every loader.

``python shard_cases.py OUT`` builds one folder per case under ``OUT`` (from
``worlds.lab("stochastic")``, 16 states, 5 actions, saved as 3 shards), reads each with
:func:`mdpkit.io.load_sharded`, :func:`mdpkit.distributed.from_shards` and
``mdpkit solve FOLDER --distributed`` (through ``main``), and writes what each raised to
``OUT/results-RANK.json``. Run under ``mpiexec -n N`` it does the same on every rank. A
crash (a heap corruption, an abort) kills this process, never the test that started it.

Importing this module (as the tests do, for :data:`CASES`) needs no MPI.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import shutil
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

SHARD = "shard-00001.npz"


def manifest(folder: Path) -> dict[str, Any]:
    """The folder's manifest as parsed JSON."""
    return json.loads((folder / "manifest.json").read_text())


def write_manifest(folder: Path, data: Any) -> None:
    """Replace the folder's manifest."""
    (folder / "manifest.json").write_text(json.dumps(data))


def rewrite_shard(
    folder: Path, edit: Callable[[dict[str, np.ndarray]], None], *, fix_sha: bool = True
) -> None:
    """Rewrite shard 1 with ``edit(arrays)``, keeping its model id.

    The manifest's byte count is fixed, and with ``fix_sha`` its SHA-256 too (as someone
    rewriting the manifest as well would do).
    """
    file = folder / SHARD
    with np.load(file) as z:
        arrays = {k: z[k] for k in z.files}
    edit(arrays)
    np.savez(file, **arrays)
    data = manifest(folder)
    data["shards"][1]["bytes"] = file.stat().st_size
    if fix_sha:
        data["shards"][1]["sha256"] = hashlib.sha256(file.read_bytes()).hexdigest()
    write_manifest(folder, data)


def _set(key: str, fn: Callable[[np.ndarray], Any]) -> Callable[[dict[str, np.ndarray]], None]:
    def edit(arrays: dict[str, np.ndarray]) -> None:
        arrays[key] = fn(arrays[key])

    return edit


def _indptr_past_end(ip: np.ndarray) -> np.ndarray:
    out = ip.copy()
    out[3] = out[-1] + 1000
    return out


def _poke(value: Any, at: int = 0) -> Callable[[np.ndarray], np.ndarray]:
    def fn(a: np.ndarray) -> np.ndarray:
        out = a.copy()
        out[at] = value
        return out

    return fn


def _drop(key: str) -> Callable[[dict[str, np.ndarray]], None]:
    def edit(arrays: dict[str, np.ndarray]) -> None:
        del arrays[key]

    return edit


def _shard_case(
    edit: Callable[[dict[str, np.ndarray]], None], fix_sha: bool = True
) -> Callable[[Path], None]:
    return lambda folder: rewrite_shard(folder, edit, fix_sha=fix_sha)


def _manifest_case(change: Callable[[dict[str, Any]], None]) -> Callable[[Path], None]:
    def build(folder: Path) -> None:
        data = manifest(folder)
        change(data)
        write_manifest(folder, data)

    return build


def _put(*path: Any) -> Callable[[dict[str, Any]], None]:
    *where, key, value = path

    def change(data: dict[str, Any]) -> None:
        node = data
        for k in where:
            node = node[k]
        node[key] = value

    return change


def _outside(folder: Path) -> Path:
    """A valid copy of shard 1 in a folder beside the shard folder."""
    out = folder.parent / f"{folder.name}-outside"
    out.mkdir(exist_ok=True)
    shutil.copy(folder / SHARD, out / "x.npz")
    return out / "x.npz"


def _link_out(target: str | None) -> Callable[[Path], None]:
    def build(folder: Path) -> None:
        dest = _outside(folder) if target is None else Path(target)
        (folder / SHARD).unlink()
        (folder / SHARD).symlink_to(dest)

    return build


def _fifo(folder: Path) -> None:
    (folder / SHARD).unlink()
    os.mkfifo(folder / SHARD)


def _path_out(folder: Path) -> None:
    _outside(folder)
    data = manifest(folder)
    data["shards"][1]["file"] = f"../{folder.name}-outside/x.npz"
    write_manifest(folder, data)


def _swap_manifest(folder: Path) -> None:
    (folder / "manifest.json").unlink()
    (folder / "manifest.json").symlink_to("/etc/passwd")


def _drop_sha(data: dict[str, Any]) -> None:
    del data["shards"][0]["sha256"]


def _manifest_text(text: str) -> Callable[[Path], None]:
    return lambda folder: (folder / "manifest.json").write_text(text)


def _huge_manifest(folder: Path) -> None:
    with open(folder / "manifest.json", "r+b") as fh:
        fh.truncate(65 * 2**20)  # sparse: no 65 MiB written


def _nnz_both(data: dict[str, Any]) -> None:
    data["shards"][1]["nnz"] += 1
    data["nnz"] += 1


def _shard_bytes(data: dict[str, Any]) -> None:
    data["shards"][1]["bytes"] += 1


def _version_one(data: dict[str, Any]) -> None:
    data["version"] = 1
    for e in data["shards"]:
        del e["sha256"]


#: name -> (how to spoil a fresh folder, regex every loader's message must match)
CASES: dict[str, tuple[Callable[[Path], None], str]] = {
    # the arrays of a shard, its SHA-256 fixed too (the manifest rewritten with it)
    "indptr_past_end": (
        _shard_case(_set("P_indptr", _indptr_past_end)),
        r"shard-00001\.npz: P\.indptr decreases at \[4\]",
    ),
    "indices_out_of_range": (
        _shard_case(_set("P_indices", _poke(16))),
        r"shard-00001\.npz: P\.indices\[0\] is 16, expected 0\.\.15",
    ),
    "indices_negative": (
        _shard_case(_set("P_indices", _poke(-3, 7))),
        r"shard-00001\.npz: P\.indices\[7\] is -3, expected 0\.\.15",
    ),
    "indices_float": (
        _shard_case(_set("P_indices", lambda a: a + 0.7)),
        r"shard-00001\.npz: key 'P_indices' must be a 1-D integer array, got dtype float64",
    ),
    "indptr_float": (
        _shard_case(_set("P_indptr", lambda a: a.astype(np.float64))),
        r"shard-00001\.npz: key 'P_indptr' must be a 1-D integer array",
    ),
    "data_complex": (
        _shard_case(_set("P_data", lambda a: a.astype(np.complex128))),
        r"shard-00001\.npz: P must be a numeric array of real numbers",
    ),
    "data_negative": (
        _shard_case(_set("P_data", _poke(-0.5))),
        r"P\[6, 0, \d+\] is -0\.5, expected >= 0",
    ),
    "rows_leak": (
        _shard_case(_set("P_data", lambda a: a * 0.95)),
        r"P\[6, 0, :\] sums to 0\.95, expected 1",
    ),
    "data_longer": (
        _shard_case(_set("P_data", lambda a: np.append(a, 0.5))),
        r"shard-00001\.npz: key 'P_data' declares shape \(\d+,\), the manifest implies",
    ),
    "state_labels_missing": (
        _shard_case(_drop("state_labels")),
        r"shard-00001\.npz: missing key 'state_labels'",
    ),
    "state_labels_short": (
        _shard_case(_set("state_labels", lambda a: a[:-1])),
        r"shard-00001\.npz: key 'state_labels' declares shape \(4,\), the manifest implies \(5,\)",
    ),
    "state_labels_numbers": (
        _shard_case(_set("state_labels", lambda a: np.arange(a.size))),
        r"shard-00001\.npz: key 'state_labels' must be a 1-D array of strings",
    ),
    "r_complex": (
        _shard_case(_set("r", lambda a: a.astype(np.complex128))),
        r"shard-00001\.npz: key 'r' must be a real array, got dtype complex128",
    ),
    "r_shape": (
        _shard_case(_set("r", lambda a: a[:, :2])),
        r"shard-00001\.npz: key 'r' declares shape \(5, 2\), the manifest implies \(5, 5\)",
    ),
    "r_nan": (_shard_case(_set("r", lambda a: a * np.nan)), r"r\[\d+, 0\] is nan"),
    "bounds_in_shard": (
        _shard_case(_set("start", lambda a: a + 1)),
        r"shard-00001\.npz: holds states \(7, 11\), the manifest says \(6, 11\)",
    ),
    "pickled_r": (
        _shard_case(_set("r", lambda a: np.array([{"x": 1}], dtype=object))),
        r"shard-00001\.npz: cannot read key 'r' \(it holds Python objects",
    ),
    # tampering without touching the manifest: same model id, same size
    "issue_reproduction": (
        _shard_case(_set("P_indptr", _indptr_past_end), fix_sha=False),
        r"shard-00001\.npz: SHA-256 [0-9a-f]{16}\.\.\. differs from the manifest's",
    ),
    "tampered_r": (
        _shard_case(_set("r", lambda a: a + 1000), fix_sha=False),
        r"shard-00001\.npz: SHA-256 .* \(corrupt, partly copied or replaced shard\)",
    ),
    "tampered_data_reversed": (
        _shard_case(_set("P_data", lambda a: a[::-1].copy()), fix_sha=False),
        r"shard-00001\.npz: SHA-256 .* differs",
    ),
    # the manifest
    "gamma_negative": (
        _manifest_case(_put("gamma", -0.5)),
        r"manifest\.json: gamma is -0\.5, expected 0 <= gamma < 1",
    ),
    "gamma_string": (
        _manifest_case(_put("gamma", "0.95")),
        r"manifest\.json: gamma must be a real number in \[0, 1\), got '0\.95'",
    ),
    "gamma_bool": (_manifest_case(_put("gamma", True)), r"gamma must be a real number"),
    "n_states_float": (
        _manifest_case(_put("n_states", 16.9)),
        r"manifest\.json: n_states must be an integer >= 1, got 16\.9",
    ),
    "n_states_string": (
        _manifest_case(_put("n_states", "16")),
        r"manifest\.json: n_states must be an integer >= 1, got '16'",
    ),
    "n_states_larger": (
        _manifest_case(_put("n_states", 17)),
        r"manifest\.json: shard bounds do not cover states 0\.\.16",
    ),
    "action_labels_string": (
        _manifest_case(_put("action_labels", "NSEWX")),
        r"manifest\.json: action_labels must be a list of strings, got 'NSEWX'",
    ),
    "action_labels_two": (
        _manifest_case(_put("action_labels", ["N", "S"])),
        r"manifest\.json: action_labels has 2 entries, expected n_actions = 5",
    ),
    "nnz_total": (
        _manifest_case(lambda d: d.update(nnz=d["nnz"] + 1)),
        r"manifest\.json: nnz is \d+, but the shards hold \d+",
    ),
    "nnz_shard": (
        _manifest_case(_nnz_both),
        r"shard-00001\.npz: key 'P_indices' declares shape \(\d+,\), the manifest implies",
    ),
    "nnz_float": (
        _manifest_case(_put("shards", 1, "nnz", 120.0)),
        r"manifest\.json: shards\[1\]\.nnz must be an integer",
    ),
    "bytes_wrong": (
        _manifest_case(_shard_bytes),
        r"shard-00001\.npz: \d+ bytes, the manifest says \d+ \(truncated or replaced\)",
    ),
    "sha256_not_hex": (
        _manifest_case(_put("shards", 1, "sha256", "z" * 64)),
        r"manifest\.json: shards\[1\]\.sha256 must be 64 lower-case hex digits",
    ),
    "model_id_number": (
        _manifest_case(_put("model_id", 12)),
        r"manifest\.json: model_id must be 32 lower-case hex digits, got 12",
    ),
    "unknown_key": (
        _manifest_case(_put("comment", "hi")),
        r"manifest\.json: malformed manifest \(missing keys \[\], unknown keys \['comment'\]\)",
    ),
    "shard_key_missing": (
        _manifest_case(_drop_sha),
        r"manifest\.json: shards\[0\] must hold the keys",
    ),
    "same_file_twice": (
        _manifest_case(_put("shards", 2, "file", "shard-00001.npz")),
        r"manifest\.json: two shards name the same file",
    ),
    "version_one": (
        _manifest_case(_version_one),
        r"manifest\.json: version is 1, expected 2; save the model again with save_sharded",
    ),
    "shards_not_list": (
        _manifest_case(_put("shards", {"file": "x"})),
        r"manifest\.json: shards must be a list of 1\.\.n_states = 16 entries",
    ),
    "nested_brackets": (
        _manifest_text("[" * 200_000),
        r"manifest\.json: unreadable manifest \(nested too deeply\)",
    ),
    "not_json": (_manifest_text("{"), r"manifest\.json: unreadable manifest"),
    "manifest_huge": (_huge_manifest, r"manifest\.json: larger than 67108864 bytes"),
    # files outside the folder
    "path_parent": (
        _path_out,
        r"shards\[1\]\.file is '\.\./.*-outside/x\.npz', expected a file name inside the folder",
    ),
    "path_etc_passwd": (
        _manifest_case(_put("shards", 1, "file", "../../../../../../etc/passwd")),
        r"shards\[1\]\.file is '\.\./\.\./\.\./\.\./\.\./\.\./etc/passwd', expected a file name",
    ),
    "path_absolute": (
        _manifest_case(_put("shards", 1, "file", "/etc/passwd")),
        r"shards\[1\]\.file is '/etc/passwd', expected a file name inside the folder",
    ),
    "link_out_valid_shard": (
        _link_out(None),
        r"shard-00001\.npz: a symbolic link out of the shard folder \(refused\)",
    ),
    "link_etc_passwd": (
        _link_out("/etc/passwd"),
        r"shard-00001\.npz: a symbolic link out of the shard folder \(refused\)$",
    ),
    "link_dev_zero": (
        _link_out("/dev/zero"),
        r"shard-00001\.npz: a symbolic link out of the shard folder",
    ),
    "manifest_link_out": (
        _swap_manifest,
        r"manifest\.json: a symbolic link out of the shard folder",
    ),
    "fifo": (_fifo, r"shard-00001\.npz: not a regular file \(FIFOs, devices and folders"),
    "folder_as_shard": (
        lambda f: (f / SHARD).unlink() or (f / SHARD).mkdir(),
        r"shard-00001\.npz: not a regular file",
    ),
}


def build(out: Path) -> None:
    """Write one spoiled folder per case under ``out``."""
    import mdpkit

    world = mdpkit.worlds.lab("stochastic")
    for name, (spoil, _) in CASES.items():
        folder = mdpkit.io.save_sharded(world, out / name, 3)
        spoil(folder)


def _message(fn: Callable[[], Any]) -> list[str] | None:
    from mdpkit.errors import MDPKitError

    try:
        fn()
    except MDPKitError as exc:
        return [type(exc).__name__, str(exc)]
    return None


def read_all(out: Path, cli: bool) -> None:
    """Read every case folder with every loader; write ``results-RANK.json``.

    Without mpi4py only :func:`mdpkit.io.load_sharded` runs.
    """
    import importlib.util

    import mdpkit

    with_mpi = importlib.util.find_spec("mpi4py") is not None
    rank, size = 0, 1
    if with_mpi:
        from mdpkit import distributed
        from mdpkit.cli import main

        rank, size = distributed.world().rank, distributed.world().size
    seen: dict[str, dict[str, Any]] = {}
    for name in CASES:
        folder = out / name
        got: dict[str, Any] = {}
        if size == 1:
            got["load_sharded"] = _message(lambda f=folder: mdpkit.io.load_sharded(f))
        if with_mpi:
            got["from_shards"] = _message(lambda f=folder: distributed.from_shards(f))
        if with_mpi and cli:
            err = io.StringIO()
            with contextlib.redirect_stderr(err):
                got["cli_status"] = main(["solve", str(folder), "--distributed"])
            got["cli_stderr"] = err.getvalue()
        seen[name] = got
    (out / f"results-{rank}.json").write_text(json.dumps(seen))


def _mutate(arrays: dict[str, np.ndarray], rng: np.random.Generator) -> str:
    """Spoil one array of a shard at random; say how."""
    key = str(rng.choice(["P_indptr", "P_indices", "P_data", "r", "start", "stop"]))
    arr = arrays[key]
    how = str(rng.choice(["poke", "float", "truncate", "extend", "shuffle"]))
    flat = arr.reshape(-1).astype(np.int64 if arr.dtype.kind in "iu" else arr.dtype)
    if how == "poke" and flat.size:
        flat[rng.integers(flat.size)] = rng.choice([-1, 0, 1, 15, 16, 2**31, 10**6])
        arrays[key] = flat.reshape(arr.shape)
    elif how == "float":
        arrays[key] = arr.astype(np.float64) + 0.5
    elif how == "truncate" and flat.size:
        arrays[key] = flat[:-1]
    elif how == "extend":
        arrays[key] = np.append(flat, flat[-1:])
    else:
        arrays[key] = rng.permutation(flat).reshape(arr.shape)
    return f"{key}:{how}"


def fuzz(out: Path, n: int, seed: int) -> None:
    """Spoil shard 1 ``n`` times (SHA-256 fixed); each read is a valid model or MDPKitError.

    Writes ``fuzz.json``: how many reads loaded, how many were refused, and any other
    outcome (there must be none).
    """
    import mdpkit
    from mdpkit import distributed
    from mdpkit.errors import MDPKitError

    world = mdpkit.worlds.lab("stochastic")
    rng = np.random.default_rng(seed)
    counts, other = {"loaded": 0, "refused": 0}, []
    for k in range(n):
        folder = mdpkit.io.save_sharded(world, out / "fuzz", 3, overwrite=True)
        label: list[str] = []

        def spoil(arrays: dict[str, np.ndarray], label: list[str] = label) -> None:
            label.append(_mutate(arrays, rng))

        rewrite_shard(folder, spoil)
        for read in (mdpkit.io.load_sharded, distributed.from_shards):
            try:
                read(folder)
                counts["loaded"] += 1
            except MDPKitError:
                counts["refused"] += 1
            except Exception as exc:
                other.append(f"{k} {label} {read.__name__}: {type(exc).__name__}: {exc}")
    (out / "fuzz.json").write_text(json.dumps({**counts, "other": other}))


if __name__ == "__main__":
    mode, folder = sys.argv[1], Path(sys.argv[2])
    if mode == "build":
        build(folder)
    elif mode == "fuzz":
        fuzz(folder, int(sys.argv[3]), int(sys.argv[4]))
    else:
        read_all(folder, cli=mode == "read-cli")
