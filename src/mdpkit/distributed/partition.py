"""Contiguous blocks of states, one per rank."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mdpkit._typing import IntArray
from mdpkit._validate import integer
from mdpkit.errors import ValidationError

__all__ = ["block_offsets"]


def block_offsets(n_states: int, n_ranks: int, counts: Sequence[int] | None = None) -> IntArray:
    """Block boundaries: rank ``p`` owns states ``offsets[p]`` to ``offsets[p+1] - 1``.

    Parameters
    ----------
    n_states : int
        ``S``.
    n_ranks : int
        Number of blocks.
    counts : sequence of int, optional
        States per rank (each ``>= 1``, summing to ``S``); by default the sizes differ by at
        most one, the larger blocks first.

    Returns
    -------
    (n_ranks + 1,) int array
        Increasing, from 0 to ``S``.

    Raises
    ------
    ValidationError
        When a rank would hold no state or ``counts`` does not fit.

    Examples
    --------
    >>> block_offsets(7, 3).tolist()
    [0, 3, 5, 7]
    >>> block_offsets(4, 3, counts=[2, 1, 1]).tolist()
    [0, 2, 3, 4]
    """
    S = integer(n_states, "n_states")
    R = integer(n_ranks, "n_ranks")
    if counts is None:
        if S < R:
            raise ValidationError(
                f"{S} states cannot be split over {R} ranks (each rank needs a state); "
                f"use at most {S} ranks"
            )
        base, extra = divmod(S, R)
        sizes = np.full(R, base, dtype=np.int64)
        sizes[:extra] += 1
    else:
        sizes = np.array([integer(c, f"counts[{i}]") for i, c in enumerate(counts)], np.int64)
        if sizes.size != R or int(sizes.sum()) != S:
            raise ValidationError(
                f"counts must give one block size per rank ({R}) summing to n_states = {S}, "
                f"got {list(map(int, sizes))}"
            )
    return np.concatenate(([0], np.cumsum(sizes))).astype(np.int64)
