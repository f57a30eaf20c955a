"""The ``mdpkit`` entry point: one line and exit status 2 for every failure (src/mdpkit/cli.py)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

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


def _interrupting(then):  # type: ignore[no-untyped-def]
    """A subcommand body that receives SIGINT, then does ``then()``."""

    def run(args):  # type: ignore[no-untyped-def]
        os.kill(os.getpid(), signal.SIGINT)
        return then()

    return run


def _sleep():  # type: ignore[no-untyped-def]
    time.sleep(30)


def _import_error():  # type: ignore[no-untyped-def]
    time.sleep(30)  # interrupted here; re-raised below as an extension module's import would
    raise AssertionError("not reached")


@pytest.mark.parametrize("then", [_sleep, _import_error], ids=["interrupt", "as-import-error"])
def test_sigint_during_a_command_is_status_130_and_restores_the_handler(monkeypatch, capsys, then):
    import mdpkit.commands.solve as solve

    if then is _import_error:

        def then():  # type: ignore[no-redef]
            try:
                time.sleep(30)
            except KeyboardInterrupt:
                raise ImportError("DLL load failed while importing _highs_wrapper") from None

    before = signal.getsignal(signal.SIGINT)
    monkeypatch.setattr(solve, "_run", _interrupting(then))
    assert main(["solve", "deterministic"]) == 130
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.count("\n") == 1 and "interrupted" in err
    assert signal.getsignal(signal.SIGINT) is before


def _command(*args: str) -> list[str]:
    return [sys.executable, "-m", "mdpkit", *args]


def test_closed_stdout_is_one_line_and_status_2():
    shell = " ".join(_command("solve", "deterministic", "--json")) + " >&-"
    run = subprocess.run(["sh", "-c", shell], capture_output=True, text=True, timeout=120)
    assert run.returncode == 2
    assert run.stderr == "mdpkit solve: error: standard output is closed: <stdout>\n"


def test_a_pipe_closed_early_ends_quietly_with_status_141():
    read, write = os.pipe()
    os.close(read)
    try:
        run = subprocess.run(
            _command("solve", "deterministic", "--json"),
            stdout=write,
            stderr=subprocess.PIPE,
            text=True,
            timeout=120,
        )
    finally:
        os.close(write)
    assert (run.returncode, run.stderr) == (141, "")


@pytest.mark.parametrize("delay", [0.05, 0.4])
def test_sigint_to_the_command_process_is_130_without_a_traceback(delay):
    code = (
        "import sys, mdpkit.cli; print('ready', flush=True); "
        "sys.exit(mdpkit.cli.main(['learn', 'stochastic', '--algo', 'q-learning', "
        "'--steps', '1e9']))"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    assert proc.stdout is not None
    assert proc.stdout.readline() == "ready\n"
    time.sleep(delay)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and err.strip().endswith("interrupted")


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        ([], "mdpkit: error: no command given; expected one of solve, scaling, irl, learn, lab"),
        (["bogus"], "mdpkit: error: unknown command 'bogus'; expected one of solve, scaling"),
        (["bogus", "solve"], "mdpkit: error: unknown command 'bogus'; expected one of solve"),
    ],
)
def test_a_missing_or_unknown_command_is_one_line(capsys, argv, message):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(message)


def test_a_model_file_with_a_2d_grid_layout_is_one_line(tmp_path, capsys):
    import numpy as np

    arrays = dict(np.load(_saved(tmp_path), allow_pickle=False))
    arrays["grid_layout"] = np.array([list(row) for row in arrays["grid_layout"]])
    path = tmp_path / "bad.npz"
    np.savez(path, **arrays)
    assert main(["solve", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert err.endswith("got an array of shape (4, 4) and dtype <U1\n")
