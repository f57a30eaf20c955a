"""Import models written for pymdptoolbox (``mdptoolbox.mdp``) as mdpkit :class:`~mdpkit.MDP`.

pymdptoolbox indexes transitions action first, ``P[a][x, y]``, shape ``(A, S, S)``, and accepts
rewards as ``R[x]`` ``(S,)``, ``R[x, a]`` ``(S, A)`` or per transition ``R[a][x, y]``
``(A, S, S)``; mdpkit stores ``P[x, a, y]`` as a CSR matrix ``(S*A, S)`` and the expected reward
``r[x, a]`` ``(S, A)``. :func:`from_mdptoolbox` converts one into the other.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import scipy.sparse as sp

from mdpkit._typing import FloatArray
from mdpkit.errors import ValidationError
from mdpkit.model import MDP

__all__ = ["from_mdptoolbox"]


def _is_matrix_list(value: Any) -> bool:
    """Tell whether ``value`` is pymdptoolbox's per-action form: a list or object array."""
    if isinstance(value, np.ndarray):
        return bool(value.dtype == object)
    return isinstance(value, (list, tuple))


def _as_matrix(value: Any, name: str) -> sp.csr_array:
    """Convert one ``(S, S)`` block ``name`` to a float64 CSR array."""
    if sp.issparse(value):
        block = sp.csr_array(value, dtype=np.float64)
    else:
        arr = np.asarray(value)
        if arr.dtype == object or not np.issubdtype(arr.dtype, np.number):
            raise ValidationError(f"{name} must be a numeric matrix, got dtype {arr.dtype}")
        if arr.ndim != 2:
            raise ValidationError(f"{name} must be a 2-D (S, S) matrix, got shape {arr.shape}")
        block = sp.csr_array(arr.astype(np.float64))
    return block


def _blocks(value: Any, name: str) -> list[sp.csr_array]:
    """Split a pymdptoolbox ``(A, S, S)`` array or list of matrices into ``A`` CSR blocks."""
    if _is_matrix_list(value):
        blocks = [_as_matrix(m, f"{name}[{a}]") for a, m in enumerate(value)]
    else:
        arr = np.asarray(value)
        if arr.ndim != 3:
            raise ValidationError(
                f"{name} must have shape (A, S, S) or be a list of A (S, S) matrices, "
                f"got shape {arr.shape}"
            )
        blocks = [_as_matrix(arr[a], f"{name}[{a}]") for a in range(arr.shape[0])]
    if not blocks:
        raise ValidationError(f"{name} has no actions (an empty list)")
    S = blocks[0].shape[0]
    for a, block in enumerate(blocks):
        if block.shape != (S, S):
            raise ValidationError(
                f"{name}[{a}] has shape {block.shape}, expected ({S}, {S}) like {name}[0]"
            )
    return blocks


def _stack(blocks: Sequence[sp.csr_array]) -> sp.csr_array:
    """Stack the blocks, rows ``a*S + x`` reordered to mdpkit's ``x*A + a``; ``O(nnz)``."""
    A = len(blocks)
    S = blocks[0].shape[0]
    stacked = sp.csr_array(sp.vstack(blocks, format="csr"))
    k = np.arange(S * A)
    return sp.csr_array(stacked[(k % A) * S + k // A])


def _reward(R: Any, P_blocks: Sequence[sp.csr_array], S: int, A: int) -> FloatArray:
    """Return ``r[x, a]`` from a pymdptoolbox ``R`` ``(S,)``, ``(S, A)`` or ``(A, S, S)``."""
    if _is_matrix_list(R) or (not sp.issparse(R) and np.ndim(R) == 3):
        R_blocks = _blocks(R, "R")
        if len(R_blocks) != A or R_blocks[0].shape != (S, S):
            raise ValidationError(
                f"R has {len(R_blocks)} blocks of shape {R_blocks[0].shape}, "
                f"expected {A} of shape ({S}, {S}) like P"
            )
        columns = [
            np.asarray(P_a.multiply(R_a).sum(axis=1), dtype=np.float64).reshape(S)
            for P_a, R_a in zip(P_blocks, R_blocks, strict=True)
        ]
        return np.stack(columns, axis=1)
    arr = R.toarray() if sp.issparse(R) else np.asarray(R)
    if arr.dtype == object or not np.issubdtype(arr.dtype, np.number):
        raise ValidationError(f"R must be a numeric array, got dtype {arr.dtype}")
    arr = np.asarray(arr, dtype=np.float64)
    if arr.shape == (S,):
        return np.repeat(arr[:, None], A, axis=1)
    if arr.shape == (S, A):
        return arr
    raise ValidationError(
        f"R has shape {arr.shape}, expected (S,) = ({S},), (S, A) = ({S}, {A}) "
        f"or (A, S, S) = ({A}, {S}, {S})"
    )


def from_mdptoolbox(P: Any, R: Any, gamma: float) -> MDP:
    r"""Build the :class:`~mdpkit.MDP` of a model given in pymdptoolbox's conventions.

    Transitions are reindexed, ``P_mdpkit[x, a, y] = P[a][x, y]``, and a per-transition reward
    becomes its expectation,

    .. math:: r(x, a) = \sum_y P[a][x, y]\, R[a][x, y].

    Cost ``O(nnz(P) + S A)`` (plus ``O(A S^2)`` to read a dense ``(A, S, S)`` array).

    Parameters
    ----------
    P : array_like (A, S, S), or sequence of A (S, S) matrices
        Transition probabilities in pymdptoolbox's action-first order, dense or as a list (or
        object array) of ``scipy.sparse`` or dense matrices, as ``mdptoolbox.example.forest``,
        ``small`` and ``rand`` return them.
    R : array_like (S,), (S, A) or (A, S, S), or sequence of A (S, S) matrices
        Rewards (to maximise): per state, per state-action pair, or per transition.
    gamma : float
        Discount factor (pymdptoolbox's ``discount``).

    Returns
    -------
    MDP
        The same model with ``S`` states and ``A`` actions; labels are the defaults.

    Raises
    ------
    ValidationError
        If ``P`` or ``R`` has an unexpected shape or type, or if the model is not a valid MDP
        (a row of ``P`` that does not sum to 1 is reported in mdpkit's order, ``P[x, a, :]``).

    See Also
    --------
    mdpkit.policy_iteration : the counterpart of ``mdptoolbox.mdp.PolicyIteration``.

    References
    ----------
    .. [1] S. Cordwell, "pymdptoolbox: Markov Decision Process (MDP) Toolbox for Python",
       https://github.com/sawcordwell/pymdptoolbox

    Examples
    --------
    pymdptoolbox's ``small()`` example, written out:

    >>> import numpy as np
    >>> from mdpkit.io import from_mdptoolbox
    >>> P = np.array([[[0.5, 0.5], [0.8, 0.2]], [[0.0, 1.0], [0.1, 0.9]]])
    >>> R = np.array([[5.0, 10.0], [-1.0, 2.0]])
    >>> m = from_mdptoolbox(P, R, 0.9)
    >>> m.n_states, m.n_actions
    (2, 2)
    >>> float(m.dense_P()[1, 0, 0])  # P[a=0][x=1, y=0]
    0.8
    """
    P_blocks = _blocks(P, "P")
    A, S = len(P_blocks), P_blocks[0].shape[0]
    r = _reward(R, P_blocks, S, A)
    try:
        return MDP(_stack(P_blocks), r, gamma)
    except ValidationError as exc:
        raise ValidationError(
            f"{exc} (mdpkit's order P[x, a, y] is pymdptoolbox's P[a][x, y])"
        ) from None
