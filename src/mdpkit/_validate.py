"""The one place where public arguments are checked.

Every public function turns its arguments into canonical values through these helpers, in
the manner of scikit-learn's parameter constraints: each check names the argument and quotes
the value it got, and raises :class:`~mdpkit.errors.ValidationError` (an
:class:`~mdpkit.errors.MDPKitError`, itself a ``ValueError``, and a ``TypeError`` too).
Model invariants (``P``, ``r``, ``O``, ``gamma``) are checked once by the model
constructors in :mod:`mdpkit.model`, which builds on this module (never the other way:
:func:`require_mdp` knows the model classes through :func:`register_model`).
"""

from __future__ import annotations

import numbers
import os
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from mdpkit._typing import FloatArray, IntArray
from mdpkit.errors import ValidationError

if TYPE_CHECKING:
    from mdpkit.model import MDP, POMDP

__all__ = [
    "BELIEF_SUM_TOL",
    "POLICY_SUM_TOL",
    "PROBABILITY_SUM_TOL",
    "array",
    "as_generator",
    "as_policy",
    "boolean",
    "callback",
    "choice",
    "discount",
    "finite_array",
    "fits_in_memory",
    "format_string",
    "index",
    "index_array",
    "instance",
    "integer",
    "is_real_dtype",
    "nonnegative",
    "path",
    "text",
    "positive",
    "probability",
    "probability_vector",
    "real",
    "real_array",
    "register_model",
    "require_discounted",
    "require_mdp",
    "require_pomdp",
    "reward_array",
]

#: Tolerance on the row sums of a stochastic policy.
POLICY_SUM_TOL = 1e-9
#: Tolerance on the sum of a probability vector (start distributions).
PROBABILITY_SUM_TOL = 1e-9
#: Tolerance on the sum of a belief: looser, since beliefs come out of long chains of
#: Bayes updates and from files written with few digits.
BELIEF_SUM_TOL = 1e-6


def _shown(value: Any) -> str:
    """``repr`` of a user value, numpy scalars shown as plain Python values, long ones cut."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, np.ndarray):
        return f"an array of shape {value.shape} and dtype {value.dtype}"
    text = " ".join(repr(value).split())
    return text if len(text) <= 60 else text[:57] + "..."


def as_generator(rng: Any, *, name: str = "rng") -> np.random.Generator:
    """Return a ``numpy.random.Generator`` from a Generator or an integer seed (SPEC 7).

    ``None`` is refused: mdpkit never draws from hidden global state, so every
    sampling call names its randomness.
    """
    if isinstance(rng, np.random.Generator):
        return rng
    if isinstance(rng, (int, np.integer)) and not isinstance(rng, (bool, np.bool_)):
        if rng < 0:
            raise ValidationError(f"{name} seed must be >= 0, got {_shown(rng)}")
        return np.random.default_rng(int(rng))
    raise ValidationError(
        f"{name} must be a numpy.random.Generator or an int seed, got {type(rng).__name__}"
    )


def integer(value: Any, name: str, *, minimum: int = 1, maximum: int | None = None) -> int:
    """``value`` as an int, or a ValidationError unless it is an integer in ``[minimum, maximum]``.

    Booleans and floats (even integral ones such as ``2.0``) are refused; numpy integers are
    accepted.
    """
    if not _is_int(value) or value < minimum or (maximum is not None and value > maximum):
        rng = f">= {minimum}" if maximum is None else f"in {minimum}..{maximum}"
        raise ValidationError(f"{name} must be an integer {rng}, got {_shown(value)}")
    return int(value)


def _is_int(value: Any) -> bool:
    """Whether ``value`` is a Python or numpy integer (booleans are not)."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def index(value: Any, name: str, n: int, *, what: str = "state") -> int:
    """``value`` as an int index in ``0..n-1`` (a state or an action), else a ValidationError.

    Booleans, floats (even ``2.0``) and strings are refused; numpy integers are accepted.

    Examples
    --------
    >>> index(3, "goals[0]", 16)
    3
    >>> index(True, "stop_action", 5, what="action")
    Traceback (most recent call last):
    ...
    mdpkit.errors.ValidationError: stop_action = True is not an action index (an integer in 0..4)
    """
    a = "an" if what[:1] in "aeiou" else "a"
    if not _is_int(value):
        raise ValidationError(
            f"{name} = {_shown(value)} is not {a} {what} index (an integer in 0..{n - 1})"
        )
    if not 0 <= value < n:
        raise ValidationError(f"{name} = {int(value)} is not {a} {what} (valid 0..{n - 1})")
    return int(value)


