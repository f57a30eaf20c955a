"""Policies and per-state quantities drawn on a grid world (matplotlib object API).

Cells follow the handout's figures: obstacle black, puddle red, goal shaded, each state
labelled with its lab number in the top-left corner. Multi-stage (task-augmented) models
get one panel per stage, side by side, titled with the goal that stage heads for.
"""

from __future__ import annotations

import io as _io
from collections.abc import Sequence
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.patches import Circle, FancyArrow, Rectangle

from mdpkit._util import atomic_write
from mdpkit._validate import (
    as_policy,
    boolean,
    choice,
    finite_array,
    format_string,
    instance,
    integer,
    nonnegative,
    positive,
    real,
    require_mdp,
)
from mdpkit.errors import ValidationError
from mdpkit.model import MDP, Grid
from mdpkit.planning.kernels import TIE_TOL, optimal_actions

__all__ = ["grid_axes", "policy", "policy_differences", "save", "single_axes", "values"]

OBSTACLE = "#111111"
PUDDLE = "#e05555"
GOAL = "#b9dfb4"
FREE = "#ffffff"
ARROW = "#1f3b73"
#: Frame of a state whose action is not optimal.
WRONG = "#f08c00"
#: Frame of a state whose action differs from the reference but is tied optimal.
TIED_FRAME = "#3a7dd8"
#: Colour of the tied alternatives drawn beside the chosen action.
TIED = "#7f9fd4"
_DIRS = {0: (0.0, -1.0), 1: (0.0, 1.0), 2: (1.0, 0.0), 3: (-1.0, 0.0)}  # (dx, dy), y down


def _geometry(mdp: MDP) -> Grid:
    if mdp.geometry is None:
        raise ValidationError(
            "this model has no grid geometry to draw on (build it with mdpkit.worlds.grid)"
        )
    return mdp.geometry


def grid_axes(
    n_panels: int, ax: Any = None, *, panel_size: float = 3.6
) -> tuple[Figure, list[Axes]]:
    """A figure with ``n_panels`` axes side by side, or the caller's axes (one per panel).

    Parameters
    ----------
    n_panels : int
        Number of panels (one per stage of a task-augmented world).
    ax : Axes or sequence of Axes, optional
        The caller's axes, ``n_panels`` of them; default a new figure.
    panel_size : float
        Inches per panel of a new figure.

    Returns
    -------
    fig : matplotlib.figure.Figure
        The new figure, or the figure holding the caller's axes.
    axes : list of Axes
        ``n_panels`` axes, left to right.

    Raises
    ------
    ValidationError
        If ``n_panels`` is not a positive integer, ``panel_size`` is not positive, or
        ``ax`` is not ``n_panels`` matplotlib axes.

    Examples
    --------
    >>> fig, axes = grid_axes(3)
    >>> len(axes), len(fig.axes)
    (3, 3)
    """
    n_panels = integer(n_panels, "n_panels")
    panel_size = positive(panel_size, "panel_size")
    if ax is None:
        fig = Figure(figsize=(panel_size * n_panels + 0.4, panel_size + 0.5), layout="constrained")
        axes = list(np.atleast_1d(fig.subplots(1, n_panels)))
        return fig, axes
    many = isinstance(ax, (Sequence, np.ndarray)) and not isinstance(ax, str)
    axes = list(ax) if many else [ax]
    for a_x in axes:
        instance(a_x, "ax", Axes, "a matplotlib Axes or a sequence of them")
    if len(axes) != n_panels:
        raise ValidationError(f"ax must hold {n_panels} axes (one per stage), got {len(axes)}")
    return _figure_of(axes[0]), axes


def _figure_of(ax: Axes) -> Figure:
    """The top-level figure holding ``ax`` (through a subfigure if there is one)."""
    parent = ax.figure
    return parent if isinstance(parent, Figure) else parent.figure


