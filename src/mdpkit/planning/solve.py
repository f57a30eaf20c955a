"""``solve``: one entry point dispatching over every planner."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from mdpkit.errors import ValidationError
from mdpkit.model import MDP
from mdpkit.planning.policy_iteration import policy_iteration
from mdpkit.planning.result import Solution
from mdpkit.planning.value_iteration import value_iteration

__all__ = ["solve", "METHODS"]

METHODS: dict[str, Callable[..., Solution]] = {"vi": value_iteration, "pi": policy_iteration}
_ALIASES = {"value_iteration": "vi", "policy_iteration": "pi"}


def solve(mdp: MDP, method: str = "auto", **options: Any) -> Solution:
    """Solve ``mdp`` with ``method`` in ``'auto' | 'vi' | 'pi'`` (or the long names).

    ``'auto'`` picks policy iteration up to 20,000 states (a sparse LU per step is cheap
    there and it needs few steps) and value iteration above (``O(nnz(P))`` per sweep, no
    factorisation). Keyword options go to the chosen solver.
    """
    key = _ALIASES.get(method, method)
    if key == "auto":
        key = "pi" if mdp.n_states <= 20_000 else "vi"
    if key not in METHODS:
        raise ValidationError(
            f"unknown method {method!r}; valid: auto, vi, pi, value_iteration, policy_iteration"
        )
    return METHODS[key](mdp, **options)
