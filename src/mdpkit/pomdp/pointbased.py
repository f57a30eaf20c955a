"""Bound-guided point-based POMDP solver on sparse models (HSVI2 / SARSOP class).

The search keeps a lower bound (alpha vectors, each the exact value of a plan) and an
upper bound (a sawtooth point set over the fast informed bound), and grows both only at
beliefs reached from the start belief ``b0`` by the actions the upper bound still calls
optimal (Smith & Simmons 2004, 2005; Kurniawati, Hsu & Lee 2008). Every backup touches only
the non-zeros of the matrices it uses and the vectors that are best at the successors.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp

from mdpkit._result import Progress, freeze, notify, warn_not_converged
from mdpkit._typing import FloatArray, IntArray
from mdpkit._validate import (
    as_generator,
    finite_array,
    integer,
    nonnegative,
    positive,
    require_discounted,
    require_pomdp,
)
from mdpkit._validate import callback as check_callback
from mdpkit.errors import ValidationError
from mdpkit.model import POMDP
from mdpkit.pomdp._search import Lower, Upper, backup_vector, expand
from mdpkit.pomdp._sparse import sparse_arrays
from mdpkit.pomdp.belief import check_beliefs
from mdpkit.pomdp.bounds import blind_lower_bound, fib_iterate, qmdp_upper_bound
from mdpkit.pomdp.rules import AlphaVectorPolicy

__all__ = ["POMDPSolution", "point_backup", "solve_pomdp"]

#: Each trial aims at this fraction of the current gap at ``b0`` (never below the target):
#: 0.5 sends trials about twice as deep as 0.9 (hallway, 60 s: lower bound 0.998 against
#: 0.992), where the plans that raise the lower bound are found.
TRIAL_FRACTION = 0.5
#: Deepest trial, whatever the discount.
MAX_DEPTH = 2_000
#: The vectors are pruned to those best at some stored belief when their number doubles.
PRUNE_AT = 256
#: Entries of the vector block multiplied at once when pruning (bounds its memory).
PRUNE_ENTRIES = 16_000_000
#: A new vector is kept only if it raises the lower bound at its belief by more than this
#: (relative); smaller gains only slow every later backup.
IMPROVEMENT = 1e-12
#: ... and by more than this fraction of the gap ``U(b) - L(b)`` there: on hallway this
#: halves the vectors kept (so every backup is cheaper) and raises the bound reached in
#: 60 s. The threshold shrinks with the gap, so the small files still close to 1e-9.
GAP_FRACTION = 1e-3
#: Models with at most this many states also refine the corner values of the upper bound,
#: one corner after each trial, in turn.
CORNER_STATES = 256
CORNERS_PER_TRIAL = 1


@dataclass(frozen=True)
class POMDPSolution:
    """Result of :func:`solve_pomdp`: a certified bracket at the start belief and a rule.

    Attributes
    ----------
    value : float
        Lower bound on the optimal value at ``pomdp.start``: ``max_k b0 . alphas[k]``. Every
        vector is the exact value of an executable plan, so the bound is achievable.
    upper : float
        Upper bound on the optimal value at ``pomdp.start``: the sawtooth bound there, never
        above the FIB or QMDP bound.
    fib, qmdp : float
        The fast informed bound and the QMDP bound at the start belief (both ``>= upper``).
    alphas : (K, S) float array
        Alpha vectors of the lower bound.
    actions : (K,) int array
        First action of each vector's plan.
    beliefs : (N, S) CSR array
        The sawtooth points of the upper bound (sparse beliefs).
    upper_values : (N,) float array
        Upper-bound values at ``beliefs``.
    policy : AlphaVectorPolicy
        The greedy policy of the alpha vectors (``action(b)``, ``value(b)``), usable in
        :func:`~mdpkit.pomdp.evaluate_pomdp_policy`; ``rule`` is the same object.
    iterations : int
        Trials (search passes from ``b0``).
    backups : int
        Belief backups done (each one updates both bounds at one belief).
    seconds : float
    converged : bool
        Whether ``upper - value <= max(rtol * |upper|, atol)`` was reached.
    message : str
        Why the search stopped.
    method : str
        ``"hsvi"``.
    """

    value: float
    upper: float
    fib: float
    qmdp: float
    alphas: FloatArray
    actions: IntArray
    beliefs: sp.csr_array
    upper_values: FloatArray
    policy: AlphaVectorPolicy
    iterations: int
    backups: int
    seconds: float
    converged: bool
    message: str
    method: str = "hsvi"

    def __post_init__(self) -> None:
        """Make the arrays read-only."""
        freeze(self)

    @property
    def rule(self) -> AlphaVectorPolicy:
        """The same as :attr:`policy` (its former name)."""
        return self.policy

    @property
    def gap(self) -> float:
        """``upper - value`` at the start belief: the certified sub-optimality of ``value``."""
        return self.upper - self.value

    @property
    def relative_gap(self) -> float:
        """``gap / |upper|`` (``inf`` when ``upper == 0`` and the gap is positive)."""
        if self.upper == 0:
            return 0.0 if self.gap <= 0 else float("inf")
        return self.gap / abs(self.upper)

    def summary(self) -> str:
        """One line: the bracket at the start belief and the work done."""
        return (
            f"HSVI: value at start in [{self.value:.6g}, {self.upper:.6g}] "
            f"(gap {100 * self.relative_gap:.3g} %; FIB {self.fib:.6g}, QMDP {self.qmdp:.6g}); "
            f"{self.alphas.shape[0]} vectors, {self.beliefs.shape[0]} points, "
            f"{self.iterations} trials, {self.backups} backups, {self.seconds:.2f} s; "
            f"{self.message}"
        )


def point_backup(
    pomdp: POMDP, alphas: FloatArray, beliefs: FloatArray
) -> tuple[FloatArray, IntArray]:
    r"""The point-based backup of ``alphas`` at each belief: one new vector per belief.

    .. math::

        \mathrm{backup}(b) = \arg\max_{a} b \cdot \Big[ r_a + \gamma \sum_z
        \arg\max_{g^k_{az}} b \cdot g^k_{az} \Big], \qquad
        g^k_{az}(x) = \sum_y P(x, a, y)\, O(y, a, z)\, \alpha_k(y)

    Parameters
    ----------
    pomdp : POMDP
    alphas : (K, S) float array
    beliefs : (N, S) float array

    Returns
    -------
    vectors : (N, S) float array
    actions : (N,) int array

    Raises
    ------
    ValidationError
        If an array has the wrong shape or a belief is not a distribution.

    Notes
    -----
    Cost per belief ``O(A (nnz(P_a) + n Z K) + S Z)`` for ``n`` predicted states: only the
    vector best at each successor is projected back (Pineau, Gordon & Thrun 2003).

    Examples
    --------
    >>> import numpy as np, mdpkit
    >>> p = mdpkit.worlds.lab_pomdp()
    >>> G = mdpkit.pomdp.blind_lower_bound(p)
    >>> vecs, acts = point_backup(p, G, p.start[None, :])
    >>> bool(vecs[0] @ p.start >= (G @ p.start).max() - 1e-12)
    True
    """
    require_pomdp(pomdp)
    S = pomdp.n_states
    G = np.asarray(alphas, dtype=np.float64)
    if G.ndim != 2 or G.shape[1] != S or G.shape[0] == 0:
        raise ValidationError(f"alphas must have shape (K, {S}), got {G.shape}")
    G = finite_array(G, "alphas")
    B = np.asarray(beliefs, dtype=np.float64)
    if B.ndim != 2 or B.shape[1] != S:
        raise ValidationError(f"beliefs must have shape (N, {S}), got {B.shape}")
    B = check_beliefs(pomdp, B, "beliefs")
    m = sparse_arrays(pomdp)
    lo = Lower.start(G, np.zeros(G.shape[0], dtype=np.int64), pomdp.n_observations)
    up = Upper(vc=np.zeros(S), fibT=np.zeros((S, 1)))
    out = np.empty((B.shape[0], S))
    acts = np.empty(B.shape[0], dtype=np.int64)
    for n, b in enumerate(B):
        idx, val = _sparse(b)
        ex = expand(m, lo, up, idx, val, prune=False)
        a = int(ex.QL.argmax())
        out[n] = backup_vector(m, lo, a, ex.best[a])
        acts[n] = a
    return out, acts


def _sparse(b: FloatArray) -> tuple[IntArray, FloatArray]:
    idx = np.flatnonzero(b)
    return idx, b[idx]


@dataclass
class _Budget:
    """The stopping rules of one run, checked at every node of every trial."""

    deadline: float
    max_backups: int | None
    backups: int = 0
    reason: str = ""

    def spent(self) -> bool:
        if self.max_backups is not None and self.backups >= self.max_backups:
            self.reason = f"stopped at max_backups={self.max_backups}"
            return True
        if time.perf_counter() >= self.deadline:
            self.reason = "stopped at max_seconds"
            return True
        return False


def _prune(lo: Lower, up: Upper, b0: FloatArray, deadline: float) -> None:
    """Keep the vectors best at ``b0`` or at a sawtooth point, and their successors.

    Cost ``O(nnz K)`` for the stored entries ``nnz`` of the points, plus the dominance
    check of :meth:`Lower.keep` (cut short at ``deadline``).
    """
    n = up.n
    pts = sp.csr_array(
        (up.data[: up.nnz], up.indices[: up.nnz], up.indptr[: n + 1]), shape=(n, b0.shape[0])
    )
    # the vector best at b0 and at each point, over column blocks of the vectors (each
    # block and its products hold at most PRUNE_ENTRIES floats, so memory stays bounded)
    B = sp.vstack([sp.csr_array(b0[None, :]), pts], format="csr")
    best = np.full(n + 1, -np.inf)
    arg = np.zeros(n + 1, dtype=np.int64)
    step = max(1, PRUNE_ENTRIES // max(b0.shape[0], n + 1))
    for c in range(0, lo.k, step):
        block = np.ascontiguousarray(lo.AT[:, c : min(lo.k, c + step)])
        vals = np.asarray(B @ block)
        j = vals.argmax(axis=1)
        v = vals[np.arange(n + 1), j]
        better = v > best
        best[better] = v[better]
        arg[better] = j[better] + c
    lo.keep(np.unique(arg), deadline)


def _update(m: Any, lo: Lower, up: Upper, idx: IntArray, val: FloatArray, budget: _Budget) -> None:
    """One backup at ``b``: a new alpha vector where it improves ``L(b)``, and ``U(b)``.

    The vector is kept if it raises ``L(b)`` by more than ``max(IMPROVEMENT (1 + |Q_L|),
    GAP_FRACTION (U(b) - L(b)))``.
    """
    ex = expand(m, lo, up, idx, val)
    a = int(ex.QL.argmax())
    gain = max(IMPROVEMENT * (1.0 + abs(float(ex.QL[a]))), GAP_FRACTION * (ex.upper - ex.lower))
    if ex.QL[a] > ex.lower + gain:
        lo.add(backup_vector(m, lo, a, ex.best[a]), a, ex.best[a])
    up.update(idx, val, min(float(ex.QU.max()), ex.upper))
    budget.backups += 1


def _trial(
    m: Any,
    lo: Lower,
    up: Upper,
    b0: tuple[IntArray, FloatArray],
    eps: float,
    depth: int,
    budget: _Budget,
) -> None:
    r"""One HSVI trial: descend from ``b0``, then back up the visited beliefs, deepest first.

    At depth ``t`` the trial stops where :math:`U(b) - L(b) \le \epsilon \gamma^{-t}`;
    otherwise it takes the action of largest upper value (the other actions' subtrees lie
    outside the optimal reachable space as far as the bounds can tell) and the observation
    of largest weighted excess gap :math:`P(z | b, a) (U - L - \epsilon \gamma^{-t-1})`.
    The descent projects the lower bound only at the successors of that action.
    """
    g = m.gamma
    path: list[tuple[IntArray, FloatArray]] = []
    idx, val = b0
    thr = eps
    for _t in range(depth):
        if budget.spent():
            return
        ex = expand(m, lo, up, idx, val, forward=True)
        a = int(ex.QU.argmax())
        u = min(float(ex.QU[a]), ex.upper)
        up.update(idx, val, u)
        path.append((idx, val))
        if u - max(float(ex.QL[a]), ex.lower) <= thr:
            break
        thr = thr / g if g > 0 else math.inf
        excess = ex.pz[a] * (ex.gapz[a] - thr)
        z = int(excess.argmax())
        if not ex.pz[a, z] > 0:
            break
        idx, val = ex.successor(a, z)
    for node in reversed(path):
        if budget.spent():
            return
        _update(m, lo, up, node[0], node[1], budget)


def solve_pomdp(
    pomdp: POMDP,
    *,
    rtol: float = 1e-3,
    atol: float = 1e-6,
    max_seconds: float = 60.0,
    max_backups: int | None = None,
    callback: Callable[[Progress], Any] | None = None,
    rng: Any = 0,
) -> POMDPSolution:
    r"""Solve a discounted POMDP from its start belief by bound-guided point-based search.

    The lower bound starts from the blind policies (:func:`blind_lower_bound`), the upper
    bound from the fast informed bound (:func:`fib_upper_bound`) with a sawtooth point set
    over it. Trials from ``b0`` follow the upper-bound greedy action and the observation of
    largest weighted excess gap, then back up each visited belief, deepest first:

    .. math::

        L \leftarrow L \cup \{ r_{a^*} + \gamma P_{a^*} \textstyle\sum_z O_{\cdot a^* z}
        \circ \alpha_{k_z} \}, \qquad
        \bar v(b) \leftarrow \min\Big(\bar v(b), \max_a \big[ b \cdot r_a +
        \gamma \textstyle\sum_z P(z | b, a)\, U(b^{az}) \big]\Big)

    where :math:`b^{az}` is eq. (1), :math:`\alpha_{k_z}` the vector best at it and ``U``
    the sawtooth interpolation. Each trial aims at ``0.5`` times the current gap at ``b0``
    (never below the target), so early trials are shallow and later ones deeper. Vectors are
    pruned to those best at some stored belief (and the vectors their plans continue with)
    whenever their number doubles, so the greedy rule earns at least ``value``. Every vector
    is the value of a plan and every point value an upper bound, so
    ``value <= V*(b0) <= upper`` holds whenever the run stops.

    Parameters
    ----------
    pomdp : POMDP
        Needs ``gamma < 1``.
    rtol, atol : float
        Target gap at ``b0``: stop when ``upper - value <= max(rtol |upper|, atol)``.
    max_seconds : float
        Wall-clock budget, checked before every node of every trial (so kept to within one
        backup).
    max_backups : int, optional
        Deterministic budget: stop after this many belief backups. With it (and a
        ``max_seconds`` that does not bind), the result is identical on every run.
    callback : callable, optional
        ``callback(info)`` with a :class:`~mdpkit.Progress` after each trial (``residual`` and
        ``error_bound`` are the gap at ``b0``); returning True stops the run.
    rng : numpy.random.Generator or int
        Accepted for a uniform interface; the search itself is deterministic.

    Returns
    -------
    POMDPSolution

    Raises
    ------
    ValidationError
        On a bad argument or ``gamma = 1``.

    Warns
    -----
    ConvergenceWarning
        When a budget stops the run before the target gap.

    Notes
    -----
    A backup costs ``O(A (nnz(P_a) + n Z K + Z c) + S Z)`` for ``n`` predicted states,
    ``K`` vectors and ``c`` the cost of one sawtooth query (at most four scans of the stored
    entries, usually far less: only points pivoted inside the query's support are visited, a
    64-bit support signature rejects most that are not contained in it, and a scan stops
    once the point cannot win). A query combines up to four points, each on what the
    previous ones left of the belief, which is never looser than the one-point sawtooth.
    The whole look-ahead is one compiled call. The descent of a trial
    projects the lower bound only for the action it follows, and a backup skips actions
    whose upper value cannot beat the best lower value (Kurniawati, Hsu & Lee 2008). A new
    vector is kept only if it raises ``L(b)`` by more than ``1e-3`` of the gap at ``b``.
    Memory is ``O(nnz(P) + S A Z)`` for the model plus ``S K`` for the vectors and the
    stored entries of the points.

    References
    ----------
    T. Smith and R. Simmons, "Heuristic search value iteration for POMDPs", UAI 2004;
    "Point-based POMDP algorithms: improved analysis and implementation", UAI 2005.
    H. Kurniawati, D. Hsu and W. S. Lee, "SARSOP", RSS 2008.
    M. Hauskrecht, "Value-function approximations for POMDPs", JAIR 13, 2000.

    Examples
    --------
    >>> import numpy as np, mdpkit
    >>> T = np.array([[[1, 0], [0, 1]], [[.5, .5], [.5, .5]], [[.5, .5], [.5, .5]]])
    >>> O = np.array([[[.85, .15], [.15, .85]], [[.5, .5], [.5, .5]], [[.5, .5], [.5, .5]]])
    >>> r = np.array([[-1, -100, 10], [-1, 10, -100]])
    >>> tiger = mdpkit.POMDP(mdpkit.MDP(T.transpose(1, 0, 2), r, 0.95), O.transpose(1, 0, 2))
    >>> sol = solve_pomdp(tiger, rtol=1e-6)
    >>> round(sol.value, 3), round(sol.upper, 3), sol.converged   # V* = 19.371
    (19.371, 19.371, True)
    """
    require_pomdp(pomdp)
    require_discounted(pomdp.mdp, "solve_pomdp")
    rtol = nonnegative(rtol, "rtol")
    atol = nonnegative(atol, "atol")
    max_seconds = positive(max_seconds, "max_seconds")
    if max_backups is not None:
        max_backups = integer(max_backups, "max_backups", minimum=0)
    check_callback(callback)
    as_generator(rng)
    t0 = time.perf_counter()
    budget = _Budget(deadline=t0 + max_seconds, max_backups=max_backups)
    m = sparse_arrays(pomdp)
    g = m.gamma
    b0 = check_beliefs(pomdp, pomdp.start, "start")
    qmdp = float((qmdp_upper_bound(pomdp) @ b0).max())
    # every FIB iterate is an upper bound: on a short budget, stop it at a fifth of it
    fib_vecs, _ = fib_iterate(pomdp, tol=1e-9, max_iter=10_000, deadline=t0 + 0.2 * max_seconds)
    fib = float((fib_vecs @ b0).max())
    blind = blind_lower_bound(pomdp)
    lo = Lower.start(blind, np.arange(blind.shape[0]), pomdp.n_observations)
    up = Upper(vc=fib_vecs.max(axis=0), fibT=np.ascontiguousarray(fib_vecs.T))
    width = float(np.ptp(m.R)) / (1.0 - g) + 1.0
    idx0, val0 = _sparse(b0)

    def bracket() -> tuple[float, float]:
        return lo.at(idx0, val0), min(up.at(idx0, val0), qmdp)

    S = pomdp.n_states
    trials = 0
    next_corner = 0
    next_prune = max(PRUNE_AT, 2 * lo.k)
    low, high = bracket()
    while True:
        target = max(rtol * abs(high), atol)
        if high - low <= target:
            message = f"reached the target gap {target:.3g}"
            break
        if budget.spent():
            message = budget.reason
            break
        eps = max(target, TRIAL_FRACTION * (high - low))
        depth = (
            MAX_DEPTH if g == 0 else int(min(MAX_DEPTH, math.log(eps / width) / math.log(g) + 2))
        )
        _trial(m, lo, up, (idx0, val0), eps, max(depth, 1), budget)
        trials += 1
        if S <= CORNER_STATES:
            for _ in range(CORNERS_PER_TRIAL):
                if budget.spent():
                    break
                ex = expand(m, lo, up, np.array([next_corner]), np.ones(1))
                up.lower_corner(next_corner, float(ex.QU.max()))
                budget.backups += 1
                next_corner = (next_corner + 1) % S
        if lo.k >= next_prune:
            _prune(lo, up, b0, budget.deadline)
            next_prune = max(PRUNE_AT, 2 * lo.k)
        low, high = bracket()
        info = Progress(
            method="solve_pomdp",
            iteration=trials,
            total=max_backups or 0,
            residual=high - low,
            error_bound=high - low,
            seconds=time.perf_counter() - t0,
        )
        if notify(callback, info):
            message = "stopped by the callback"
            break
    converged = high - low <= max(rtol * abs(high), atol)
    if not converged:
        warn_not_converged(
            "solve_pomdp",
            f"{message}; gap {high - low:.4g} at the start belief [{low:.6g}, {high:.6g}]",
        )
    alphas, acts = lo.alphas()
    n = up.n
    pts = sp.csr_array(
        (up.data[: up.nnz].copy(), up.indices[: up.nnz].copy(), up.indptr[: n + 1].copy()),
        shape=(n, pomdp.n_states),
    )
    return POMDPSolution(
        value=low,
        upper=high,
        fib=fib,
        qmdp=qmdp,
        alphas=alphas,
        actions=acts,
        beliefs=pts,
        upper_values=up.v[:n].copy(),
        policy=AlphaVectorPolicy(alphas, acts),
        iterations=trials,
        backups=budget.backups,
        seconds=time.perf_counter() - t0,
        converged=converged,
        message=message,
    )