def single_axes(
    ax: Any = None, *, figsize: tuple[float, float] = (6.4, 4.2)
) -> tuple[Figure, Axes]:
    """A new figure with one axes of ``figsize`` inches, or the caller's axes and its figure.

    Parameters
    ----------
    ax : Axes, optional
        The caller's axes; default a new figure.
    figsize : (float, float)
        Width and height in inches of a new figure.

    Returns
    -------
    fig : matplotlib.figure.Figure
    ax : matplotlib.axes.Axes

    Raises
    ------
    ValidationError
        If ``ax`` is neither ``None`` nor a matplotlib Axes.

    Examples
    --------
    >>> fig, ax = single_axes()
    >>> fig.axes == [ax]
    True
    """
    if ax is None:
        fig = Figure(figsize=figsize, layout="constrained")
        return fig, fig.add_subplot()
    instance(ax, "ax", Axes, "a matplotlib Axes")
    return _figure_of(ax), ax


def _draw_cells(ax: Axes, geo: Grid, stage: int, fill: dict[tuple[int, int], Any] | None) -> None:
    """Background of one panel: cell colours, borders, state labels."""
    goals = set(geo.goal_cells(stage))
    for i, row in enumerate(geo.layout):
        for j, c in enumerate(row):
            if c == "#":
                color = OBSTACLE
            elif fill is not None and (i, j) in fill:
                color = fill[(i, j)]
            elif c == "~":
                color = PUDDLE
            elif (i, j) in goals:
                color = GOAL
            else:
                color = FREE
            ax.add_patch(Rectangle((j, i), 1, 1, facecolor=color, edgecolor="#555555", lw=1.0))
    if fill is not None:
        for i, j in goals:
            ax.add_patch(
                Rectangle((j + 0.04, i + 0.04), 0.92, 0.92, fill=False, edgecolor="#2a8a2a", lw=2.5)
            )
        for i, j in geo.cells_of("~"):
            ax.add_patch(
                Rectangle(
                    (j + 0.04, i + 0.04), 0.92, 0.92, fill=False, edgecolor=PUDDLE, lw=2.5, ls="--"
                )
            )
    for x, (i, j) in enumerate(geo.cells):
        ax.text(
            j + 0.06,
            i + 0.08,
            str(x + 1),
            fontsize=7,
            ha="left",
            va="top",
            color="#333333",
            bbox={"boxstyle": "round,pad=0.1", "fc": "white", "ec": "none", "alpha": 0.8},
        )
    ax.set_xlim(0, geo.n_cols)
    ax.set_ylim(geo.n_rows, 0)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def _stage_title(geo: Grid, stage: int, title: str | None) -> str | None:
    if geo.n_stages > 1:
        head = geo.stage_titles[stage] if stage < len(geo.stage_titles) else f"stage {stage + 1}"
        return f"{title}: {head}" if title else head
    return title


def _tied_glyph(ax: Any, a: int, cx: float, cy: float) -> None:
    """A light arrow from the cell centre (a move) or a dashed ring (NoOp, or any other action)."""
    if a in _DIRS:
        dx, dy = _DIRS[a]
        ax.add_patch(
            FancyArrow(
                cx + 0.12 * dx,
                cy + 0.12 * dy,
                0.26 * dx,
                0.26 * dy,
                width=0.04,
                head_width=0.14,
                head_length=0.1,
                length_includes_head=True,
                color=TIED,
            )
        )
    else:
        ax.add_patch(Circle((cx, cy), 0.25, fill=False, lw=1.8, ls="--", edgecolor=TIED))


