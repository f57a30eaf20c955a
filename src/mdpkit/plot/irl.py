"""The inverse-RL figure: true and recovered rewards on the grid, and the induced policy."""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from mdpkit._typing import FloatArray
from mdpkit._validate import finite_array, nonnegative, positive, require_mdp
from mdpkit.errors import ValidationError
from mdpkit.model import MDP
from mdpkit.planning.kernels import TIE_TOL, optimal_actions, policy_optimal
from mdpkit.planning.solve import solve
from mdpkit.plot.grid import TIED as TIED
from mdpkit.plot.grid import _tied_glyph, grid_axes, policy, values

__all__ = ["irl_comparison", "optimal_action_sets", "reward_per_action"]


#: Frame colour of the states whose induced action is not optimal for the true reward.
MISMATCH = "#f08c00"


def optimal_action_sets(Q: FloatArray, tol: float = TIE_TOL) -> FloatArray:
    """``(S, A)`` policy spreading each state's probability evenly over its tied best actions.

    The tied best actions are :func:`mdpkit.planning.kernels.optimal_actions` of ``Q``.

    Parameters
    ----------
    Q : (S, A) array
        Action values.
    tol : float
        Tie tolerance.

    Returns
    -------
    (S, A) float array
        Rows summing to 1, uniform over each state's tied best actions.

    Examples
    --------
    >>> optimal_action_sets(np.array([[1.0, 1.0, 0.0]])).tolist()
    [[0.5, 0.5, 0.0]]
    """
    best = optimal_actions(np.asarray(Q, dtype=np.float64), tol)
    return np.asarray(best / best.sum(axis=1, keepdims=True), dtype=np.float64)


def reward_per_action(
    mdp: MDP,
    r: Any,
    *,
    title: str | None = None,
    panel_size: float = 2.7,
) -> Figure:
    """One grid panel per action: the heat map of ``r(x, a)`` on a common colour scale.

    Shows what a maximum over actions hides, e.g. that the ML IRL reward at the goal is high
    for NoOp only. Each panel is titled with the action and its largest entry.

    Parameters
    ----------
    mdp : MDP
        A single-stage grid world.
    r : (S, A) array
        A reward depending on the action (e.g. from :func:`mdpkit.ml_irl`).
    title : str, optional
        Figure title.
    panel_size : float
        Inches per panel.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ValidationError
        If ``mdp`` is not an MDP with a single-stage grid, ``r`` is not a finite ``(S, A)``
        array or ``panel_size`` is not positive.

    Examples
    --------
    >>> from mdpkit import worlds
    >>> m = worlds.lab("deterministic")
    >>> fig = reward_per_action(m, m.r)
    >>> [ax.get_title() for ax in fig.axes[:5]][-1]
    'NoOp (max 1)'
    """
    mdp = require_mdp(mdp)
    panel_size = positive(panel_size, "panel_size")
    geo = mdp.geometry
    if geo is None or geo.n_stages != 1:
        raise ValidationError("reward_per_action draws single-stage grid worlds")
    arr = finite_array(r, "r")
    if arr.shape != (mdp.n_states, mdp.n_actions):
        raise ValidationError(
            f"r must be a finite array of shape (S, A) = ({mdp.n_states}, {mdp.n_actions}), "
            f"got shape {arr.shape}"
        )
    fig, axes = grid_axes(mdp.n_actions, panel_size=panel_size)
    lo, hi = float(arr.min()), float(arr.max())
    for a, ax in enumerate(axes):
        values(
            mdp,
            arr[:, a],
            ax=ax,
            vmin=lo,
            vmax=hi,
            colorbar=a == mdp.n_actions - 1,
            fmt="{:.2f}",
            title=f"{mdp.action_labels[a]} (max {arr[:, a].max():.3g})",
        )
    if title:
        fig.suptitle(title, fontsize=11)
    return fig


