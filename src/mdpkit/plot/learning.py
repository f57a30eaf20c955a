"""Learning curves of the sample-based learners: error against samples, log-log axes."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from mdpkit._typing import FloatArray
from mdpkit._validate import boolean, finite_array, instance
from mdpkit.errors import ValidationError
from mdpkit.learning.result import Estimate, History
from mdpkit.plot.grid import single_axes

__all__ = ["error_bar_curves", "learning_curve"]

NAMES = {"td0": "TD(0)", "td_lambda": "TD(λ)", "q_learning": "Q-learning", "rtdp": "RTDP"}


def _history(item: Any, label: str) -> History:
    hist = item.history if isinstance(item, Estimate) else item
    if not isinstance(hist, History):
        raise ValidationError(
            f"{label} must be an Estimate or a History from mdpkit.learning, "
            f"got {type(item).__name__}"
        )
    if hist.error is None:
        raise ValidationError(
            f"{label} has no error curve: pass reference= (the exact V or Q) to the learner"
        )
    return hist


def learning_curve(
    results: Estimate | History | Mapping[str, Estimate | History],
    ax: Axes | None = None,
    *,
    title: str | None = None,
) -> Figure:
    """Draw ``max |estimate - exact|`` against the number of samples, log-log.

    Parameters
    ----------
    results : Estimate, History, or mapping of label to either
        Learner results run with ``reference=``; a mapping draws one labelled curve each.
    ax : matplotlib Axes, optional
        Draw into these axes; default a new figure.
    title : str, optional
        Axes title; default names the algorithm.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ValidationError
        If a result is not an Estimate or History, has no error curve (run without
        ``reference=``), ``results`` is an empty mapping or ``ax`` is not an Axes.

    Examples
    --------
    >>> from mdpkit import worlds, policy_iteration, q_learning
    >>> m = worlds.lab("stochastic")
    >>> est = q_learning(m, n_steps=20_000, rng=0, reference=policy_iteration(m).Q)
    >>> fig = learning_curve(est)
    >>> fig.axes[0].get_xscale()
    'log'
    """
    if isinstance(results, Mapping):
        if not results:
            raise ValidationError("results is an empty mapping: nothing to draw")
        items = [(str(k), v) for k, v in results.items()]
    else:
        name = results.algorithm if isinstance(results, Estimate) else "estimate"
        items = [(NAMES.get(name, name), results)]
    curves = [(lab, _history(v, f"results[{lab!r}]")) for lab, v in items]
    fig, ax = single_axes(ax)
    positive = True
    for lab, hist in curves:
        err = np.asarray(hist.error, dtype=np.float64)
        positive &= bool(np.all(err > 0))
        ax.plot(hist.steps, err, "-", lw=1.8, label=lab)
    ax.set_xscale("log")
    ax.set_yscale("log" if positive else "symlog", **({} if positive else {"linthresh": 1e-6}))
    ax.set_xlabel("samples")
    ax.set_ylabel("max-norm error")
    ax.grid(True, which="both", alpha=0.3)
    if len(curves) > 1:
        ax.legend(fontsize=9)
    if title is None:
        title = f"Learning curve: {curves[0][0]}" if len(curves) == 1 else "Learning curves"
    ax.set_title(title, fontsize=10)
    return fig


def error_bar_curves(
    x: Sequence[float],
    series: Mapping[str, Any],
    ax: Axes | None = None,
    *,
    xlabel: str = "",
    ylabel: str = "",
    title: str | None = None,
    logx: bool = False,
    logy: bool = False,
) -> Figure:
    r"""Mean over repeats with error bars of one standard error, one curve per series.

    Each series is an array ``(R, len(x))``: ``R`` repeats (seeds) of a quantity measured at
    every ``x``. The curve is the mean over repeats; the bars are
    :math:`\pm s / \sqrt{R}` with ``s`` the sample standard deviation (no bar for ``R = 1``).

    Parameters
    ----------
    x : sequence of float
        The common abscissae.
    series : mapping of label to (R, len(x)) array
        The measurements.
    ax : matplotlib Axes, optional
        Draw into these axes; default a new figure.
    xlabel, ylabel, title : str
        Axis labels and the title.
    logx, logy : bool
        Logarithmic axes.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ValidationError
        If ``x`` is not a finite 1-D sequence, ``series`` is not a non-empty mapping, an
        entry is not a finite array with ``len(x)`` columns, ``logx`` or ``logy`` is not a
        bool, or ``ax`` is not an Axes.

    Examples
    --------
    >>> import numpy as np
    >>> fig = error_bar_curves([1, 2, 3], {"a": np.array([[1.0, 2, 3], [3, 2, 1]])})
    >>> [round(float(v), 1) for v in fig.axes[0].lines[0].get_ydata()]
    [2.0, 2.0, 2.0]
    """
    xs = finite_array(x, "x")
    if xs.ndim != 1:
        raise ValidationError(f"x must be a sequence of numbers (1-D), got shape {xs.shape}")
    instance(series, "series", Mapping, "a mapping of label to (R, len(x)) arrays")
    if not series:
        raise ValidationError("series is empty: nothing to draw")
    logx = boolean(logx, "logx")
    logy = boolean(logy, "logy")
    data_of: dict[Any, FloatArray] = {}
    for label, data in series.items():
        arr = np.atleast_2d(finite_array(data, f"series[{label!r}]"))
        if arr.ndim != 2:
            raise ValidationError(
                f"series[{label!r}] must be an (R, len(x)) array, got shape {arr.shape}"
            )
        if arr.shape[1] != xs.size:
            raise ValidationError(
                f"series[{label!r}] has {arr.shape[1]} columns, expected len(x) = {xs.size}"
            )
        data_of[label] = arr
    fig, ax = single_axes(ax)
    for label, arr in data_of.items():
        mean = arr.mean(axis=0)
        err = arr.std(axis=0, ddof=1) / np.sqrt(arr.shape[0]) if arr.shape[0] > 1 else None
        ax.errorbar(xs, mean, yerr=err, marker="o", ms=4, lw=1.6, capsize=3, label=f"{label}")
    if logx:
        ax.set_xscale("log")
    if logy:
        ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, which="both", alpha=0.3)
    if len(series) > 1:
        ax.legend(fontsize=9)
    if title:
        ax.set_title(title, fontsize=10)
    return fig
