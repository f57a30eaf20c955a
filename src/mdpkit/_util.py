"""Small helpers shared by several modules: atomic writes, JSON conversion, block splits."""

from __future__ import annotations

import math
import os
import re
import shutil
import socket
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import IO, Any, BinaryIO

import numpy as np

from mdpkit._typing import IntArray
from mdpkit._validate import integer
from mdpkit.errors import ParseError, ValidationError


def open_input(path: str | os.PathLike[str]) -> tuple[BinaryIO, str]:
    """``path`` opened for binary reading, with its name; a ``ParseError`` where it cannot be."""
    from mdpkit._validate import path as check_path

    check_path(path, "path")
    name = os.fspath(path)
    try:
        return open(path, "rb"), name  # noqa: SIM115 (the caller closes it)
    except OSError as exc:
        raise ParseError(f"{name}: cannot read the file ({exc.strerror})") from None


def atomic_write(path: str | os.PathLike[str], write: Callable[[IO[bytes]], object]) -> Path:
    """Write a file through ``write(fh)`` into a temporary sibling, then rename it into place.

    Either the whole new file appears at ``path`` or nothing changes there. The sibling is
    named ``.NAME.HOST.PID.XXXXXXXX.tmp``; a write to ``path`` first removes the siblings
    that processes of this host which no longer exist left behind (killed mid-write).
    """
    target = Path(path)
    directory = target.parent if str(target.parent) else Path(".")
    if not directory.is_dir():
        raise ValidationError(
            f"cannot write {str(target)!r}: folder {str(directory)!r} does not exist"
        )
    owner = f"{_HOST}.{os.getpid()}"
    remove_dead_leftovers(directory, target.name, ".tmp")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.{owner}.", suffix=".tmp", dir=directory)
    except OSError as exc:
        raise _naming(exc, target) from None
    try:
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0o600; give the usual permissions
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except OSError as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise _naming(exc, target) from None
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return target


#: This host's name as it appears in the names of temporary files (letters, digits, ``-``).
_HOST = re.sub(r"[^A-Za-z0-9-]", "-", socket.gethostname())[:40] or "host"


def pid_alive(pid: int) -> bool:
    """Whether a process ``pid`` exists on this host (one of another user counts)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except (OSError, OverflowError):
        return False
    return True


def remove_dead_leftovers(directory: Path, name: str, suffix: str) -> list[Path]:
    """Remove ``.NAME.HOST.PID.XXXXXXXX<suffix>`` entries of ``directory`` whose writer is dead.

    Only entries of this host whose process ``PID`` no longer exists are removed (files,
    or folders as a whole; symbolic links are left alone): never by age, and never those of
    another host, whose processes cannot be seen from here. Returns the removed paths.
    """
    pattern = re.compile(
        rf"\.{re.escape(name)}\.{re.escape(_HOST)}\.([0-9]+)\.[a-z0-9_]{{8}}{re.escape(suffix)}"
    )
    removed: list[Path] = []
    try:
        entries = list(os.scandir(directory))
    except OSError:
        return removed
    for entry in entries:
        match = pattern.fullmatch(entry.name)
        if match is None or pid_alive(int(match.group(1))):
            continue
        try:
            if entry.is_dir(follow_symlinks=False):
                shutil.rmtree(entry.path)
            elif entry.is_file(follow_symlinks=False):
                os.unlink(entry.path)
            else:
                continue
        except OSError:
            continue
        removed.append(Path(entry.path))
    return removed


def _naming(exc: OSError, target: Path) -> OSError:
    """The same error, naming the file the caller asked for instead of the temporary one."""
    if exc.errno is None:
        return OSError(f"cannot write {str(target)!r}: {exc}")
    return type(exc)(exc.errno, exc.strerror, str(target))


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    data = text.encode("utf-8")
    return atomic_write(path, lambda fh: fh.write(data))


def to_jsonable(obj: Any) -> Any:
    """Convert numpy arrays and scalars (recursively) to plain JSON types; NaN/inf become null."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def block_offsets(n_states: int, n_ranks: int, counts: Sequence[int] | None = None) -> IntArray:
    """Block boundaries: rank ``p`` owns states ``offsets[p]`` to ``offsets[p+1] - 1``.

    Parameters
    ----------
    n_states : int
        ``S``.
    n_ranks : int
        Number of blocks.
    counts : sequence of int, optional
        States per rank (each ``>= 1``, summing to ``S``); by default the sizes differ by at
        most one, the larger blocks first.

    Returns
    -------
    (n_ranks + 1,) int array
        Increasing, from 0 to ``S``.

    Raises
    ------
    ValidationError
        When a rank would hold no state or ``counts`` does not fit.

    Examples
    --------
    >>> block_offsets(7, 3).tolist()
    [0, 3, 5, 7]
    >>> block_offsets(4, 3, counts=[2, 1, 1]).tolist()
    [0, 2, 3, 4]
    """
    S = integer(n_states, "n_states")
    R = integer(n_ranks, "n_ranks")
    if counts is None:
        if S < R:
            raise ValidationError(
                f"{S} states cannot be split over {R} ranks (each rank needs a state); "
                f"use at most {S} ranks"
            )
        base, extra = divmod(S, R)
        sizes = np.full(R, base, dtype=np.int64)
        sizes[:extra] += 1
    else:
        sizes = np.array([integer(c, f"counts[{i}]") for i, c in enumerate(counts)], np.int64)
        if sizes.size != R or int(sizes.sum()) != S:
            raise ValidationError(
                f"counts must give one block size per rank ({R}) summing to n_states = {S}, "
                f"got {list(map(int, sizes))}"
            )
    return np.concatenate(([0], np.cumsum(sizes))).astype(np.int64)
