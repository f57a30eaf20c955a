"""The planning method registry: one table that every dispatcher, help text and doc reads.

Each entry of :data:`METHODS` names its solver lazily (``"module:function"``), so reading
the table (``mdpkit solve --help``, the docs check, the ``auto`` rule) imports no solver.
Adding a planning method is its module plus one :class:`Method` entry here; ``solve``, the
CLI's ``--method``, the distributed dispatcher, ``mdpkit scaling --method``, the ``solve``
docstring and the guide's method table all follow.
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any

from mdpkit.errors import ValidationError

__all__ = [
    "ALIASES",
    "AUTO",
    "METHODS",
    "Method",
    "auto_method",
    "method_options",
    "method_table",
    "resolve",
]

#: Name of the rule that picks a method from the model (:func:`auto_method`).
AUTO = "auto"


def _load(spec: str | Callable[..., Any]) -> Callable[..., Any]:
    """The function ``spec`` names (``"package.module:function"``), imported on first use."""
    if callable(spec):
        return spec
    module, _, name = spec.partition(":")
    fn: Callable[..., Any] = getattr(importlib.import_module(module), name)
    return fn


@dataclass(frozen=True)
class Method:
    """One planning method of :data:`METHODS`.

    Attributes
    ----------
    name : str
        The short name (``"vi"``), the key in :data:`METHODS`.
    solver : str or callable
        The single-process solver, ``"module:function"`` (imported on first call) or the
        function itself; called as ``solver(mdp, **options)`` and returning a
        :class:`~mdpkit.Solution` whose ``method`` is the function's name.
    summary : str
        One line for help texts and the method table.
    aliases : tuple of str
        Other accepted spellings, beyond the function's name (always accepted).
    distributed : str or callable or None
        The MPI solver (``solver(block, **options)``), or ``None`` if the method does not
        run distributed.
    """

    name: str
    solver: str | Callable[..., Any]
    summary: str
    aliases: tuple[str, ...] = ()
    distributed: str | Callable[..., Any] | None = None

    @property
    def function_name(self) -> str:
        """The solver's function name, which its results record as ``method`` (no import)."""
        if callable(self.solver):
            return str(self.solver.__name__)
        return self.solver.partition(":")[2]

    @property
    def names(self) -> tuple[str, ...]:
        """Every accepted spelling: the short name, the function name, the aliases."""
        return (self.name, *dict.fromkeys((self.function_name, *self.aliases)))

    def load(self) -> Callable[..., Any]:
        """The single-process solver function (imported now if named lazily)."""
        return _load(self.solver)

    def load_distributed(self) -> Callable[..., Any]:
        """The distributed solver function; ``ValidationError`` if there is none."""
        if self.distributed is None:
            raise ValidationError(f"method {self.name!r} is not available distributed")
        return _load(self.distributed)

    @property
    def options(self) -> tuple[str, ...]:
        """The keyword options the solver takes, read from its signature."""
        params = inspect.signature(self.load()).parameters.values()
        return tuple(p.name for p in params if p.kind is inspect.Parameter.KEYWORD_ONLY)

    def __call__(self, mdp: Any, **options: Any) -> Any:
        """Run the solver: ``METHODS["vi"](mdp, tol=1e-9)``."""
        return self.load()(mdp, **options)


_P = "mdpkit.planning."
_D = "mdpkit.distributed.solvers:"

#: The method table: short name -> :class:`Method`. Register a method by adding an entry.
METHODS: dict[str, Method] = {
    m.name: m
    for m in (
        Method(
            "vi",
            _P + "value_iteration:value_iteration",
            "value iteration with MacQueen bounds or the sup-norm rule",
            distributed=_D + "value_iteration",
        ),
        Method(
            "gs",
            _P + "value_iteration:gauss_seidel",
            "Gauss-Seidel value iteration, in place, self-loops solved",
        ),
        Method(
            "pi",
            _P + "policy_iteration:policy_iteration",
            "policy iteration with exact evaluation by sparse LU or BiCGSTAB",
        ),
        Method(
            "mpi",
            _P + "policy_iteration:modified_policy_iteration",
            "modified policy iteration, adaptive evaluation sweeps",
            distributed=_D + "modified_policy_iteration",
        ),
        Method(
            "lp",
            _P + "lp:linear_program",
            "linear program by HiGHS, certified by Bellman sweeps",
        ),
    )
}


