"""Sharded model folders: round trip, and every way a folder is refused."""

from __future__ import annotations

import json
import shutil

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