def policy(
    mdp: MDP,
    policy: Any,
    ax: Any = None,
    *,
    title: str | None = None,
    Q: Any = None,
    tol: float = TIE_TOL,
) -> Figure:
    """Draw a policy on the grid: arrows for N/S/E/W, a ring for NoOp.

    A stochastic policy draws every action it takes, the arrow length and the ring size
    scaled by the probability. A task-augmented world gets one panel per stage. With ``Q``,
    every state whose best actions are tied (:func:`~mdpkit.planning.kernels.optimal_actions`
    of ``Q``, within ``tol``) gets a dashed blue frame, as in :func:`policy_differences`, and
    its other tied actions are drawn light; the x-label counts those states. Cost
    ``O(S*A)`` patches.

    Parameters
    ----------
    mdp : MDP
        A grid world (built by :func:`mdpkit.worlds.grid`, one stage or several).
    policy : (S,) int array or (S, A) array
        Actions, or action probabilities (rows summing to 1).
    ax : Axes or sequence of Axes, optional
        One per stage; default a new figure.
    title : str, optional
        Panel title (prefixed to the stage's goal on multi-stage worlds).
    Q : (S, A) array, optional
        Action values whose ties are marked (see above).
    tol : float
        Tie tolerance on ``Q``, ``>= 0``.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ValidationError
        If ``mdp`` is not an MDP with grid geometry, ``policy`` is not a valid policy of it,
        ``ax`` does not hold one axes per stage, ``Q`` is not a finite ``(S, A)`` array or
        ``tol`` is not a number ``>= 0``.

    Examples
    --------
    >>> from mdpkit import worlds, policy_iteration
    >>> m = worlds.lab("deterministic")
    >>> fig = policy(m, policy_iteration(m).policy, title="optimal")
    >>> fig.axes[0].get_title()
    'optimal'
    >>> policy(m, policy_iteration(m).policy, Q=policy_iteration(m).Q).axes[0].get_xlabel()
    'dashed frame: tied best actions (others light), 9 states'
    """
    mdp = require_mdp(mdp)
    geo = _geometry(mdp)
    pol = as_policy(mdp, policy)
    tol = nonnegative(tol, "tol")
    best = (
        None
        if Q is None
        else optimal_actions(finite_array(Q, "Q", (mdp.n_states, mdp.n_actions)), tol)
    )
    probs = np.eye(mdp.n_actions)[pol] if pol.ndim == 1 else pol
    fig, axes = grid_axes(geo.n_stages, ax)
    S = geo.n_cells
    for stage, a_x in enumerate(axes):
        _draw_cells(a_x, geo, stage, None)
        for x, (i, j) in enumerate(geo.cells):
            cx, cy = j + 0.5, i + 0.5
            on_dark = geo.layout[i][j] == "~"
            color = "white" if on_dark else ARROW
            p = probs[stage * S + x]
            for a, (dx, dy) in _DIRS.items():
                if a < mdp.n_actions and p[a] > 1e-9:
                    length = 0.36 * p[a]
                    back = 0.5 * length if p[a] > 1 - 1e-9 else 0.0
                    a_x.add_patch(
                        FancyArrow(
                            cx - dx * back,
                            cy - dy * back,
                            dx * length,
                            dy * length,
                            width=0.05,
                            head_width=0.17,
                            head_length=min(0.13, length * 0.9),
                            length_includes_head=True,
                            color=color,
                        )
                    )
            if mdp.n_actions > 4 and p[4] > 1e-9:
                a_x.add_patch(
                    Circle((cx, cy), 0.07 + 0.09 * p[4], fill=False, lw=2.2, edgecolor=color)
                )
        t = _stage_title(geo, stage, title)
        if t:
            a_x.set_title(t, fontsize=10)
    if best is not None:
        tied = np.flatnonzero(best.sum(axis=1) > 1)
        for state in tied:
            stage, cell = divmod(int(state), S)
            i, j = (int(v) for v in geo.cells[cell])
            a_x = axes[stage]
            a_x.add_patch(
                Rectangle(
                    (j + 0.05, i + 0.05),
                    0.9,
                    0.9,
                    fill=False,
                    lw=2.0,
                    ls="--",
                    edgecolor=TIED_FRAME,
                )
            )
            chosen = int(np.argmax(probs[state]))
            for act in np.flatnonzero(best[state]):
                if int(act) != chosen:
                    _tied_glyph(a_x, int(act), j + 0.5, i + 0.5)
        for stage, a_x in enumerate(axes):
            n = int(np.count_nonzero(tied // S == stage))
            label = f"dashed frame: tied best actions (others light), {n} states"
            a_x.set_xlabel(label, fontsize=8)
    return fig


_draw_policy = policy


def policy_differences(
    mdp: MDP,
    policy: Any,
    reference: Any,
    Q_star: Any,
    ax: Any = None,
    *,
    title: str | None = None,
    tol: float = TIE_TOL,
) -> Figure:
    """Draw ``policy`` and frame every state where it differs from ``reference``.

    A state whose action is not among :func:`mdpkit.planning.kernels.optimal_actions` of
    ``Q_star`` (the tie rule) gets a solid orange frame; a state whose action differs from
    ``reference`` but is tied optimal gets a dashed blue frame. The x-label counts both.
    Cost ``O(S*A)`` plus the drawing.

    Parameters
    ----------
    mdp : MDP
        A grid world (one stage or several).
    policy, reference : (S,) int array
        The policy drawn and the optimal policy it is compared with.
    Q_star : (S, A) array
        The optimal action values that decide optimality and ties.
    ax : Axes or sequence of Axes, optional
        One per stage; default a new figure.
    title : str, optional
        Panel title.
    tol : float
        Tie tolerance, ``>= 0`` (default :data:`~mdpkit.planning.kernels.TIE_TOL`).

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ValidationError
        If ``mdp`` is not an MDP with grid geometry, a policy is not ``(S,)`` actions,
        ``Q_star`` is not a finite ``(S, A)`` array or ``tol`` is not a number ``>= 0``.

    Examples
    --------
    >>> from mdpkit import worlds, policy_iteration
    >>> m = worlds.lab("deterministic")
    >>> sol = policy_iteration(m)
    >>> other = sol.policy.copy(); other[0] = 2   # E at state 1: tied with S
    >>> fig = policy_differences(m, other, sol.policy, sol.Q)
    >>> fig.axes[0].get_xlabel()
    'not optimal: 0 · other tied optimal action: 1'
    """
    mdp = require_mdp(mdp)
    tol = nonnegative(tol, "tol")
    geo = _geometry(mdp)
    pol = np.asarray(as_policy(mdp, policy, "policy"))
    ref = np.asarray(as_policy(mdp, reference, "reference"))
    if pol.ndim != 1 or ref.ndim != 1:
        raise ValidationError("policy and reference must be (S,) arrays of actions")
    Q = finite_array(Q_star, "Q_star", (mdp.n_states, mdp.n_actions))
    fig = _draw_policy(mdp, pol, ax, title=title)
    axes = grid_axes(geo.n_stages, ax)[1] if ax is not None else fig.axes[: geo.n_stages]
    good = optimal_actions(Q, tol)[np.arange(mdp.n_states), pol]
    differ = pol != ref
    S = geo.n_cells
    for x in np.flatnonzero(differ | ~good):
        stage, cell = divmod(int(x), S)
        i, j = (int(v) for v in geo.cells[cell])
        wrong = not good[x]
        axes[stage].add_patch(
            Rectangle(
                (j + 0.05, i + 0.05),
                0.9,
                0.9,
                fill=False,
                lw=3.0,
                edgecolor=WRONG if wrong else TIED_FRAME,
                ls="-" if wrong else "--",
            )
        )
    n_wrong = int(np.count_nonzero(~good))
    n_tied = int(np.count_nonzero(differ & good))
    for a_x in axes:
        a_x.set_xlabel(f"not optimal: {n_wrong} · other tied optimal action: {n_tied}", fontsize=8)
    return fig


def values(
    mdp: MDP,
    V: Any,
    ax: Any = None,
    *,
    title: str | None = None,
    cmap: str = "viridis",
    annotate: bool = True,
    fmt: str = "{:.2f}",
    vmin: float | None = None,
    vmax: float | None = None,
    colorbar: bool = True,
) -> Figure:
    """Heat map of a per-state quantity ``V`` ``(S,)`` (values, rewards, beliefs) on the grid.

    Obstacles stay black; the goal gets a green frame and a puddle a red dashed frame. A
    task-augmented world gets one panel per stage on a common colour scale. Cost ``O(S)``
    patches.

    Parameters
    ----------
    mdp : MDP
        A grid world (one stage or several).
    V : (S,) array
        The finite quantity drawn.
    ax : Axes or sequence of Axes, optional
        One per stage; default a new figure.
    title : str, optional
        Panel title.
    cmap : str
        A matplotlib colormap name.
    annotate : bool
        Write each value in its cell.
    fmt : str
        Format of the annotations, e.g. ``"{:.2f}"``.
    vmin, vmax : float, optional
        Ends of the colour scale; default the smallest and largest entry of ``V``.
    colorbar : bool
        Add a colour bar.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ValidationError
        If ``mdp`` is not an MDP with grid geometry, ``V`` is not a finite ``(S,)`` array,
        or an option is of the wrong type (``cmap`` unknown, ``vmin`` not a number, ...).

    Examples
    --------
    >>> import numpy as np
    >>> from mdpkit import worlds
    >>> m = worlds.lab("hard_obstacle")
    >>> fig = values(m, np.arange(15.0), fmt="{:.0f}")
    >>> len(fig.axes)   # the grid and its colour bar
    2
    """
    mdp = require_mdp(mdp)
    geo = _geometry(mdp)
    arr = finite_array(V, "V", (mdp.n_states,))
    from matplotlib import colormaps

    cmap = choice(cmap, "cmap", sorted(colormaps))
    annotate = boolean(annotate, "annotate")
    colorbar = boolean(colorbar, "colorbar")
    fmt = format_string(fmt, "fmt")
    vmin = None if vmin is None else real(vmin, "vmin")
    vmax = None if vmax is None else real(vmax, "vmax")
    fig, axes = grid_axes(geo.n_stages, ax)
    lo = float(np.min(arr)) if vmin is None else vmin
    hi = float(np.max(arr)) if vmax is None else vmax
    if hi <= lo:
        hi = lo + 1.0
    norm = Normalize(lo, hi)
    from matplotlib.cm import ScalarMappable

    cm = colormaps[cmap]
    S = geo.n_cells
    for stage, a_x in enumerate(axes):
        vals = arr[stage * S : (stage + 1) * S]
        fill = {(int(i), int(j)): cm(norm(v)) for (i, j), v in zip(geo.cells, vals, strict=True)}
        _draw_cells(a_x, geo, stage, fill)
        if annotate:
            for (i, j), v in zip(geo.cells, vals, strict=True):
                shade = norm(v)
                a_x.text(
                    j + 0.5,
                    i + 0.55,
                    fmt.format(v),
                    ha="center",
                    va="center",
                    fontsize=8,
                    color="white" if shade < 0.55 else "black",
                )
        t = _stage_title(geo, stage, title)
        if t:
            a_x.set_title(t, fontsize=10)
    if colorbar:
        fig.colorbar(ScalarMappable(norm=norm, cmap=cm), ax=axes, shrink=0.8)
    return fig


def save(fig: Figure, path: str | Path, *, dpi: int = 120) -> Path:
    """Write ``fig`` as a PNG at ``path`` atomically (all or nothing); return the path.

    The image is rendered in memory first, then written through
    :func:`mdpkit._util.atomic_write`: an existing file is replaced only by a complete one.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure to write.
    path : str or Path
        Destination file; its folder must exist.
    dpi : int
        Resolution, ``>= 1``.

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    ValidationError
        If ``fig`` is not a matplotlib Figure, ``path`` not a path, ``dpi`` not a positive
        integer, or the folder does not exist.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from mdpkit import worlds
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> save(values(worlds.lab("deterministic"), range(16)), folder / "v.png").name
    'v.png'
    """
    instance(fig, "fig", Figure, "a matplotlib Figure")
    instance(path, "path", (str, PathLike), "a file path (str or os.PathLike)")
    dpi = integer(dpi, "dpi")
    buf = _io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    data = buf.getvalue()
    return atomic_write(path, lambda fh: fh.write(data))
