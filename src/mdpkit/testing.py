"""Tools for testing code built on mdpkit: random sparse MDPs and a model conformance check."""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp

from mdpkit._validate import as_generator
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


def _require(ok: Any, what: Any) -> None:
    """Like ``assert``, but never stripped by ``python -O``."""
    if not ok:
        raise AssertionError(what)


def check_mdp(mdp: MDP) -> None:
    """Raise ``AssertionError`` unless ``mdp`` honours every invariant of :class:`MDP`.

    Checks shapes, that every row of ``P`` is a distribution, that stored arrays are
    read-only, that ``dense_P`` and ``transition`` agree with the CSR form, and that labels
    and geometry match the state count. Works under ``python -O`` too.
    """
    S, A = mdp.n_states, mdp.n_actions
    _require(mdp.P.shape == (S * A, S), f"P has shape {mdp.P.shape}, expected {(S * A, S)}")
    _require(mdp.r.shape == (S, A), f"r has shape {mdp.r.shape}, expected {(S, A)}")
    _require(0.0 <= mdp.gamma <= 1.0, f"gamma is {mdp.gamma}")
    data = mdp.P.data
    _require(np.all(data >= 0) and np.all(np.isfinite(data)), "P has a negative or NaN entry")
    sums = np.asarray(mdp.P.sum(axis=1)).reshape(-1)
    _require(np.all(np.abs(sums - 1) <= ROW_SUM_TOL), "a row of P does not sum to 1")
    _require(not mdp.r.flags.writeable and not data.flags.writeable, "model arrays are writable")
    _require(len(mdp.state_labels) == S, f"{len(mdp.state_labels)} state labels for {S} states")
    _require(len(mdp.action_labels) == A, f"{len(mdp.action_labels)} action labels for {A}")
    if S * A * S <= 1_000_000:
        dense = mdp.dense_P()
        for a in range(A):
            same = np.array_equal(mdp.transition(a).toarray(), dense[:, a, :])
            _require(same, f"transition({a}) disagrees with dense_P()[:, {a}, :]")
    if mdp.geometry is not None:
        cells = mdp.geometry.n_cells * mdp.geometry.n_stages
        _require(cells == S, f"geometry describes {cells} states, the model has {S}")
