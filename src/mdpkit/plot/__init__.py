"""Figures: policies and values on grids, learning curves, scaling plots, IRL and beliefs.

Every function draws with matplotlib's object API (no pyplot state), takes an optional
``ax`` and returns the :class:`matplotlib.figure.Figure`; :func:`save` writes a PNG atomically.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from mdpkit._lazy import attach

if TYPE_CHECKING:
    # The public names, imported on first access (mdpkit._lazy reads this block): the text
    # renderings need no matplotlib.
    from mdpkit.plot.belief import belief_episode
    from mdpkit.plot.grid import policy, policy_differences, save, values
    from mdpkit.plot.irl import irl_comparison, reward_per_action
    from mdpkit.plot.learning import error_bar_curves, learning_curve
    from mdpkit.plot.scaling import scaling_curve
    from mdpkit.plot.text import policy_text, values_text

__getattr__, __dir__ = attach(__name__, __file__)

__all__ = [
    "belief_episode",
    "error_bar_curves",
    "irl_comparison",
    "learning_curve",
    "policy",
    "policy_differences",
    "policy_text",
    "reward_per_action",
    "save",
    "scaling_curve",
    "values",
    "values_text",
]