def index_array(value: Any, name: str, n: int) -> IntArray:
    """``value`` as an int64 array (any shape) of indices in ``0..n-1``, else a ValidationError.

    Bool, float and object arrays are refused, except an empty float array (``[]``).
    """
    arr = np.asarray(value)
    if arr.dtype == bool or not np.issubdtype(arr.dtype, np.integer):
        if arr.size or arr.dtype != np.float64:
            raise ValidationError(f"{name} must hold integers in 0..{n - 1}, got {arr.dtype}")
        return arr.astype(np.int64)
    if arr.size and (arr.min() < 0 or arr.max() >= n):
        bad = arr[(arr < 0) | (arr >= n)]
        raise ValidationError(f"{name} must hold integers in 0..{n - 1}, got {bad[:1].tolist()}")
    return arr.astype(np.int64, copy=False)


def real(
    value: Any,
    name: str,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
) -> float:
    """``value`` as a finite float within the given bounds, or a ValidationError.

    Booleans, strings and complex numbers are refused (no silent coercion).
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise ValidationError(f"{name} must be a real number, got {_shown(value)}")
    v = float(value)
    bad = not np.isfinite(v)
    bad = bad or (low is not None and (v <= low if low_open else v < low))
    bad = bad or (high is not None and (v >= high if high_open else v > high))
    if bad:
        parts = []
        if low is not None:
            parts.append(f"{'>' if low_open else '>='} {low:g}")
        if high is not None:
            parts.append(f"{'<' if high_open else '<='} {high:g}")
        bound = (" " + " and ".join(parts)) if parts else ""
        raise ValidationError(f"{name} must be a finite number{bound}, got {_shown(value)}")
    return v


def positive(value: Any, name: str) -> float:
    """``value`` as a finite float ``> 0`` (tolerances, temperatures, step sizes)."""
    return real(value, name, low=0.0, low_open=True)


def nonnegative(value: Any, name: str, *, allow_zero: bool = True) -> float:
    """``value`` as a finite float ``>= 0`` (``> 0`` when ``allow_zero`` is False)."""
    return real(value, name, low=0.0, low_open=not allow_zero)


def probability(value: Any, name: str) -> float:
    """``value`` as a float in ``[0, 1]``."""
    return real(value, name, low=0.0, high=1.0)


def discount(value: Any, name: str = "gamma") -> float:
    """``value`` as a discount factor, a float in ``[0, 1]``; bools, strings, complex refused.

    The one check of a model's ``gamma`` (the model constructors, the distributed blocks and
    the shard manifests call it); solvers that need ``gamma < 1`` add
    :func:`require_discounted`.
    """
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise ValidationError(f"{name} must be a real number in [0, 1), got {value!r}")
    g = float(value)
    if not np.isfinite(g) or not 0.0 <= g <= 1.0:
        raise ValidationError(
            f"{name} is {value!r}, expected 0 <= {name} < 1 (or 1 where supported)"
        )
    return g


def boolean(value: Any, name: str) -> bool:
    """``value`` if it is a ``bool`` (or numpy bool), else a ValidationError."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValidationError(f"{name} must be True or False, got {_shown(value)}")
    return bool(value)


def choice(value: Any, name: str, options: Iterable[str]) -> str:
    """``value`` if it is one of ``options`` (strings), else an error listing the valid ones."""
    valid = list(options)
    if not isinstance(value, str) or value not in valid:
        raise ValidationError(f"{name} must be one of {', '.join(valid)}; got {_shown(value)}")
    return value


def callback(value: Any, name: str = "callback") -> Callable[..., Any] | None:
    """``value`` if it is ``None`` or callable (the ``callback(info)`` form)."""
    if value is not None and not callable(value):
        raise ValidationError(
            f"{name} must be callable as {name}(info) or None, got {_shown(value)}"
        )
    checked: Callable[..., Any] | None = value
    return checked


def instance(value: Any, name: str, types: type | tuple[type, ...], expected: str) -> Any:
    """``value`` if it is an instance of ``types``, else an error saying what was ``expected``.

    For arguments of a library type other than the models (figures, axes, result records):
    ``instance(fig, "fig", Figure, "a matplotlib Figure")``.
    """
    if not isinstance(value, types):
        raise ValidationError(f"{name} must be {expected}, got {type(value).__name__}")
    return value


