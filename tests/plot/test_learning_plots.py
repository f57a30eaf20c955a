"""Curves with error bars (src/mdpkit/plot/learning.py)."""

from __future__ import annotations

import numpy as np
import pytest

from mdpkit import MDPKitError, plot


def test_error_bars_are_one_standard_error():
    data = np.array([[1.0, 4.0], [3.0, 4.0], [5.0, 4.0]])
    fig = plot.error_bar_curves([1, 10], {"a": data, "b": data + 1}, logx=True)
    ax = fig.axes[0]
    assert ax.get_xscale() == "log"
    assert list(ax.lines[0].get_ydata()) == [3.0, 4.0]
    bars = ax.containers[0]
    segs = bars.lines[2][0].get_segments()
    half = [abs(s[1][1] - s[0][1]) / 2 for s in segs]
    assert half == pytest.approx([2.0 / np.sqrt(3), 0.0])
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["a", "b"]


def test_error_bars_check_the_columns():
    with pytest.raises(MDPKitError, match="3 columns, expected len"):
        plot.error_bar_curves([1, 2], {"a": np.zeros((2, 3))})
    with pytest.raises(MDPKitError, match="empty"):
        plot.error_bar_curves([1, 2], {})
