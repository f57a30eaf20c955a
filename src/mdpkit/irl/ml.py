"""Maximum-likelihood IRL in closed form (handout section 4.1, assignment 4.2) [``MLIRL(M, D)``]."""

from __future__ import annotations

from typing import Any

import numpy as np

from mdpkit._typing import FloatArray
from mdpkit._validate import positive, require_discounted, require_mdp
from mdpkit.irl.demonstrations import demo_counts
from mdpkit.model import MDP

__all__ = ["ml_irl", "ml_q", "DEFAULT_PSEUDO_COUNT"]

#: Default pseudo-count: Laplace's rule, a uniform Dirichlet(1, ..., 1) prior on each
#: state's action distribution. Unseen pairs then get ``Q_ML = log(1) / eta = 0``.
DEFAULT_PSEUDO_COUNT = 1.0


def ml_q(mdp: MDP, demos: Any, eta: float, *, alpha: float = DEFAULT_PSEUDO_COUNT) -> FloatArray:
    r"""Return the handout's :math:`Q_{ML}(x, a) = \log(N(x, a) + \alpha) / \eta`, shape ``(S, A)``.

    The softmax of :math:`\eta Q_{ML}` is the smoothed empirical policy
    :math:`(N(x, a) + \alpha) / (N(x) + A\alpha)`, the posterior mean of the demonstrator's
    action distribution under a symmetric Dirichlet(:math:`\alpha`) prior; ``alpha = 1`` is
    Laplace's rule and ``alpha = 0.5`` Jeffreys' prior. With :math:`\alpha > 0` no logarithm
    ever sees 0: an unseen pair gets the finite floor :math:`\log(\alpha) / \eta` and a state
    without any demonstration gets equal values for all its actions (no preference).
    """
    require_mdp(mdp)
    e = positive(eta, "eta")
    a = positive(alpha, "alpha")
    return np.log(demo_counts(mdp, demos) + a) / e


def ml_irl(mdp: MDP, demos: Any, eta: float, *, alpha: float = DEFAULT_PSEUDO_COUNT) -> FloatArray:
    r"""Maximum-likelihood reward ``(S, A)`` from demonstrations, in closed form.

    .. math::
        r_{ML}(x, a) = Q_{ML}(x, a) - \gamma \sum_y P(x, a, y) \max_b Q_{ML}(y, b),
        \qquad Q_{ML}(x, a) = \frac{\log(N(x, a) + \alpha)}{\eta}

    (handout section 4.1: equation (4) inverted). :math:`Q_{ML}` is then the optimal ``Q`` of
    ``mdp.with_reward(r_ML)``, so the optimal policy under the recovered reward takes in each
    state the most demonstrated action (ties toward the lowest index), NoOp at the goal
    included. ``N(x, a)`` counts the pairs in ``demos``; the pseudo-count ``alpha`` (see
    :func:`ml_q`) keeps every entry finite when pairs or whole states were never demonstrated.
    Cost: one sparse mat-vec, ``O(nnz(P) + S A + n)``.

    Parameters
    ----------
    mdp : MDP
        Gives ``P`` and ``gamma``; its reward is not used.
    demos : (states, actions)
        Equal-length integer arrays, e.g. from :func:`sample_demonstrations`.
    eta : float
        The demonstrator's confidence :math:`\eta > 0`.
    alpha : float, keyword-only
        Pseudo-count added to every ``N(x, a)`` (default 1).

    Returns
    -------
    (S, A) float array
        Finite everywhere.

    Examples
    --------
    >>> from mdpkit import worlds, sample_demonstrations, policy_iteration
    >>> m = worlds.lab("deterministic")
    >>> demos = sample_demonstrations(m, 1600, 10.0, rng=0)
    >>> r = ml_irl(m, demos, 10.0)
    >>> int(policy_iteration(m.with_reward(r)).policy[15])  # NoOp at the goal
    4
    """
    require_mdp(mdp)
    require_discounted(mdp, "ml_irl")
    Q = ml_q(mdp, demos, eta, alpha=alpha)
    future = (mdp.P @ Q.max(axis=1)).reshape(mdp.n_states, mdp.n_actions)
    r: FloatArray = Q - mdp.gamma * future
    return r
