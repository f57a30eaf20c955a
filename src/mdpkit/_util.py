"""Small helpers shared by several modules: random generators, atomic writes."""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

import numpy as np

from mdpkit.errors import ValidationError


def as_generator(
    rng: np.random.Generator | int | None, *, name: str = "rng"
) -> np.random.Generator:
    """Return a ``numpy.random.Generator`` from a Generator or an integer seed (SPEC 7).

    ``None`` is refused: mdpkit never draws from hidden global state, so every
    sampling call names its randomness.
    """
    if isinstance(rng, np.random.Generator):
        return rng
    if isinstance(rng, (int, np.integer)) and not isinstance(rng, bool):
        if rng < 0:
            raise ValidationError(f"{name} seed must be >= 0, got {rng}")
        return np.random.default_rng(int(rng))
    raise ValidationError(
        f"{name} must be a numpy.random.Generator or an int seed, got {type(rng).__name__}"
    )


def nonnegative(value: Any, name: str, *, allow_zero: bool = True) -> float:
    """``value`` as a float, or a ValidationError unless it is finite and ``>= 0`` (``> 0``)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValidationError(f"{name} must be a number, got {value!r}") from None
    if not np.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValidationError(f"{name} is {value!r}, expected a finite number {bound}")
    return v


def integer(value: Any, name: str, *, minimum: int = 1) -> int:
    """``value`` as an int, or a ValidationError unless it is an integer ``>= minimum``.

    Booleans are refused; numpy integers are accepted.
    """
    ok = isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))
    if not ok or value < minimum:
        shown = value.item() if isinstance(value, np.generic) else value
        raise ValidationError(f"{name} must be an integer >= {minimum}, got {shown!r}")
    return int(value)


def atomic_write(path: str | os.PathLike[str], write: Callable[[IO[bytes]], object]) -> Path:
    """Write a file through ``write(fh)`` into a temporary sibling, then rename it into place.

    Either the whole new file appears at ``path`` or nothing changes there.
    """
    target = Path(path)
    directory = target.parent if str(target.parent) else Path(".")
    if not directory.is_dir():
        raise ValidationError(
            f"cannot write {str(target)!r}: folder {str(directory)!r} does not exist"
        )
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=directory)
    try:
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0o600; give the usual permissions
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return target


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
