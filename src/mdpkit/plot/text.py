"""Plain-text renderings of policies and values on a grid (for the terminal and reports)."""

from __future__ import annotations

from typing import Any

import numpy as np

from mdpkit._validate import as_policy, finite_array, format_string, require_mdp
from mdpkit.model import MDP

__all__ = ["policy_text", "values_text", "SYMBOLS"]

#: One character per action: N, S, E, W, NoOp.
SYMBOLS = ("↑", "↓", "→", "←", "○")


def _panels(mdp: MDP, cell_text: list[str], width: int) -> str:
    geo = mdp.geometry
    if geo is None:
        w = max(len(lab) for lab in mdp.state_labels)
        return "\n".join(
            f"{lab:>{w}}  {t}" for lab, t in zip(mdp.state_labels, cell_text, strict=True)
        )
    S = geo.n_cells
    blocks: list[list[str]] = []
    for stage in range(geo.n_stages):
        lines = []
        for i, row in enumerate(geo.layout):
            cells = []
            for j, c in enumerate(row):
                if c == "#":
                    cells.append("#" * width)
                else:
                    x = geo.state_at(i, j)
                    assert x is not None  # a non-'#' cell is a state
                    cells.append(cell_text[stage * S + x].center(width))
            lines.append(" ".join(cells))
        if geo.n_stages > 1:
            head = (
                geo.stage_titles[stage] if stage < len(geo.stage_titles) else f"stage {stage + 1}"
            )
            lines.insert(0, head)
        w = max(len(line) for line in lines)
        blocks.append([line.ljust(w) for line in lines])
    height = max(len(b) for b in blocks)
    out = []
    for k in range(height):
        out.append("   ".join(b[k] if k < len(b) else " " * len(b[0]) for b in blocks).rstrip())
    return "\n".join(out)


def policy_text(mdp: MDP, policy: Any) -> str:
    """The policy as arrows on the grid (``○`` = NoOp, ``#`` = obstacle); stages side by side.

    A stochastic policy shows its most probable action. A model without grid geometry is
    listed state by state with the action labels. Cost ``O(S*A)``.

    Parameters
    ----------
    mdp : MDP
        The model; drawn on its grid if it has one.
    policy : (S,) int array or (S, A) array
        Actions, or action probabilities.

    Returns
    -------
    str
        One line per grid row (or per state), no trailing newline.

    Raises
    ------
    ValidationError
        If ``mdp`` is not an MDP or ``policy`` is not a valid policy of it.

    Examples
    --------
    >>> from mdpkit import worlds, value_iteration
    >>> m = worlds.lab("deterministic")
    >>> print(policy_text(m, value_iteration(m).policy))
    ↓ ↓ ↓ ↓
    ↓ ↓ ↓ ↓
    ↓ ↓ ↓ ↓
    → → → ○
    """
    mdp = require_mdp(mdp)
    pol = as_policy(mdp, policy)
    acts = pol if pol.ndim == 1 else np.argmax(pol, axis=1)
    if mdp.geometry is None:
        return _panels(mdp, [mdp.action_labels[a] for a in acts], 1)
    symbols = [SYMBOLS[a] if a < len(SYMBOLS) else str(a) for a in acts]
    return _panels(mdp, symbols, 1)


def values_text(mdp: MDP, V: Any, fmt: str = "{:.3f}") -> str:
    """A per-state quantity printed on the grid; stages side by side.

    Parameters
    ----------
    mdp : MDP
        The model; drawn on its grid if it has one, else listed state by state.
    V : (S,) array
        The finite quantity printed.
    fmt : str
        Format of each entry, e.g. ``"{:.3f}"``.

    Returns
    -------
    str
        One line per grid row (or per state), entries centred in equal widths.

    Raises
    ------
    ValidationError
        If ``mdp`` is not an MDP, ``V`` is not a finite ``(S,)`` array or ``fmt`` cannot
        format a number.

    Examples
    --------
    >>> import numpy as np
    >>> from mdpkit import worlds
    >>> print(values_text(worlds.lab("hard_obstacle"), np.arange(15), "{:.0f}"))
    0  4  8  11
    1  5  ## 12
    2  6  9  13
    3  7  10 14
    """
    mdp = require_mdp(mdp)
    arr = finite_array(V, "V", (mdp.n_states,))
    fmt = format_string(fmt, "fmt")
    texts = [fmt.format(v) for v in arr]
    width = max(len(t) for t in texts)
    return _panels(mdp, texts, width)
