"""Demonstrations from the softmax (Boltzmann) demonstrator of handout section 4.1."""

from __future__ import annotations

from typing import Any

import numpy as np

from mdpkit._typing import FloatArray, IntArray
from mdpkit._validate import (
    as_generator,
    finite_array,
    fits_in_memory,
    integer,
    nonnegative,
    require_mdp,
)
from mdpkit.errors import ValidationError
from mdpkit.model import MDP
from mdpkit.planning.solve import solve

__all__ = ["boltzmann_policy", "sample_demonstrations", "as_demonstrations", "demo_counts"]


def boltzmann_policy(Q: Any, eta: float) -> FloatArray:
    r"""Return the softmax policy :math:`\pi(a \mid x) \propto \exp(\eta Q(x, a))`, ``(S, A)``.

    Computed as :math:`\exp(\eta (Q(x, a) - \max_b Q(x, b)))` normalised per row, so no
    exponent is positive and the largest term is 1: no overflow for any finite ``eta``, and
    at most the tied maxima survive when ``eta`` is huge. Cost ``O(S A)``.

    >>> boltzmann_policy([[0.0, 1.0]], 1e6).tolist()
    [[0.0, 1.0]]
    """
    e = nonnegative(eta, "eta")
    q = finite_array(Q, "Q")
    if q.ndim != 2 or q.shape[1] == 0:
        raise ValidationError(f"Q must have shape (S, A), got {q.shape}")
    z = e * (q - q.max(axis=1, keepdims=True))
    p: FloatArray = np.exp(z)
    p /= p.sum(axis=1, keepdims=True)
    return p


def _demo_states(states: Any, n: int, S: int, gen: np.random.Generator) -> IntArray:
    if states is None:
        if n < S:
            raise ValidationError(
                f"n is {n}, expected n >= S = {S} so that every state is demonstrated "
                "(or pass states='uniform' or an array of states)"
            )
        return np.arange(n, dtype=np.int64) % S
    if isinstance(states, str):
        if states != "uniform":
            raise ValidationError(
                f"states is {states!r}; expected None (cover every state), 'uniform' or an "
                "array of state indices"
            )
        return gen.integers(0, S, size=n, dtype=np.int64)
    xs = np.asarray(states)
    if xs.ndim != 1 or xs.size != n:
        raise ValidationError(f"states must be a 1-D array of n = {n} states, got shape {xs.shape}")
    if xs.size and (not np.issubdtype(xs.dtype, np.integer) or xs.min() < 0 or xs.max() >= S):
        bad = np.flatnonzero((xs < 0) | (xs >= S)) if np.issubdtype(xs.dtype, np.integer) else [0]
        i = int(bad[0])
        raise ValidationError(
            f"states[{i}] is {xs[i].item()!r}, expected an integer state in 0..{S - 1}"
        )
    return xs.astype(np.int64)


def sample_demonstrations(
    mdp: MDP,
    n: int,
    eta: float,
    rng: np.random.Generator | int,
    *,
    states: Any = None,
    Q: Any = None,
) -> tuple[IntArray, IntArray]:
    r"""Sample ``n`` state/action pairs from the softmax demonstrator [``getDemo(M)``].

    .. math:: \mathbb P[A = a \mid X = x] = \frac{\exp(\eta Q^*(x, a))}{\sum_b \exp(\eta Q^*(x, b))}

    (handout section 4.1), computed stably by :func:`boltzmann_policy`. ``eta = 0`` is the
    uniformly random demonstrator; large ``eta`` approaches the optimal one, choosing
    uniformly among tied optimal actions.

    Parameters
    ----------
    mdp : MDP
        The demonstrator's model, with its true reward.
    n : int
        Number of pairs.
    eta : float
        The confidence :math:`\eta \ge 0`.
    rng : numpy.random.Generator or int
        Randomness; the same seed gives the same demonstrations.
    states : None, 'uniform' or (n,) int array, keyword-only
        Where the demonstrator acts. ``None`` (default) covers every state evenly: pair ``i``
        is in state ``i mod S``, so ``n >= S`` is required. ``'uniform'`` draws the states
        independently and uniformly; an array gives them explicitly.
    Q : (S, A) array, keyword-only
        The demonstrator's ``Q*``; solved from ``mdp`` when omitted.

    Returns
    -------
    states, actions : (n,) int arrays

    Notes
    -----
    Cost: one planning solve (unless ``Q`` is given) plus ``O(S A + n A)``.

    Examples
    --------
    >>> from mdpkit import worlds
    >>> xs, acts = sample_demonstrations(worlds.lab("deterministic"), 32, 10.0, rng=0)
    >>> xs[:3].tolist(), int(acts[15])
    ([0, 1, 2], 4)
    """
    require_mdp(mdp)
    integer(n, "n", minimum=0)
    e = nonnegative(eta, "eta")
    gen = as_generator(rng)
    S, A = mdp.n_states, mdp.n_actions
    # states, uniforms, actions (8 bytes each) and the (n, A) cdf and comparison per sample
    fits_in_memory(int(n) * (24 + 9 * A), f"n = {int(n):_} demonstrations")
    q = solve(mdp).Q if Q is None else finite_array(Q, "Q", (S, A))
    probs = boltzmann_policy(q, e)
    xs = _demo_states(states, int(n), S, gen)
    cdf = np.cumsum(probs[xs], axis=1)
    u = gen.random(xs.size) * cdf[:, -1]
    acts = np.minimum((u[:, None] >= cdf).sum(axis=1), A - 1).astype(np.int64)
    return xs, acts


def as_demonstrations(mdp: MDP, demos: Any) -> tuple[IntArray, IntArray]:
    """Validate demonstrations ``(states, actions)``: equal-length int arrays within range."""
    require_mdp(mdp)
    try:
        xs_in, acts_in = demos
    except (TypeError, ValueError):
        raise ValidationError(
            "demos must be a pair (states, actions) of equal-length integer arrays"
        ) from None
    out = []
    for name, v, n in (("states", xs_in, mdp.n_states), ("actions", acts_in, mdp.n_actions)):
        arr = np.asarray(v)
        if arr.ndim != 1:
            raise ValidationError(f"demos {name} must be 1-D, got shape {arr.shape}")
        if arr.size and not np.issubdtype(arr.dtype, np.integer):
            raise ValidationError(f"demos {name} must hold integers, got dtype {arr.dtype}")
        bad = np.flatnonzero((arr < 0) | (arr >= n)) if arr.size else np.zeros(0, np.int64)
        if bad.size:
            i = int(bad[0])
            raise ValidationError(f"demos {name}[{i}] is {arr[i]}, expected 0..{n - 1}")
        out.append(arr.astype(np.int64))
    if out[0].size != out[1].size:
        raise ValidationError(
            f"demos has {out[0].size} states but {out[1].size} actions; expected equal lengths"
        )
    return out[0], out[1]


def demo_counts(mdp: MDP, demos: Any) -> FloatArray:
    """``N(x, a)``: how often each pair occurs in ``demos``, ``(S, A)``; cost ``O(n + S A)``."""
    xs, acts = as_demonstrations(mdp, demos)
    S, A = mdp.n_states, mdp.n_actions
    return np.bincount(xs * A + acts, minlength=S * A).astype(np.float64).reshape(S, A)
