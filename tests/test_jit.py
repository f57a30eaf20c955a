"""numba's on-disk cache: read-only installations and corrupted entries (``mdpkit._jit``)."""

from __future__ import annotations

import importlib.util
import os
import pickle
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numba
import pytest

import mdpkit

PACKAGE = Path(mdpkit.__path__[0])

KERNELS = textwrap.dedent(
    """
    from mdpkit._jit import njit

    @njit(cache=True)
    def plus_one(x):
        return x + 1

    @njit(cache=True)
    def twice(x):
        return 2 * x
    """
)


def _load(path: Path, name: str):  # type: ignore[no-untyped-def]
    """A fresh import of the kernel file (a new module, so new dispatchers)."""
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _index_is_readable(index: Path) -> bool:
    with index.open("rb") as fh:
        return pickle.load(fh) == numba.__version__ and bool(pickle.loads(fh.read()))


@pytest.mark.parametrize("damage", ["truncated data", "garbage index"])
def test_a_corrupted_cache_entry_is_recompiled_and_rewritten(tmp_path, monkeypatch, damage):
    monkeypatch.setattr(numba.config, "CACHE_DIR", "")  # the in-tree __pycache__ locator
    source = tmp_path / "kernels.py"
    source.write_text(KERNELS)
    assert _load(source, "kernels_0").plus_one(1) == 2
    cache = tmp_path / "__pycache__"
    (index,) = cache.glob("kernels.plus_one-*.nbi")
    (data,) = cache.glob("kernels.plus_one-*.nbc")
    if damage == "truncated data":
        data.write_bytes(data.read_bytes()[: data.stat().st_size // 3])
    else:
        index.write_bytes(os.urandom(300))
    assert _load(source, "kernels_1").plus_one(41) == 42
    assert _index_is_readable(index)
    size = data.stat().st_size
    assert _load(source, "kernels_2").plus_one(1) == 2  # the rewritten entry loads
    assert data.stat().st_size == size


def _unshare_available() -> str | None:
    """Why a read-only bind mount cannot be made here, or None when it can."""
    if shutil.which("unshare") is None:
        return "unshare is not installed"
    probe = subprocess.run(
        ["unshare", "-m", "sh", "-c", "mount --bind / /mnt && umount /mnt"],
        capture_output=True,
        text=True,
    )
    if probe.returncode != 0:
        return f"unshare -m with bind mounts is unavailable: {probe.stderr.strip()}"
    return None


@pytest.mark.parametrize("numba_cache_dir", ["unset", "read-only folder", "a file"])
def test_read_only_installation_compiles_in_memory_with_one_warning(tmp_path, numba_cache_dir):
    reason = _unshare_available()
    if reason is not None:
        pytest.skip(reason)
    home = tmp_path / "home"
    home.mkdir()
    user = tmp_path / "user"  # a read-only folder of the user's own kernels, no __pycache__
    user.mkdir()
    (user / "kernels.py").write_text(KERNELS)
    read_only = [PACKAGE, home, user]
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    env.update(HOME=str(home), PYTHONPATH=str(PACKAGE.parent), PYTHONDONTWRITEBYTECODE="1")
    if numba_cache_dir == "read-only folder":
        (tmp_path / "nc").mkdir()
        read_only.append(tmp_path / "nc")
        env["NUMBA_CACHE_DIR"] = str(tmp_path / "nc")
    elif numba_cache_dir == "a file":
        (tmp_path / "nc").write_text("")
        env["NUMBA_CACHE_DIR"] = str(tmp_path / "nc")
    code = textwrap.dedent(
        f"""
        import sys
        import numpy as np
        import mdpkit
        from mdpkit.planning._numba import _count_bad
        sys.path.insert(0, {str(user)!r})
        import kernels
        V = np.array([1.0, np.inf, 2.0])
        print(_count_bad(np.array([np.inf]), V, np.zeros(3)), kernels.plus_one(1), kernels.twice(3))
        """
    )
    mounts = " && ".join(
        f"mount --bind '{p}' '{p}' && mount -o remount,bind,ro '{p}'" for p in read_only
    )
    script = (
        f"{mounts} && if touch '{PACKAGE}/.probe' 2>/dev/null; then exit 99; fi"
        f" && exec '{sys.executable}' -c \"$0\""
    )
    run = subprocess.run(
        ["unshare", "-m", "sh", "-c", script, code],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=300,
    )
    assert run.returncode != 99, "the package folder stayed writable under the bind mount"
    assert run.returncode == 0, run.stderr
    assert run.stdout.split() == ["1", "2", "6"]
    assert "Traceback" not in run.stderr
    assert run.stderr.count("RuntimeWarning") == 1, run.stderr
    assert "compiled in memory" in run.stderr
