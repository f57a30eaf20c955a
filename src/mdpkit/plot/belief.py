"""Beliefs along one POMDP episode, drawn as heat maps over the grid."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from mdpkit._validate import choice, instance, integer, require_pomdp
from mdpkit.errors import ValidationError
from mdpkit.model import POMDP
from mdpkit.plot.grid import values
from mdpkit.pomdp.evaluate import EpisodeTrace

__all__ = ["belief_episode"]

#: Colour of the marker on the true (hidden) state.
TRUE_STATE = "#ff7f0e"


def _pick_steps(beliefs: np.ndarray, max_panels: int) -> list[int]:
    """Evenly spaced steps up to the first certain belief (nothing changes after it)."""
    certain = np.flatnonzero(beliefs.max(axis=1) >= 1.0 - 1e-9)
    last = int(certain[0]) if certain.size else beliefs.shape[0] - 1
    if last + 1 <= max_panels:
        return list(range(last + 1))
    return sorted({int(round(t)) for t in np.linspace(0, last, max_panels)})


def belief_episode(
    pomdp: POMDP,
    trace: Any,
    *,
    steps: Sequence[int] | None = None,
    max_panels: int = 8,
    columns: int = 4,
    title: str | None = None,
    cmap: str = "viridis",
) -> Figure:
    """Heat maps of the belief ``b_t`` over the grid at several steps of one episode.

    Each panel is :func:`mdpkit.plot.values` of ``b_t`` on a common 0..1 colour scale,
    titled with the step, the action that led there and the observation received; a ring
    marks the true hidden state. Cost ``O(S)`` patches per panel.

    Parameters
    ----------
    pomdp : POMDP
        A POMDP over a grid world (e.g. :func:`mdpkit.worlds.lab_pomdp`).
    trace : EpisodeTrace
        From :func:`mdpkit.pomdp.simulate_episode`.
    steps : sequence of int, optional
        Which ``t`` in ``0..H`` to draw; default up to ``max_panels`` evenly spaced steps
        from the start to the first step where the belief is certain.
    max_panels : int
        Most panels drawn when ``steps`` is not given (``>= 1``).
    columns : int
        Panels per row (``>= 1``).
    title : str, optional
        Figure title; default names the discounted return.
    cmap : str
        A matplotlib colormap name.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ValidationError
        If ``pomdp`` is not a POMDP over a single-stage grid, ``trace`` is not an
        EpisodeTrace of it, a step is out of range, or an option is of the wrong type.

    Examples
    --------
    >>> from mdpkit import worlds, qmdp_policy
    >>> from mdpkit.pomdp import simulate_episode
    >>> p = worlds.lab_pomdp()
    >>> trace = simulate_episode(p, qmdp_policy(p), horizon=4, rng=0)
    >>> fig = belief_episode(p, trace, steps=[0, 1])
    >>> fig.axes[0].get_title()
    't = 0 (start)'
    """
    pomdp = require_pomdp(pomdp)
    instance(trace, "trace", EpisodeTrace, "an EpisodeTrace from mdpkit.pomdp.simulate_episode")
    max_panels = integer(max_panels, "max_panels")
    columns = integer(columns, "columns")
    from matplotlib import colormaps

    cmap = choice(cmap, "cmap", sorted(colormaps))
    mdp = pomdp.mdp
    geo = mdp.geometry
    if geo is None or geo.n_stages != 1:
        raise ValidationError(
            "belief_episode needs a POMDP over a single-stage grid world (e.g. worlds.lab_pomdp())"
        )
    beliefs = np.asarray(trace.beliefs, dtype=np.float64)
    if beliefs.ndim != 2 or beliefs.shape[1] != mdp.n_states:
        raise ValidationError(
            f"trace.beliefs must have shape (H+1, {mdp.n_states}), got {beliefs.shape}"
        )
    n = beliefs.shape[0]
    if steps is None:
        chosen = _pick_steps(beliefs, max_panels)
    else:
        instance(steps, "steps", (Sequence, np.ndarray), "a sequence of int steps")
        chosen = [integer(t, f"steps[{k}]", minimum=0, maximum=n - 1) for k, t in enumerate(steps)]
    if not chosen:
        raise ValidationError("steps is empty: give at least one step to draw")
    cols = max(1, min(columns, len(chosen)))
    rows = -(-len(chosen) // cols)
    fig = Figure(figsize=(2.6 * cols + 0.8, 2.8 * rows + 0.4), layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, cols)).reshape(-1)
    for ax in axes[len(chosen) :]:
        ax.set_axis_off()
    for ax, t in zip(axes, chosen, strict=False):
        if t == 0:
            head = "t = 0 (start)"
        else:
            a = mdp.action_labels[int(trace.actions[t - 1])]
            z = pomdp.observation_labels[int(trace.observations[t - 1])]
            head = f"t = {t}: {a}, saw {z}"
        values(
            mdp,
            beliefs[t],
            ax=ax,
            title=head,
            cmap=cmap,
            vmin=0.0,
            vmax=1.0,
            colorbar=False,
            fmt="{:.2f}",
        )
        i, j = geo.cells[int(trace.states[t])]
        ax.add_patch(Circle((j + 0.5, i + 0.5), 0.38, fill=False, lw=2.5, edgecolor=TRUE_STATE))
    fig.colorbar(
        ScalarMappable(norm=Normalize(0.0, 1.0), cmap=cmap),
        ax=list(axes),
        shrink=0.8,
        label="belief b(x)",
    )
    fig.suptitle(
        title
        or f"Belief along one episode (ring: true state; return "
        f"{float(trace.discounted_return):.3f})",
        fontsize=11,
    )
    return fig
