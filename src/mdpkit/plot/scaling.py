"""The scaling plot of assignment 1.3 (f): solve time and states against task length."""

from __future__ import annotations

from matplotlib.axes import Axes
from matplotlib.figure import Figure

from mdpkit._validate import instance
from mdpkit.plot.grid import single_axes
from mdpkit.scaling import ScalingResult

__all__ = ["scaling_curve"]

TIME = "#1f3b73"
STATES = "#c0602a"


def scaling_curve(
    result: ScalingResult, ax: Axes | None = None, *, title: str | None = None
) -> Figure:
    """Draw the median solve time against task length, with the number of states.

    Each repeat is a faint dot, the median a line (left axis, seconds); the states ``L * S``
    are a dashed line on a second axis on the right. Cost ``O(K * R)`` points.

    Parameters
    ----------
    result : ScalingResult
        From :func:`mdpkit.scaling.scaling_study`.
    ax : matplotlib Axes, optional
        Draw into these axes (a twin axis is added for the states); default a new figure.
    title : str, optional
        Axes title; default names the planner and the repeats.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ValidationError
        If ``result`` is not a ScalingResult or ``ax`` is not an Axes.

    Examples
    --------
    >>> from mdpkit import worlds
    >>> from mdpkit.scaling import scaling_study
    >>> study = scaling_study(worlds.lab("deterministic"), max_goals=2, repeats=1)
    >>> fig = scaling_curve(study)
    >>> fig.axes[0].get_xlabel()
    'task length (number of goals)'
    """
    instance(result, "result", ScalingResult, "a ScalingResult from mdpkit.scaling.scaling_study")
    fig, ax = single_axes(ax)
    for row in result.rows:
        ax.scatter(
            [row.length] * len(row.seconds), row.seconds, s=12, color=TIME, alpha=0.3, linewidths=0
        )
    lengths = result.lengths
    ax.plot(lengths, result.median_seconds, "-o", color=TIME, lw=2, ms=5, label="median solve time")
    ax.set_xlabel("task length (number of goals)")
    ax.set_ylabel("solve time (s)", color=TIME)
    ax.tick_params(axis="y", colors=TIME)
    ax.set_ylim(bottom=0)
    ax.set_xticks(lengths)
    ax.grid(True, alpha=0.3)
    twin = ax.twinx()
    twin.plot(lengths, result.n_states, "--s", color=STATES, lw=1.5, ms=4, label="states")
    twin.set_ylabel("states", color=STATES)
    twin.tick_params(axis="y", colors=STATES)
    twin.set_ylim(bottom=0)
    handles = ax.get_legend_handles_labels()[0] + twin.get_legend_handles_labels()[0]
    ax.legend(handles=handles, loc="upper left", fontsize=9)
    name = result.method.replace("_", " ")
    ax.set_title(
        title
        if title is not None
        else f"Sequential tasks: {name}, median of {result.repeats} random goal sequences",
        fontsize=10,
    )
    return fig
