"""Belief tracking: the Bayes filter of the handout's equation (1) [``beliefUpd``]."""

from __future__ import annotations

from typing import Any

import numpy as np

from mdpkit._typing import FloatArray, IntArray
from mdpkit._validate import BELIEF_SUM_TOL, require_pomdp
from mdpkit.errors import MDPKitError, ValidationError
from mdpkit.model import POMDP
from mdpkit.pomdp._arrays import sparse_transitions

__all__ = ["BELIEF_TOL", "belief_update", "check_beliefs", "observation_probabilities"]

#: Absolute tolerance on the sum of a belief: ``|sum(b) - 1| <= BELIEF_TOL`` (declared in
#: :mod:`mdpkit._validate`).
BELIEF_TOL = BELIEF_SUM_TOL


def check_beliefs(pomdp: POMDP, b: Any, name: str = "b") -> FloatArray:
    """Validate one belief ``(S,)`` or a batch ``(N, S)``: finite, non-negative, rows summing to 1.

    Returns a float64 copy of the same shape.
    """
    S = require_pomdp(pomdp).n_states
    arr = np.asarray(b)
    if not np.issubdtype(arr.dtype, np.number) or np.issubdtype(arr.dtype, np.complexfloating):
        raise ValidationError(f"{name} must be a real numeric array, got dtype {arr.dtype}")
    arr = np.array(arr, dtype=np.float64)
    if arr.ndim not in (1, 2) or arr.shape[-1] != S:
        raise ValidationError(
            f"{name} must have shape (S,) or (N, S) with S = {S}, got {arr.shape}"
        )
    flat = arr.reshape(-1, S)
    bad = ~np.isfinite(flat) | (flat < 0)
    if bad.any():
        n, x = (int(v) for v in np.argwhere(bad)[0])
        where = f"[{x}]" if arr.ndim == 1 else f"[{n}, {x}]"
        raise ValidationError(
            f"{name}{where} is {float(flat[n, x])!r}, expected a probability >= 0"
        )
    sums = flat.sum(axis=1)
    off = np.abs(sums - 1.0) > BELIEF_TOL
    if off.any():
        n = int(np.flatnonzero(off)[0])
        where = "" if arr.ndim == 1 else f"[{n}, :]"
        raise ValidationError(
            f"{name}{where} sums to {sums[n]:.10g}, expected 1 (tolerance {BELIEF_TOL:g})"
        )
    return arr


def _check_index(v: Any, n: int, size: int, name: str) -> IntArray:
    arr = np.asarray(v)
    if arr.dtype == bool or not np.issubdtype(arr.dtype, np.integer):
        raise ValidationError(f"{name} must hold integers in 0..{n - 1}, got {arr.dtype} {v!r}")
    if arr.ndim == 0:
        arr = np.full(size, int(arr))
    if arr.shape != (size,):
        raise ValidationError(f"{name} must be a scalar or have shape ({size},), got {arr.shape}")
    bad = (arr < 0) | (arr >= n)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValidationError(f"{name}[{i}] is {int(arr[i])}, expected a value in 0..{n - 1}")
    return arr.astype(np.int64)


def predict(pomdp: POMDP, B: FloatArray, a: IntArray) -> FloatArray:
    """Predicted next-state distributions ``B[n] @ P_{a[n]}``, shape ``(N, S)`` (no checks)."""
    PT = sparse_transitions(pomdp)
    out = np.empty_like(B)
    for act in np.unique(a):
        rows = a == act
        out[rows] = (PT[act] @ B[rows].T).T
    return out


def update(pomdp: POMDP, B: FloatArray, a: IntArray, z: IntArray) -> FloatArray:
    """Batch update of checked inputs ``B (N, S)``, ``a, z (N,)``; raises on impossible ``z``."""
    joint = predict(pomdp, B, a)
    joint *= pomdp.O[:, a, z].T
    norm = joint.sum(axis=1)
    zero = ~(norm > 0)
    if zero.any():
        n = int(np.flatnonzero(zero)[0])
        act, obs = int(a[n]), int(z[n])
        where = "" if B.shape[0] == 1 else f" (belief {n} of the batch)"
        raise MDPKitError(
            f"observation z={obs} ({pomdp.observation_labels[obs]!r}) has probability 0 after "
            f"action a={act} ({pomdp.mdp.action_labels[act]!r}) from this belief{where}: "
            "P(z | b, a) = 0, so the belief update (eq. 1) is undefined"
        )
    joint /= norm[:, None]
    return joint


def belief_update(pomdp: POMDP, b: Any, a: Any, z: Any) -> FloatArray:
    r"""Bayes update of a belief after action ``a`` and observation ``z`` (handout eq. 1).

    .. math::

        b'(y) = \frac{\sum_x b(x)\, P(x, a, y)\, O(y, a, z)}
                     {\sum_{x, y'} b(x)\, P(x, a, y')\, O(y', a, z)}

    Parameters
    ----------
    pomdp : POMDP
    b : (S,) or (N, S) array
        One belief or a batch of ``N`` beliefs (rows summing to 1 within :data:`BELIEF_TOL`).
    a, z : int or (N,) int array
        Action taken and observation received, one per belief (a scalar applies to all).

    Returns
    -------
    (S,) or (N, S) float array
        The updated belief(s), same shape as ``b``.

    Raises
    ------
    MDPKitError
        If ``z`` has probability 0 under ``b`` and ``a`` (the update would be 0/0).

    Notes
    -----
    One sparse product per distinct action: cost ``O(N * (nnz(P_a) / S + S))`` per belief.

    Examples
    --------
    >>> import mdpkit
    >>> p = mdpkit.worlds.lab_pomdp()
    >>> b = belief_update(p, p.start, 4, 0)     # NoOp, then "None": nothing learnt
    >>> bool(abs(b - p.start).max() < 1e-12)
    True
    """
    B = check_beliefs(pomdp, b)
    single = B.ndim == 1
    B2 = B.reshape(-1, pomdp.n_states)
    n = B2.shape[0]
    acts = _check_index(a, pomdp.n_actions, n, "a")
    obs = _check_index(z, pomdp.n_observations, n, "z")
    out = update(pomdp, B2, acts, obs)
    return out[0] if single else out


def observation_probabilities(pomdp: POMDP, b: Any, a: Any) -> FloatArray:
    r"""``P(z | b, a) = \sum_{x, y} b(x) P(x, a, y) O(y, a, z)``: shape ``(Z,)`` or ``(N, Z)``.

    The denominator of eq. (1) for every observation ``z``. Cost as :func:`belief_update`.
    """
    B = check_beliefs(pomdp, b)
    single = B.ndim == 1
    B2 = B.reshape(-1, pomdp.n_states)
    acts = _check_index(a, pomdp.n_actions, B2.shape[0], "a")
    pred = predict(pomdp, B2, acts)
    out: FloatArray = np.einsum("ny,nyz->nz", pred, pomdp.O[:, acts, :].transpose(1, 0, 2))
    return out[0] if single else out
