"""``solve``: one entry point dispatching over every discounted planner of :data:`METHODS`."""

from __future__ import annotations

from typing import Any

from mdpkit._validate import require_discounted, require_mdp
from mdpkit.errors import ValidationError
from mdpkit.model import MDP
from mdpkit.planning.methods import (
    ALIASES,
    AUTO,
    METHODS,
    auto_method,
    method_options,
    resolve,
)
from mdpkit.planning.result import Solution

__all__ = ["ALIASES", "METHODS", "auto_method", "method_options", "solve"]


def solve(mdp: MDP, method: str = "auto", **options: Any) -> Solution:
    """Solve a discounted ``mdp`` with ``method`` from :data:`METHODS` (or ``'auto'``).

    Parameters
    ----------
    mdp : MDP
        A discounted model (``gamma < 1``).
    method : str
        ``'auto'``, a short name or a function name of the table below. ``'auto'`` applies
        :func:`auto_method`; ``Solution.method`` records the solver that ran.
    **options
        Keyword options of the chosen solver (``tol``, ``max_iter``, ...).

    Returns
    -------
    Solution

    Raises
    ------
    ValidationError
        For an unknown method or an option the chosen solver does not take (the message
        lists the valid ones), or any error of the solver's own checks.

    Notes
    -----
    The methods (:data:`mdpkit.planning.METHODS`):

    {methods}

    Examples
    --------
    >>> from mdpkit import worlds
    >>> sol = solve(worlds.lab("stochastic"), "mpi", tol=1e-9)
    >>> sol.method, sol.error_bound <= 1e-9
    ('modified_policy_iteration', True)
    >>> solve(worlds.lab("stochastic")).method
    'modified_policy_iteration'
    """
    m = require_mdp(mdp)
    key = resolve(method)
    if key == AUTO:
        require_discounted(m, "solve")
        key = auto_method(m)
    entry = METHODS[key]
    valid = entry.options
    unknown = sorted(set(options) - set(valid))
    if unknown:
        raise ValidationError(
            f"unknown option {unknown[0]!r} for method {key!r} ({entry.function_name}); "
            f"valid: {', '.join(valid)}"
        )
    result: Solution = entry(m, **options)
    return result


def _docstring_list() -> str:
    """The reST list of :data:`METHODS` for the ``solve`` docstring."""
    return "\n".join(
        f"- ``{m.name}`` (``{m.function_name}``): {m.summary}"
        + ("" if m.distributed is None else "; also distributed")
        for m in METHODS.values()
    )


if solve.__doc__:  # the method list, from the registry (absent under python -OO)
    solve.__doc__ = solve.__doc__.replace("{methods}", _docstring_list().replace("\n", "\n    "))
