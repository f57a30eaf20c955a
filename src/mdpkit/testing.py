"""Tools for testing code built on mdpkit: random sparse MDPs and a model conformance check."""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp

from mdpkit._util import as_generator
from mdpkit.model import MDP, ROW_SUM_TOL

__all__ = ["random_mdp", "check_mdp"]


def random_mdp(
    n_states: int,
    n_actions: int,
    n_successors: int,
    rng: Any,
    *,
    gamma: float = 0.95,
) -> MDP:
    """A random sparse MDP: each ``(x, a)`` has ``n_successors`` successors drawn uniformly
    (with replacement, so possibly fewer distinct ones) with random weights; ``r ~ N(0, 1)``.

    Built straight into CSR arrays: memory ``O(S * A * n_successors)``.
    """
    gen = as_generator(rng)
    rows = n_states * n_actions
    k = n_successors
    indices = gen.integers(0, n_states, size=(rows, k), dtype=np.int32)
    indices.sort(axis=1)
    data = gen.random((rows, k))
    data += 1e-3
    data /= data.sum(axis=1, keepdims=True)
    indptr = np.arange(0, rows * k + 1, k, dtype=np.int64)
    P = sp.csr_array((data.reshape(-1), indices.reshape(-1), indptr), shape=(rows, n_states))
    r = gen.standard_normal((n_states, n_actions))
    return MDP(P, r, gamma)


def check_mdp(mdp: MDP) -> None:
    """Raise ``AssertionError`` unless ``mdp`` honours every invariant of :class:`MDP`.

    Checks shapes, that every row of ``P`` is a distribution, that stored arrays are
    read-only, that ``dense_P`` and ``transition`` agree with the CSR form, and that labels
    and geometry match the state count.
    """
    S, A = mdp.n_states, mdp.n_actions
    assert mdp.P.shape == (S * A, S), mdp.P.shape
    assert mdp.r.shape == (S, A), mdp.r.shape
    assert 0.0 <= mdp.gamma <= 1.0
    assert np.all(mdp.P.data >= 0) and np.all(np.isfinite(mdp.P.data))
    sums = np.asarray(mdp.P.sum(axis=1)).reshape(-1)
    assert np.all(np.abs(sums - 1) <= ROW_SUM_TOL), sums
    assert not mdp.r.flags.writeable and not mdp.P.data.flags.writeable
    assert len(mdp.state_labels) == S and len(mdp.action_labels) == A
    if S * A * S <= 1_000_000:
        dense = mdp.dense_P()
        for a in range(A):
            assert np.array_equal(mdp.transition(a).toarray(), dense[:, a, :])
    if mdp.geometry is not None:
        assert mdp.geometry.n_cells * mdp.geometry.n_stages == S