def _state_map(mdp: MDP, r: Any, name: str) -> tuple[FloatArray, bool]:
    """A reward as one number per state, ``max_a r(x, a)``; also whether it varied over actions."""
    arr = finite_array(r, name)
    if arr.shape == (mdp.n_states,):
        return arr, False
    if arr.shape != (mdp.n_states, mdp.n_actions):
        raise ValidationError(
            f"{name} must have shape (S,) = ({mdp.n_states},) or (S, A) = "
            f"({mdp.n_states}, {mdp.n_actions}), got {arr.shape}"
        )
    varies = bool(np.any(arr.max(axis=1) - arr.min(axis=1) > 1e-12))
    return arr.max(axis=1), varies


def irl_comparison(
    mdp: MDP,
    r: Any,
    ax: Any = None,
    *,
    title: str | None = None,
    tol: float = TIE_TOL,
) -> Figure:
    """Three grid panels: the true reward, the recovered reward, and the policy it induces.

    Cost: two solves (:func:`mdpkit.solve`) plus ``O(S*A)`` patches.
    The first two are heat maps of ``max_a r(x, a)`` (a state reward is drawn as is), each with
    its own colour scale. The third draws the optimal policy under the recovered reward (dark,
    ties toward the lowest index) and, in light blue, every other action tied with it (``Q``
    within ``tol`` of the best): the ties that a state-only reward leaves, e.g. NoOp against
    the wall-bumping moves at the goal, or stepping into the puddle beside it, show. States
    where the recovered reward's policy (ties toward the lowest index) takes an action that is
    not optimal for the true reward get an orange frame.

    Parameters
    ----------
    mdp : MDP
        The model with its true reward; needs grid geometry (one stage).
    r : (S,) or (S, A) array
        The recovered reward.
    ax : sequence of three Axes, optional
        Draw into these instead of a new figure.
    title : str, optional
        Figure title.
    tol : float
        Tie tolerance on ``Q``.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ValidationError
        If ``mdp`` is not an MDP with a single-stage grid, ``r`` is not a finite ``(S,)`` or
        ``(S, A)`` array, ``tol`` is not a number ``>= 0`` or ``ax`` is not three axes.

    Examples
    --------
    >>> from mdpkit import worlds
    >>> m = worlds.lab("deterministic")
    >>> fig = irl_comparison(m, m.r.max(axis=1))
    >>> [ax.get_title() for ax in fig.axes[:3]]
    ['true reward (max over actions)', 'recovered reward', 'policy under recovered reward']
    """
    mdp = require_mdp(mdp)
    tol = nonnegative(tol, "tol")
    geo = mdp.geometry
    if geo is None or geo.n_stages != 1:
        raise ValidationError("irl_comparison draws single-stage grid worlds (mdpkit.worlds.grid)")
    true_map, true_varies = _state_map(mdp, mdp.r, "the true reward")
    rec_map, rec_varies = _state_map(mdp, r, "r")
    recovered = mdp.with_reward(r)
    sol = solve(recovered)
    Q_true = solve(mdp).Q
    fig, axes = grid_axes(3, ax)
    values(
        mdp,
        true_map,
        ax=axes[0],
        title="true reward" + (" (max over actions)" if true_varies else ""),
    )
    values(
        mdp,
        rec_map,
        ax=axes[1],
        title="recovered reward" + (" (max over actions)" if rec_varies else ""),
    )
    sets = optimal_action_sets(sol.Q, tol)
    policy(mdp, sol.policy, ax=axes[2], title="policy under recovered reward")
    for x, (i, j) in enumerate(geo.cells):
        for a in np.flatnonzero(sets[x] > 0):
            if a != sol.policy[x]:
                _tied_glyph(axes[2], int(a), float(j) + 0.5, float(i) + 0.5)
    differ = np.flatnonzero(~policy_optimal(Q_true, sol.policy, tol))
    for state in differ:
        row, col = (int(v) for v in geo.cells[state])
        axes[2].add_patch(
            Rectangle((col + 0.05, row + 0.05), 0.9, 0.9, fill=False, edgecolor=MISMATCH, lw=3.0)
        )
    n_ties = int(np.count_nonzero((sets > 0).sum(axis=1) > 1))
    axes[2].set_xlabel(
        f"light: tied actions ({n_ties} states)\n"
        f"orange: not optimal for the true reward ({differ.size} states)",
        fontsize=8,
    )
    if title:
        fig.suptitle(title)
    return fig
