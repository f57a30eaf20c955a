"""Figures: policies and values on grids, learning curves, scaling plots, IRL and beliefs.

Every function draws with matplotlib's object API (no pyplot state), takes an optional
``ax`` and returns the :class:`matplotlib.figure.Figure`; :func:`save` writes a PNG atomically.
"""

from __future__ import annotations

from mdpkit.plot.grid import policy, save, values
from mdpkit.plot.text import policy_text, values_text

__all__ = ["policy", "policy_text", "save", "values", "values_text"]
from mdpkit.plot.scaling import scaling_curve as scaling_curve
from mdpkit.plot.irl import irl_comparison as irl_comparison
from mdpkit.plot.learning import learning_curve as learning_curve
from mdpkit.plot.belief import belief_episode as belief_episode
