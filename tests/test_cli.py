"""The ``mdpkit`` entry point: one line and exit status 2 for every failure (src/mdpkit/cli.py)."""

from __future__ import annotations

import pytest

from mdpkit import io
from mdpkit.cli import main


def test_memory_error_while_loading_is_one_line_and_status_2(monkeypatch, tmp_path, capsys):
    def exhausted(path):
        raise MemoryError

    monkeypatch.setattr(io, "read_mdp", exhausted)
    path = tmp_path / "big.MDP"
    path.write_text("discount: 0.9\n")
    assert main(["solve", str(path)]) == 2
    err = capsys.readouterr().err
    assert (
        err == "mdpkit solve: error: out of memory: the model or the run is too large for "
        "this machine\n"
    )


def test_an_os_error_names_the_target_not_the_temporary_file(tmp_path, capsys):
    target = tmp_path / "model.npz"
    target.mkdir()
    with pytest.raises(IsADirectoryError) as exc:
        io.save(io.load(_saved(tmp_path)), target)
    assert exc.value.filename == str(target)
    assert ".tmp" not in str(exc.value)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model.npz", "w.npz"]


def _saved(tmp_path):
    from mdpkit import worlds

    return io.save(worlds.lab("deterministic"), tmp_path / "w.npz")


def test_other_bad_options_keep_argparse_usage(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["scaling", "--method", "auto"])
    assert exc.value.code == 2
    assert "usage: mdpkit scaling" in capsys.readouterr().err


def test_interrupt_while_building_the_parser_is_status_130(monkeypatch, capsys):
    import mdpkit.cli as cli

    def interrupted(*args):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "build_parser", interrupted)
    assert main(["solve", "deterministic"]) == 130
    assert capsys.readouterr().err == "mdpkit: interrupted\n"
