"""npz save/load: exact round trips (grid geometry included) and clear errors on bad files."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import mdpkit
from mdpkit.errors import MDPKitError, ParseError, ValidationError
from mdpkit.io import load, save
from mdpkit.model import Grid


def assert_same_mdp(a: mdpkit.MDP, b: mdpkit.MDP) -> None:
    assert (b.P != a.P).nnz == 0 and b.P.shape == a.P.shape
    np.testing.assert_array_equal(b.r, a.r)
    assert b.gamma == a.gamma
    assert b.state_labels == a.state_labels and b.action_labels == a.action_labels


def small_pomdp() -> mdpkit.POMDP:
    rng = np.random.default_rng(3)
    P = rng.random((3, 2, 3))
    P /= P.sum(axis=2, keepdims=True)
    Ob = rng.random((3, 2, 4))
    Ob /= Ob.sum(axis=2, keepdims=True)
    mdp = mdpkit.MDP(
        P, rng.normal(size=(3, 2)), 0.9, state_labels=["a", "b", "c"], action_labels=["stay", "go"]
    )
    return mdpkit.POMDP(mdp, Ob, start=[0.2, 0.3, 0.5], observation_labels=list("wxyz"))


@pytest.mark.parametrize("name", ["deterministic", "stochastic", "hard_obstacle", "soft_obstacle"])
def test_lab_world_round_trip_keeps_geometry(name, tmp_path):
    world = mdpkit.worlds.lab(name)
    back = load(save(world, tmp_path / f"{name}.npz"))
    assert_same_mdp(world, back)
    assert back.geometry is not None
    for f in dataclasses.fields(Grid):
        got, want = getattr(back.geometry, f.name), getattr(world.geometry, f.name)
        np.testing.assert_array_equal(got, want)
    assert back.geometry.state_at(3, 3) == world.geometry.state_at(3, 3)


def test_staged_geometry_round_trip(tmp_path):
    world = mdpkit.worlds.lab("stochastic")
    geometry = world.geometry.with_stages(2, ("to 10", "to 16"))
    P = np.zeros((32, 5, 32))
    P[np.arange(32), :, np.arange(32)] = 1.0
    staged = mdpkit.MDP(P, np.zeros((32, 5)), 0.95, geometry=geometry)
    back = load(save(staged, tmp_path / "staged.npz"))
    assert back.geometry.n_stages == 2 and back.geometry.stage_titles == ("to 10", "to 16")
    assert back.geometry.layout == world.geometry.layout
    assert back.geometry.cells.dtype == np.int64


def test_pomdp_round_trip(tmp_path):
    m = small_pomdp()
    back = load(save(m, tmp_path / "m.npz"))
    assert isinstance(back, mdpkit.POMDP)
    assert_same_mdp(m.mdp, back.mdp)
    np.testing.assert_array_equal(back.O, m.O)
    np.testing.assert_array_equal(back.start, m.start)
    assert back.observation_labels == ("w", "x", "y", "z")
    assert back.mdp.geometry is None


def test_path_is_used_as_given_and_written_atomically(tmp_path):
    m = mdpkit.worlds.lab("deterministic")
    assert save(m, tmp_path / "model.bin") == tmp_path / "model.bin"
    assert [p.name for p in tmp_path.iterdir()] == ["model.bin"]
    assert load(tmp_path / "model.bin").n_states == 16
    with pytest.raises(ValidationError, match="does not exist"):
        save(m, tmp_path / "missing" / "m.npz")
    with pytest.raises(ValidationError, match="must be an mdpkit.MDP or POMDP"):
        save("not a model", tmp_path / "x.npz")


def test_archive_holds_no_pickles(tmp_path):
    save(small_pomdp(), tmp_path / "m.npz")
    with np.load(tmp_path / "m.npz", allow_pickle=False) as data:
        assert {"P_data", "P_indices", "P_indptr", "P_shape", "r", "gamma", "O", "start"} <= set(
            data.files
        )
        assert all(data[k].dtype != object for k in data.files)


def test_missing_and_wrong_files(tmp_path):
    with pytest.raises(ParseError, match=r"nope\.npz: no such file"):
        load(tmp_path / "nope.npz")
    (tmp_path / "text.npz").write_text("discount: 0.9\n")
    with pytest.raises(ParseError, match=r"text\.npz: not an mdpkit \.npz model file"):
        load(tmp_path / "text.npz")
    np.save(tmp_path / "one.npy", np.arange(3))
    with pytest.raises(ParseError, match=r"a single \.npy array"):
        load(tmp_path / "one.npy")
    (tmp_path / "broken.npz").write_bytes(b"PK\x03\x04" + b"\x00" * 40)
    with pytest.raises(MDPKitError, match=r"broken\.npz"):
        load(tmp_path / "broken.npz")


def test_missing_key_is_named(tmp_path):
    save(mdpkit.worlds.lab("deterministic"), tmp_path / "m.npz")
    with np.load(tmp_path / "m.npz") as data:
        arrays = {k: data[k] for k in data.files if k != "r"}
    np.savez(tmp_path / "no_r.npz", **arrays)
    with pytest.raises(ParseError, match=r"no_r\.npz: missing key 'r'"):
        load(tmp_path / "no_r.npz")
    np.savez(tmp_path / "other.npz", x=np.arange(3))
    with pytest.raises(ParseError, match="missing key 'mdpkit_format'"):
        load(tmp_path / "other.npz")


def rewrite(tmp_path, **changes):
    save(small_pomdp(), tmp_path / "m.npz")
    with np.load(tmp_path / "m.npz") as data:
        arrays = {k: data[k] for k in data.files}
    arrays.update(changes)
    np.savez(tmp_path / "bad.npz", **arrays)
    return tmp_path / "bad.npz"


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"mdpkit_version": np.array(99)}, "mdpkit_version is"),
        ({"kind": np.array("Bandit")}, "kind is 'Bandit'"),
        ({"mdpkit_format": np.array("something")}, "not an mdpkit model file"),
        ({"state_labels": np.arange(3)}, "must be a 1-D array of strings"),
        ({"P_data": np.full(18, 0.5)}, r"make no valid model: P\[0, 0, :\] sums to"),
        ({"P_indptr": np.arange(3)}, "make no valid model"),
        ({"gamma": np.array(1.5)}, "make no valid model: gamma is"),
        ({"start": np.ones(3)}, "make no valid model: start sums to"),
    ],
)
def test_inconsistent_arrays_give_clear_errors(tmp_path, changes, match):
    with pytest.raises(ParseError, match=match):
        load(rewrite(tmp_path, **changes))


def test_pickled_arrays_are_refused(tmp_path):
    path = rewrite(tmp_path, r=np.array([{"a": 1}], dtype=object))
    with pytest.raises(ParseError, match=r"bad\.npz: cannot read key 'r'"):
        load(path)