def format_string(value: Any, name: str = "fmt") -> str:
    """``value`` if it is a ``str.format`` template of one number, such as ``"{:.2f}"``."""
    if not isinstance(value, str):
        raise ValidationError(
            f"{name} must be a format string such as '{{:.2f}}', got {_shown(value)}"
        )
    try:
        value.format(0.0)
    except (ValueError, IndexError, KeyError) as exc:
        raise ValidationError(f"{name} {_shown(value)} cannot format a number: {exc}") from None
    return value


def _physical_memory() -> int | None:
    """Bytes of physical memory of this machine, or None where the system does not say."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, OSError, ValueError):
        return None


def _gib(n_bytes: float) -> str:
    return f"{n_bytes / 2**30:,.1f} GiB"


def fits_in_memory(n_bytes: int, what: str) -> None:
    """Refuse, before allocating, arrays of ``n_bytes`` in all that exceed physical memory.

    ``what`` names the request in the message, e.g. ``n = 10_000_000_000 demonstrations``.
    """
    total = _physical_memory()
    if total is not None and n_bytes > total:
        raise ValidationError(
            f"{what} need about {_gib(n_bytes)}, more than this machine's {_gib(total)} of memory"
        )


def is_real_dtype(dtype: np.dtype) -> bool:
    """Whether ``dtype`` holds real numbers: integers and floats only.

    Refuses bool, complex, object, strings, and ``timedelta64``/``datetime64`` (which numpy
    counts among the integers).
    """
    return dtype.kind in "iuf"


def array(value: Any, name: str) -> np.ndarray:
    """``np.asarray(value)``, or a ValidationError naming ``name`` for a ragged nested list."""
    try:
        return np.asarray(value)
    except (TypeError, ValueError) as exc:
        if "inhomogeneous" in str(exc):
            raise ValidationError(
                f"{name} is a ragged {type(value).__name__}: its nested lists must have equal "
                "lengths"
            ) from None
        raise ValidationError(f"{name} must be a numeric array: {exc}") from None


def real_array(value: Any, name: str) -> np.ndarray:
    """``value`` as a numpy array of a real numeric dtype (no bool, complex, object)."""
    arr = array(value, name)
    if not is_real_dtype(arr.dtype):
        raise ValidationError(f"{name} must be a real numeric array, got dtype {arr.dtype}")
    return arr


def reward_array(value: Any, name: str, S: int, A: int, *, copy: bool = True) -> FloatArray:
    """``value`` as a finite float64 ``(S, A)`` reward array; ``(S,)`` is repeated over actions.

    A copy, or ``value`` itself where ``copy=False`` allows (already float64 ``(S, A)``).
    """
    arr = array(value, name)
    if not is_real_dtype(arr.dtype):
        raise ValidationError(f"{name} must be a real numeric array, got dtype {arr.dtype}")
    arr = np.array(arr, dtype=np.float64, copy=copy or None)
    if arr.shape == (S,):
        arr = np.repeat(arr[:, None], A, axis=1)
    if arr.shape != (S, A):
        raise ValidationError(
            f"{name} must have shape (S, A) = ({S}, {A}) or (S,), got {arr.shape}"
        )
    bad = ~np.isfinite(arr)
    if bad.any():
        i, j = (int(v) for v in np.argwhere(bad)[0])
        raise ValidationError(f"{name}[{i}, {j}] is {arr[i, j]}, expected a finite number")
    return arr


def finite_array(value: Any, name: str, shape: tuple[int, ...] | None = None) -> FloatArray:
    """``value`` as a new float64 array of ``shape`` whose entries are all finite."""
    arr = real_array(value, name)
    if shape is not None and arr.shape != shape:
        raise ValidationError(f"{name} must have shape {shape}, got {arr.shape}")
    out = np.array(arr, dtype=np.float64)
    bad = ~np.isfinite(out)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        where = "[" + ", ".join(map(str, idx)) + "]" if idx else ""
        raise ValidationError(f"{name}{where} is {out[idx]}, expected a finite number")
    return out


def probability_vector(
    value: Any, name: str, n: int, *, tol: float = PROBABILITY_SUM_TOL
) -> FloatArray:
    """``value`` as a float64 ``(n,)`` array of non-negative entries summing to 1 (within tol)."""
    out = finite_array(value, name, (n,))
    neg = out < 0
    if neg.any():
        i = int(np.flatnonzero(neg)[0])
        raise ValidationError(f"{name}[{i}] is {out[i]:.6g}, expected a probability >= 0")
    total = float(out.sum())
    if abs(total - 1.0) > tol:
        raise ValidationError(f"{name} sums to {total:.10g}, expected 1 (tolerance {tol:g})")
    return out


def path(value: Any, name: str = "path") -> Path:
    """``value`` as a :class:`pathlib.Path` if it is a non-empty ``str`` or ``os.PathLike``."""
    if isinstance(value, (str, os.PathLike)):
        out = Path(value)
        if str(value) != "":
            return out
    raise ValidationError(
        f"{name} must be a file or folder path (str or os.PathLike), got {_shown(value)}"
    )


def text(value: Any, name: str = "text") -> str:
    """``value`` if it is a ``str``, else a ValidationError."""
    if not isinstance(value, str):
        raise ValidationError(f"{name} must be a str, got {type(value).__name__}")
    return value


#: The model classes, registered by :mod:`mdpkit.model` when it is imported.
_MODELS: dict[str, type] = {}


def register_model(cls: type) -> type:
    """Make ``cls`` (``MDP`` or ``POMDP``) known to :func:`require_mdp` / :func:`require_pomdp`."""
    _MODELS[cls.__name__] = cls
    return cls


def _is_model(value: Any, kind: str) -> bool:
    cls = _MODELS.get(kind)
    return cls is not None and isinstance(value, cls)


def require_mdp(value: Any, name: str = "mdp") -> MDP:
    """``value`` if it is an :class:`~mdpkit.MDP`, else an error naming the type it got."""
    if not _is_model(value, "MDP"):
        raise ValidationError(f"{name} must be an mdpkit.MDP, got {type(value).__name__}")
    return cast("MDP", value)


def require_pomdp(value: Any, name: str = "pomdp") -> POMDP:
    """``value`` if it is an :class:`~mdpkit.POMDP`, else an error naming the type it got."""
    if not _is_model(value, "POMDP"):
        raise ValidationError(f"{name} must be an mdpkit.POMDP, got {type(value).__name__}")
    return cast("POMDP", value)


def require_discounted(mdp: MDP, method: str) -> None:
    """Raise unless ``mdp.gamma < 1``: infinite-horizon discounted methods need a contraction."""
    if mdp.gamma >= 1.0:
        raise ValidationError(
            f"gamma = 1 is not supported by {method}: the infinite-horizon value may be "
            "unbounded; use gamma < 1, relative_value_iteration (average reward) or "
            "finite_horizon"
        )


def as_policy(mdp: MDP, policy: Any, name: str = "policy") -> FloatArray | IntArray:
    """Validate a policy: an int array ``(S,)`` of actions or a row-stochastic array ``(S, A)``."""
    mdp = require_mdp(mdp)
    S, A = mdp.n_states, mdp.n_actions
    arr = real_array(policy, name)
    if arr.shape == (S,):
        if not np.issubdtype(arr.dtype, np.integer):
            if not np.all(np.isfinite(arr)) or np.any(arr != np.round(arr)):
                x = int(np.flatnonzero(~np.isfinite(arr) | (arr != np.round(arr)))[0])
                raise ValidationError(f"{name}[{x}] is {arr[x]}, expected an integer action")
        out = arr.astype(np.int64)
        bad = (out < 0) | (out >= A)
        if bad.any():
            x = int(np.flatnonzero(bad)[0])
            raise ValidationError(f"{name}[{x}] is {out[x]}, expected an action in 0..{A - 1}")
        return out
    if arr.shape == (S, A):
        out_f = arr.astype(np.float64)
        bad = ~np.isfinite(out_f) | (out_f < 0)
        if bad.any():
            x, a = (int(v) for v in np.argwhere(bad)[0])
            raise ValidationError(f"{name}[{x}, {a}] is {out_f[x, a]}, expected a probability >= 0")
        sums = out_f.sum(axis=1)
        off = np.abs(sums - 1) > POLICY_SUM_TOL
        if off.any():
            x = int(np.flatnonzero(off)[0])
            raise ValidationError(
                f"{name}[{x}, :] sums to {sums[x]:.10g}, expected 1 (tolerance {POLICY_SUM_TOL:g})"
            )
        return out_f
    raise ValidationError(
        f"{name} must have shape (S,) = ({S},) for actions or (S, A) = ({S}, {A}) for "
        f"probabilities, got {arr.shape}"
    )
