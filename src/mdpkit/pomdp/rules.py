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
from mdpkit.model import POMDP, Factor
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

    def action(self, b: Any) -> Any:
        """The same as calling the rule: the action of ``b`` (one belief or a batch)."""
        return self(b)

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

    Without an observed factor each vector is over the ``S`` states. With one (a model
    whose :attr:`~mdpkit.POMDP.observed` is set), vector ``k`` belongs to the observed value
    ``observed[k]`` and is over that value's ``Y`` hidden coordinates
    (:class:`~mdpkit.model.Factor`): a belief ``b`` with all its mass on one ``x`` is scored as
    :math:`\max_{k:\,x_k = x} \sum_y b(x, y)\,\alpha_k(y)`.

    Attributes
    ----------
    alphas : (K, S) or (K, Y) float array
    actions : (K,) int array
        The action of each vector. Ties (within :data:`TIE_TOL`) go to the lowest vector
        index, so for QMDP (one vector per action, in action order) to the lowest action.
    observed : (K,) int array or None
        The observed value each vector belongs to (factored policies only).
    factor : Factor or None
        The state factor the vectors are over; required exactly when ``observed`` is given.
    """

    alphas: FloatArray
    actions: IntArray
    observed: IntArray | None = None
    factor: Factor | None = None

    def __post_init__(self) -> None:
        """Store read-only copies and check the shapes against each other.

        Raises
        ------
        ValidationError
            If ``alphas`` is not ``(K, n)`` with ``K >= 1``, ``actions`` (or ``observed``) is
            not ``(K,)``, ``observed`` and ``factor`` are not given together, or a vector's
            length or observed value does not fit ``factor``.
        """
        alphas = _frozen(self.alphas, np.float64)
        actions = _frozen(self.actions, np.int64)
        if alphas.ndim != 2 or alphas.shape[0] == 0:
            raise ValidationError(f"alphas must have shape (K, S) with K >= 1, got {alphas.shape}")
        K = alphas.shape[0]
        if actions.shape != (K,):
            raise ValidationError(
                f"actions must have shape ({K},) to match alphas, got {actions.shape}"
            )
        object.__setattr__(self, "alphas", alphas)
        object.__setattr__(self, "actions", actions)
        if (self.observed is None) != (self.factor is None):
            raise ValidationError("observed and factor must be given together (or neither)")
        if self.observed is None or self.factor is None:
            return
        observed = _frozen(self.observed, np.int64)
        f = self.factor
        if observed.shape != (K,):
            raise ValidationError(
                f"observed must have shape ({K},) to match alphas, got {observed.shape}"
            )
        if alphas.shape[1] != f.n_y:
            raise ValidationError(
                f"factored alphas must have shape (K, {f.n_y}) (Y of the factor), "
                f"got {alphas.shape}"
            )
        bad = (observed < 0) | (observed >= f.n_x)
        if bad.any():
            k = int(np.argmax(bad))
            raise ValidationError(f"observed[{k}] = {int(observed[k])} is outside 0 .. {f.n_x - 1}")
        object.__setattr__(self, "observed", observed)

    @property
    def n_states(self) -> int:  # type: ignore[override]
        """Number of states ``S`` the rule takes beliefs over."""
        return int(self.factor.x.shape[0] if self.factor is not None else self.alphas.shape[1])

    def _scores(self, B: FloatArray) -> FloatArray:
        """``(N, K)`` scores ``b . alpha_k``; vectors of another observed value score ``-inf``."""
        if self.factor is None or self.observed is None:
            return B @ self.alphas.T
        f = self.factor
        # B[:, f.states] is the belief as (N, X, Y); the padding (-1) reads an appended zero
        Bxy = np.concatenate((B, np.zeros((B.shape[0], 1))), axis=1)[:, f.states]
        mass = Bxy.sum(axis=2)
        xs = np.argmax(mass, axis=1)
        rows = np.arange(B.shape[0])
        total = B.sum(axis=1)
        spread = np.abs(mass[rows, xs] - total) > TIE_TOL * (1.0 + np.abs(total))
        if spread.any():
            i = int(np.argmax(spread))
            raise ValidationError(
                f"belief {i} spreads over several observed values; a factored policy needs "
                "the observed value known (all mass on one x)"
            )
        scores = Bxy[rows, xs] @ self.alphas.T
        own = self.observed[None, :] == xs[:, None]
        missing = ~own.any(axis=1)
        if missing.any():
            i = int(np.argmax(missing))
            raise ValidationError(f"the policy has no vector for observed value {int(xs[i])}")
        return np.where(own, scores, -np.inf)

    def value(self, b: Any) -> Any:
        r""":math:`V(b) = \max_k b \cdot \alpha_k` for one belief (float) or a batch ``(N,)``.

        Raises
        ------
        ValidationError
            If ``b`` is not ``(S,)`` or ``(N, S)``, or (factored policies) a belief spreads
            over several observed values or has no vector for its value.
        """
        B = np.asarray(b, dtype=np.float64)
        if B.ndim not in (1, 2) or B.shape[-1] != self.n_states:
            raise ValidationError(
                f"belief must have shape ({self.n_states},) or (N, {self.n_states}), got {B.shape}"
            )
        v = self._scores(np.atleast_2d(B)).max(axis=1)
        return float(v[0]) if B.ndim == 1 else v

    def values(self, b: Any) -> Any:
        """The same as :meth:`value` (kept for existing callers)."""
        return self.value(b)

    def batch(self, B: FloatArray) -> IntArray:
        """Actions for a batch of beliefs ``(N, S)``: cost ``O(N K n)``."""
        return self.actions[_first_max(self._scores(B))]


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