class _Aliases(Mapping[str, str]):
    """Every long spelling -> short name, read live from :data:`METHODS`."""

    def _table(self) -> dict[str, str]:
        return {n: m.name for m in METHODS.values() for n in m.names[1:] if n not in METHODS}

    def __getitem__(self, key: str) -> str:
        return self._table()[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._table())

    def __len__(self) -> int:
        return len(self._table())

    def __repr__(self) -> str:
        return repr(self._table())


#: Long names accepted for each method (function names and aliases), read from :data:`METHODS`.
ALIASES: Mapping[str, str] = _Aliases()


def auto_method(mdp: Any, *, distributed: bool = False) -> str:
    """Apply the rule of ``method='auto'``: a short name of :data:`METHODS` for ``mdp``.

    Modified policy iteration with the MacQueen stopping rule and its adaptive evaluation
    (the evaluation sweeps stop by span ratio, and switch from Jacobi to block Gauss-Seidel
    once they show slow mixing), except for small models (up to ``LU_MAX_STATES`` states)
    with ``gamma >= 0.999``, where sweeps contract too slowly and a sparse LU per
    policy-iteration step (well under a second there) is cheaper. Measured
    (``benchmarks/planning.py``): on fast-mixing models MPI takes fewer sweeps' worth of
    work than value iteration, and on grids at ``gamma = 0.99`` about a third of value
    iteration's sweeps; policy iteration with LU is 100 times slower already at 1,000
    states. With ``distributed=True`` (a :class:`~mdpkit.distributed.Block` or any model
    with ``n_states`` and ``gamma``) a choice that does not run distributed becomes
    ``'mpi'``.
    """
    from mdpkit.planning.evaluation import LU_MAX_STATES

    if not (hasattr(mdp, "n_states") and hasattr(mdp, "gamma")):
        raise ValidationError(
            f"mdp must be an mdpkit.MDP (or a distributed Block), got {type(mdp).__name__}"
        )
    key = "pi" if mdp.n_states <= LU_MAX_STATES and mdp.gamma >= 0.999 else "mpi"
    if distributed and METHODS[key].distributed is None:
        return "mpi"
    return key


def resolve(method: Any, *, distributed: bool = False) -> str:
    """The short name of ``method`` (short, long or alias; ``'auto'`` stays ``'auto'``).

    Raises
    ------
    ValidationError
        If ``method`` is not a string or names no method (the message lists the valid
        ones), or, with ``distributed=True``, names one that does not run distributed.
    """
    if not isinstance(method, str):
        raise ValidationError(f"method must be a string, got {type(method).__name__}")
    if method == AUTO:
        return AUTO
    key = ALIASES.get(method, method)
    if key not in METHODS:
        names = ", ".join([AUTO, *METHODS, *ALIASES])
        raise ValidationError(f"unknown method {method!r}; valid: {names}")
    if distributed and METHODS[key].distributed is None:
        ok = ", ".join(k for k, m in METHODS.items() if m.distributed is not None)
        raise ValidationError(f"method {method!r} is not available distributed; valid: {ok}")
    return key


def method_options(key: str) -> tuple[str, ...]:
    """Return the keyword options the solver of method ``key`` accepts, from its signature."""
    key = resolve(key)
    if key == AUTO:
        raise ValidationError("method 'auto' has no options of its own: name a method")
    return METHODS[key].options


def method_table() -> str:
    """The Markdown table of :data:`METHODS` (the README and the planning guide hold it).

    Examples
    --------
    >>> print(method_table().splitlines()[2])
    | `vi` | `value_iteration` | value iteration with MacQueen bounds or the sup-norm rule | yes |
    """
    rows = [
        "| method | function | what it runs | distributed |",
        "|---|---|---|---|",
        *(
            f"| `{m.name}` | `{m.function_name}` | {m.summary} | "
            f"{'no' if m.distributed is None else 'yes'} |"
            for m in METHODS.values()
        ),
    ]
    return "\n".join(rows)
