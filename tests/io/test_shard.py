"""Sharded model folders: round trip, and every way a folder is refused."""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

import mdpkit
from mdpkit.errors import ParseError, ValidationError
from mdpkit.io import load_sharded, save_sharded
from mdpkit.io.shard import check_shards, read_manifest, read_rows


@pytest.fixture
def world() -> mdpkit.MDP:
    """Build a small grid world with an obstacle and a puddle."""
    return mdpkit.worlds.grid(["...#", ".~..", "#..G"], gamma=0.9)


def same(a: mdpkit.MDP, b: mdpkit.MDP) -> bool:
    """Whether two models hold identical arrays and labels."""
    return (
        a.P.shape == b.P.shape
        and np.array_equal(a.P.indptr, b.P.indptr)
        and np.array_equal(a.P.indices, b.P.indices)
        and np.array_equal(a.P.data, b.P.data)
        and np.array_equal(a.r, b.r)
        and a.gamma == b.gamma
        and a.state_labels == b.state_labels
        and a.action_labels == b.action_labels
    )


@pytest.mark.parametrize("n_shards", [1, 2, 4, 10])
def test_round_trip(world, tmp_path, n_shards):  # type: ignore[no-untyped-def]
    """save_sharded then load_sharded gives the same model for any shard count."""
    folder = save_sharded(world, tmp_path / "m", n_shards)
    assert same(load_sharded(folder), world)
    man = read_manifest(folder)
    assert len(man.files) == n_shards and man.n_states == world.n_states == 10
    sizes = [b - a for a, b in man.bounds]
    assert max(sizes) - min(sizes) <= 1


def test_read_rows_crosses_shards(world, tmp_path):  # type: ignore[no-untyped-def]
    """Rows spanning several shards are read exactly."""
    man = check_shards(save_sharded(world, tmp_path / "m", 4))
    P, r = read_rows(man, 2, 7)
    A = world.n_actions
    assert abs(P - world.P[2 * A : 7 * A]).max() == 0
    np.testing.assert_array_equal(r, world.r[2:7])


def test_non_empty_folder_and_overwrite(world, tmp_path):  # type: ignore[no-untyped-def]
    """A non-empty folder needs overwrite=True, and only a shard folder is replaced."""
    save_sharded(world, tmp_path / "m", 3)
    with pytest.raises(ValidationError, match="is not empty; pass overwrite=True"):
        save_sharded(world, tmp_path / "m", 2)
    other = world.with_gamma(0.5)
    save_sharded(other, tmp_path / "m", 2, overwrite=True)
    assert load_sharded(tmp_path / "m").gamma == 0.5
    assert len(list((tmp_path / "m").glob("shard-*.npz"))) == 2
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "notes.txt").write_text("mine")
    with pytest.raises(ValidationError, match="is not a shard folder; not overwriting"):
        save_sharded(world, tmp_path / "junk", 2, overwrite=True)


@pytest.mark.parametrize("bad", [0, 11, 2.0, True])
def test_bad_n_shards(world, tmp_path, bad):  # type: ignore[no-untyped-def]
    """n_shards must be an integer in 1..S."""
    with pytest.raises(ValidationError, match="n_shards must be an integer in 1..10"):
        save_sharded(world, tmp_path / "m", bad)


def test_missing_manifest(world, tmp_path):  # type: ignore[no-untyped-def]
    """A folder without a manifest is incomplete."""
    save_sharded(world, tmp_path / "m", 2)
    (tmp_path / "m" / "manifest.json").unlink()
    with pytest.raises(ParseError, match="no manifest.json .*save_sharded did not finish"):
        check_shards(tmp_path / "m")
    with pytest.raises(ParseError, match="no such shard folder"):
        check_shards(tmp_path / "nowhere")


