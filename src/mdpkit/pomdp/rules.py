"""Belief rules: small frozen callables mapping a belief (or a batch) to an action.

A rule is called as ``rule(b)`` on one belief ``(S,)``, returning an ``int``, or on a batch
``(N, S)``, returning an ``(N,)`` int array. :func:`~mdpkit.pomdp.evaluate_pomdp_policy`
always uses the batch form.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from mdpkit._typing import FloatArray, IntArray
from mdpkit._validate import require_discounted, require_pomdp
from mdpkit.errors import ValidationError
from mdpkit.model import POMDP
from mdpkit.planning import as_policy, value_iteration

__all__ = [
    "AlphaVectorPolicy",
    "BeliefRule",
    "MLSPolicy",
    "TIE_TOL",
    "mls_policy",
    "qmdp_policy",
]

#: Relative tolerance under which two belief probabilities or two values count as tied.
TIE_TOL = 1e-9


def _first_max(V: FloatArray) -> IntArray:
    """Per row, the lowest column within ``TIE_TOL * (1 + |max|)`` of the row maximum."""
    best = V.max(axis=1, keepdims=True)
    first: IntArray = np.argmax(V >= best - TIE_TOL * (1.0 + np.abs(best)), axis=1).astype(np.int64)
    return first


class BeliefRule:
    """Base of the belief rules: ``rule(b) -> action`` with a batch form ``(N, S) -> (N,)``."""

    n_states: int

    def __call__(self, b: Any) -> Any:
        """Choose the action of one belief or of a batch of beliefs.

        Parameters
        ----------
        b : (S,) or (N, S) array_like
            One belief or ``N`` beliefs over the ``S`` hidden states.

        Returns
        -------
        int or (N,) int array
            The action of ``b``, or one action per row of a batch.

        Raises
        ------
        ValidationError
            If ``b`` is not of shape ``(S,)`` or ``(N, S)``.
        """
        B = np.asarray(b, dtype=np.float64)
        if B.ndim not in (1, 2) or B.shape[-1] != self.n_states:
            raise ValidationError(
                f"belief must have shape ({self.n_states},) or (N, {self.n_states}), got {B.shape}"
            )
        if B.ndim == 1:
            return int(self.batch(B[None, :])[0])
        return self.batch(B)

    def batch(self, B: FloatArray) -> IntArray:  # pragma: no cover - abstract
        """Return one action per row of a batch of beliefs ``B`` of shape ``(N, S)``."""
        raise NotImplementedError


def _frozen(a: Any, dtype: Any) -> np.ndarray:
    out = np.array(a, dtype=dtype)
    out.flags.writeable = False
    return out


@dataclass(frozen=True, eq=False)
class MLSPolicy(BeliefRule):
    """Most-likely-state rule: act as ``mdp_policy`` would in the most probable state.

    Attributes
    ----------
    mdp_policy : (S,) int array
        One action per state. Ties between equally probable states (within
        :data:`TIE_TOL`) go to the lowest state index.
    """

    mdp_policy: IntArray

    def __post_init__(self) -> None:
        """Store ``mdp_policy`` as a read-only int64 copy."""
        object.__setattr__(self, "mdp_policy", _frozen(self.mdp_policy, np.int64))

    @property
    def n_states(self) -> int:  # type: ignore[override]
        """Number of states ``S`` (the length of ``mdp_policy``)."""
        return int(self.mdp_policy.shape[0])

    def batch(self, B: FloatArray) -> IntArray:
        """Actions for a batch of beliefs ``(N, S)``: cost ``O(N S)``."""
        return self.mdp_policy[_first_max(B)]


@dataclass(frozen=True, eq=False)
class AlphaVectorPolicy(BeliefRule):
    r"""Greedy rule of alpha vectors: :math:`a(b) = \mathrm{act}[\arg\max_k b \cdot \alpha_k]`.

    Attributes
    ----------
    alphas : (K, S) float array
    actions : (K,) int array
        The action of each vector. Ties (within :data:`TIE_TOL`) go to the lowest vector
        index, so for QMDP (one vector per action, in action order) to the lowest action.
    """

    alphas: FloatArray
    actions: IntArray

    def __post_init__(self) -> None:
        """Store read-only copies and check that ``actions`` has one entry per vector.

        Raises
        ------
        ValidationError
            If ``alphas`` is not ``(K, S)`` with ``K >= 1`` or ``actions`` is not ``(K,)``.
        """
        alphas = _frozen(self.alphas, np.float64)
        actions = _frozen(self.actions, np.int64)
        if alphas.ndim != 2 or alphas.shape[0] == 0:
            raise ValidationError(f"alphas must have shape (K, S) with K >= 1, got {alphas.shape}")
        if actions.shape != (alphas.shape[0],):
            raise ValidationError(
                f"actions must have shape ({alphas.shape[0]},) to match alphas, got {actions.shape}"
            )
        object.__setattr__(self, "alphas", alphas)
        object.__setattr__(self, "actions", actions)

    @property
    def n_states(self) -> int:  # type: ignore[override]
        """Number of states ``S`` (the columns of ``alphas``)."""
        return int(self.alphas.shape[1])

    def values(self, b: Any) -> Any:
        r""":math:`V(b) = \max_k b \cdot \alpha_k` for one belief (float) or a batch ``(N,)``."""
        B = np.asarray(b, dtype=np.float64)
        v = B @ self.alphas.T
        return float(v.max()) if B.ndim == 1 else v.max(axis=-1)

    def batch(self, B: FloatArray) -> IntArray:
        """Actions for a batch of beliefs ``(N, S)``: cost ``O(N K S)``."""
        return self.actions[_first_max(B @ self.alphas.T)]


def mls_policy(pomdp: POMDP, mdp_policy: Any = None) -> MLSPolicy:
    """The most-likely-state (MLS) rule of assignment 1.4 (e) [``runPolicy``].

    Parameters
    ----------
    pomdp : POMDP
    mdp_policy : (S,) int or (S, A) array, optional
        The fully observed policy to follow; default the optimal policy of ``pomdp.mdp``
        (:func:`mdpkit.value_iteration`). For a stochastic policy its most probable action
        in each state is used (ties: lowest action).

    Examples
    --------
    >>> import mdpkit
    >>> p = mdpkit.worlds.lab_pomdp()
    >>> rule = mls_policy(p)
    >>> rule(p.start) == int(rule.mdp_policy[0])    # uniform belief: ties go to state 0
    True
    """
    require_pomdp(pomdp)
    if mdp_policy is None:
        require_discounted(pomdp.mdp, "mls_policy without an mdp_policy")
        mdp_policy = value_iteration(pomdp.mdp).policy
    pol = np.asarray(as_policy(pomdp.mdp, mdp_policy, "mdp_policy"))
    actions = _first_max(pol.astype(np.float64)) if pol.ndim == 2 else pol.astype(np.int64)
    return MLSPolicy(actions)


def qmdp_policy(pomdp: POMDP) -> AlphaVectorPolicy:
    r"""The QMDP rule: :math:`a(b) = \arg\max_a \sum_x b(x) Q^*_{MDP}(x, a)`.

    ``Q*`` of the fully observed model by :func:`mdpkit.value_iteration` (needs
    ``gamma < 1``); the rule acts as if all uncertainty vanished after one step, so it
    never takes an action only to gather information (Littman et al. 1995). Ties go to the
    lowest action. Cost per belief ``O(S A)``.
    """
    require_discounted(require_pomdp(pomdp).mdp, "qmdp_policy")
    Q = value_iteration(pomdp.mdp).Q
    return AlphaVectorPolicy(Q.T, np.arange(pomdp.n_actions))