def test_missing_and_truncated_shard(world, tmp_path):  # type: ignore[no-untyped-def]
    """A truncated or missing shard is refused."""
    folder = save_sharded(world, tmp_path / "m", 3)
    data = (folder / "shard-00001.npz").read_bytes()
    (folder / "shard-00001.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(ParseError, match=r"shard-00001.npz: \d+ bytes, the manifest says \d+"):
        check_shards(folder)
    (folder / "shard-00001.npz").unlink()
    with pytest.raises(ParseError, match="missing shard 1 of 3 .incomplete folder."):
        load_sharded(folder)


def test_foreign_shard(world, tmp_path):  # type: ignore[no-untyped-def]
    """A shard of another model is refused even with a consistent size."""
    mine = save_sharded(world, tmp_path / "a", 2)
    theirs = save_sharded(world.with_reward(world.r + 1.0), tmp_path / "b", 2)
    shutil.copy(theirs / "shard-00000.npz", mine / "shard-00000.npz")
    manifest = json.loads((mine / "manifest.json").read_text())
    manifest["shards"][0]["bytes"] = (mine / "shard-00000.npz").stat().st_size
    (mine / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ParseError, match="shard-00000.npz: belongs to another model"):
        check_shards(mine)


def test_manifest_errors(world, tmp_path):  # type: ignore[no-untyped-def]
    """Malformed manifests are refused with the reason."""
    folder = save_sharded(world, tmp_path / "m", 2)
    manifest = json.loads((folder / "manifest.json").read_text())
    manifest["shards"][1]["start"] = 6
    (folder / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ParseError, match="shard bounds do not cover states 0..9"):
        read_manifest(folder)
    (folder / "manifest.json").write_text(json.dumps({"format": "other"}))
    with pytest.raises(ParseError, match="not an mdpkit shard manifest"):
        read_manifest(folder)
    (folder / "manifest.json").write_text("{")
    with pytest.raises(ParseError, match="unreadable manifest"):
        read_manifest(folder)


CASES_SCRIPT = Path(__file__).with_name("shard_cases.py")


def _cases():  # type: ignore[no-untyped-def]
    spec = importlib.util.spec_from_file_location("shard_cases", CASES_SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


CASES = _cases().CASES


def _child(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, PYTHONWARNINGS="ignore", NUMBA_NUM_THREADS="1")
    return subprocess.run(
        [sys.executable, *args], capture_output=True, text=True, timeout=timeout, env=env
    )


@pytest.fixture(scope="module")
def hostile(tmp_path_factory):  # type: ignore[no-untyped-def]
    """Every hostile folder, read by every loader in one child process (a crash fails here)."""
    out = tmp_path_factory.mktemp("hostile")
    built = _child(str(CASES_SCRIPT), "build", str(out))
    assert built.returncode == 0, built.stderr[-3000:]
    done = _child(str(CASES_SCRIPT), "read-cli", str(out))
    # a heap corruption aborts the child (status -6) instead of raising MDPKitError
    assert done.returncode == 0, f"status {done.returncode}: {done.stderr[-3000:]}"
    return json.loads((out / "results-0.json").read_text())


@pytest.mark.parametrize("name", sorted(CASES))
def test_every_loader_refuses_a_hostile_folder_cleanly(hostile, name):  # type: ignore[no-untyped-def]
    """load_sharded, from_shards and ``mdpkit solve --distributed`` give the same clean error."""
    pattern = CASES[name][1]
    got = hostile[name]
    kind, message = got["load_sharded"]
    assert kind == "ParseError" and re.search(pattern, message), message
    if "from_shards" in got:
        assert got["from_shards"] is not None and re.search(pattern, got["from_shards"][1])
        lines = got["cli_stderr"].splitlines()
        assert got["cli_status"] == 2 and len(lines) == 1, got["cli_stderr"]
        assert lines[0].startswith("mdpkit solve: error: ") and re.search(pattern, lines[0])


@pytest.mark.parametrize("name", ["path_etc_passwd", "path_absolute", "link_etc_passwd"])
def test_nothing_is_said_about_files_outside_the_folder(hostile, name):  # type: ignore[no-untyped-def]
    """The error for a path or link out of the folder tells nothing about its target."""
    size = os.stat("/etc/passwd").st_size
    for key in ("load_sharded", "from_shards"):
        if key in hostile[name]:
            text = hostile[name][key][1].split(": ", 1)[1]  # after the file's own name
            assert str(size) not in text and "bytes" not in text and "root" not in text


def test_manifest_records_each_shards_sha256(world, tmp_path):  # type: ignore[no-untyped-def]
    """Each shard's SHA-256 is in the manifest, and one changed byte is refused by name."""
    folder = save_sharded(world, tmp_path / "m", 3)
    manifest = json.loads((folder / "manifest.json").read_text())
    for entry in manifest["shards"]:
        assert entry["sha256"] == hashlib.sha256((folder / entry["file"]).read_bytes()).hexdigest()
    man = read_manifest(folder)
    assert man.sha256 == tuple(e["sha256"] for e in manifest["shards"])
    assert sum(man.nnz) == manifest["nnz"] == world.nnz
    data = bytearray((folder / "shard-00002.npz").read_bytes())
    data[10] ^= 1  # one bit of the first member's time stamp: no zip CRC covers it
    (folder / "shard-00002.npz").write_bytes(bytes(data))
    check_shards(folder)  # the cheap check reads ids and headers only
    with pytest.raises(ParseError, match=r"shard-00002\.npz: SHA-256 [0-9a-f]{16}\.\.\. differs"):
        load_sharded(folder)
    with pytest.raises(ParseError, match=r"shard-00002\.npz: SHA-256"):
        read_rows(man, 9, 10)
    P, r = read_rows(man, 0, 4)  # shards 0 and 1 are intact and still read
    np.testing.assert_array_equal(r, world.r[:4])


def test_read_rows_range(world, tmp_path):  # type: ignore[no-untyped-def]
    """read_rows refuses a range outside the model."""
    man = check_shards(save_sharded(world, tmp_path / "m", 2))
    with pytest.raises(ValidationError, match="stop must be an integer in 4..10, got 11"):
        read_rows(man, 3, 11)
    with pytest.raises(ValidationError, match="start must be an integer in 0..9, got 2.0"):
        read_rows(man, 2.0, 5)


_KILLED_SAVE = """
import os, signal, sys
import numpy as np
import mdpkit
from mdpkit.io import shard

def saver(arrays):
    def write(fh):
        if int(arrays["start"]) > 0:  # the second shard: half written, then killed
            fh.write(b"PK\\x03\\x04 half a shard")
            fh.flush()
            os.kill(os.getpid(), signal.SIGKILL)
        np.savez(fh, **arrays)
    return write

shard._saver = saver
world = mdpkit.worlds.grid(["...#", ".~..", "#..G"], gamma=0.5)
shard.save_sharded(world, sys.argv[1], 3, overwrite=True)
"""


def test_interrupted_overwrite_is_recovered(world, tmp_path):  # type: ignore[no-untyped-def]
    """A save_sharded(overwrite=True) killed by SIGKILL leaves a folder the next one replaces."""
    folder = save_sharded(world, tmp_path / "m", 2)
    done = _child("-c", _KILLED_SAVE, str(folder))
    assert done.returncode == -signal.SIGKILL, done.stderr[-2000:]
    left = sorted(p.name for p in folder.iterdir())
    assert "manifest.json" not in left and "shard-00000.npz" in left
    assert any(n.startswith(".shard-00001.npz.") and n.endswith(".tmp") for n in left), left
    with pytest.raises(ParseError, match="no manifest.json"):
        load_sharded(folder)
    save_sharded(world, folder, 3, overwrite=True)
    assert same(load_sharded(folder), world)
    assert sorted(p.name for p in folder.iterdir()) == [
        "manifest.json",
        "shard-00000.npz",
        "shard-00001.npz",
        "shard-00002.npz",
    ]


def test_overwrite_replaces_only_its_own_files(world, tmp_path):  # type: ignore[no-untyped-def]
    """A folder holding anything save_sharded does not write is never replaced."""
    folder = save_sharded(world, tmp_path / "m", 2)
    (folder / "manifest.json").unlink()
    (folder / "notes.txt").write_text("mine")
    with pytest.raises(ValidationError, match="is not a shard folder; not overwriting"):
        save_sharded(world, folder, 2, overwrite=True)
    assert (folder / "notes.txt").read_text() == "mine"
    (folder / "notes.txt").unlink()
    (folder / "shard-00000.npz").unlink()
    (folder / "shard-00000.npz").symlink_to(tmp_path / "elsewhere.npz")
    with pytest.raises(ValidationError, match="is not a shard folder"):
        save_sharded(world, folder, 2, overwrite=True)
    (folder / "shard-00000.npz").unlink()
    (folder / "shard-00000.npz").write_text("not a zip")
    with pytest.raises(ValidationError, match="is not a shard folder"):
        save_sharded(world, folder, 2, overwrite=True)
    with zipfile.ZipFile(folder / "shard-00000.npz", "w") as zf:
        zf.writestr("other.npy", b"")
    with pytest.raises(ValidationError, match="is not a shard folder"):
        save_sharded(world, folder, 2, overwrite=True)
    (folder / "shard-00000.npz").unlink()
    (folder / "manifest.json").write_text('{"name": "a web app manifest"}')
    with pytest.raises(ValidationError, match="is not a shard folder"):
        save_sharded(world, folder, 2, overwrite=True)
    (folder / "manifest.json").unlink()
    save_sharded(world, folder, 2, overwrite=True)  # shard-00001.npz alone: a save of ours
    assert same(load_sharded(folder), world)


def test_a_device_in_the_folder_is_refused(world, tmp_path):  # type: ignore[no-untyped-def]
    """A character device named as a shard is refused without being read."""
    import stat

    folder = save_sharded(world, tmp_path / "m", 2)
    (folder / "shard-00001.npz").unlink()
    try:
        os.mknod(folder / "shard-00001.npz", stat.S_IFCHR | 0o600, os.makedev(1, 5))  # zero
    except (PermissionError, OSError) as exc:
        pytest.skip(f"cannot make a device node here ({exc})")
    with pytest.raises(ParseError, match=r"shard-00001\.npz: not a regular file"):
        check_shards(folder)


def test_a_link_within_the_folder_is_followed(world, tmp_path):  # type: ignore[no-untyped-def]
    """A symbolic link to a file of the folder itself is read like the file."""
    folder = save_sharded(world, tmp_path / "m", 2)
    (folder / "shard-00001.npz").rename(folder / "moved.npz")
    (folder / "shard-00001.npz").symlink_to("moved.npz")
    assert same(load_sharded(folder), world)


def test_random_spoiled_shards_load_validly_or_are_refused(tmp_path):  # type: ignore[no-untyped-def]
    """60 random spoilings of a shard (SHA-256 fixed): a model or MDPKitError, no crash."""
    pytest.importorskip("mpi4py", reason="from_shards needs mpi4py")
    done = _child(str(CASES_SCRIPT), "fuzz", str(tmp_path), "60", "7")
    assert done.returncode == 0, f"status {done.returncode}: {done.stderr[-3000:]}"
    got = json.loads((tmp_path / "fuzz.json").read_text())
    assert got["other"] == [] and got["refused"] > 60 and got["loaded"] + got["refused"] == 120
