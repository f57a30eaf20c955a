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
    choice,
    finite_array,
    integer,
    nonnegative,
    positive,
    require_discounted,
    require_pomdp,
)
from mdpkit._validate import callback as check_callback
from mdpkit.errors import ValidationError
from mdpkit.model import POMDP, Factor
from mdpkit.pomdp._factored import FLower, expand_factored, factored_arrays
from mdpkit.pomdp._search import Lower, Upper, backup_vector, expand
from mdpkit.pomdp._sparse import sparse_arrays
from mdpkit.pomdp.belief import check_beliefs
from mdpkit.pomdp.bounds import blind_iterate, fib_iterate, qmdp_iterate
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
    alphas : (K, S) or (K, Y) float array
        Alpha vectors of the lower bound; with ``method="momdp"`` vector ``k`` is over the
        ``Y`` coordinates of the observed value ``rule.observed[k]``.
    actions : (K,) int array
        First action of each vector's plan.
    beliefs : (N, S) CSR array
        The sawtooth points of the upper bound (sparse beliefs).
    upper_values : (N,) float array
        Upper-bound values at ``beliefs``.
    policy : AlphaVectorPolicy
        The greedy policy of the alpha vectors (``action(b)``, ``value(b)``; factored, with
        ``observed`` and ``factor``, for ``method="momdp"``), usable in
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
        ``"hsvi"`` (flat search) or ``"momdp"`` (mixed observability).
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


def _prune(lo: Lower | FLower, up: Upper, b0: FloatArray, deadline: float) -> None:
    """Keep the vectors best at ``b0`` or at a sawtooth point, and their successors.

    Cost ``O(nnz K)`` for the stored entries ``nnz`` of the points, plus the dominance
    check of :meth:`Lower.keep` (cut short at ``deadline``).
    """
    n = up.n
    pts = sp.csr_array(
        (up.data[: up.nnz], up.indices[: up.nnz], up.indptr[: n + 1]), shape=(n, b0.shape[0])
    )
    B = sp.vstack([sp.csr_array(b0[None, :]), pts], format="csr")
    if isinstance(lo, FLower):
        ip = np.asarray(B.indptr, dtype=np.int64)
        lo.keep(lo.best_at((ip, np.asarray(B.indices, dtype=np.int64), B.data, n + 1)), deadline)
        return
    # the vector best at b0 and at each point, over column blocks of the vectors (each
    # block and its products hold at most PRUNE_ENTRIES floats, so memory stays bounded)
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


def _look(m: Any, lo: Lower | FLower, up: Upper, idx: IntArray, val: FloatArray,
          **kw: bool) -> Any:  # fmt: skip
    """The look-ahead at ``(idx, val)``: flat, or over ``(x', z)`` for factored vectors."""
    if isinstance(lo, FLower):
        return expand_factored(m, lo, up, idx, val, **kw)
    return expand(m, lo, up, idx, val, **kw)


def _update(
    m: Any, lo: Lower | FLower, up: Upper, idx: IntArray, val: FloatArray, budget: _Budget
) -> None:
    """One backup at ``b``: a new alpha vector where it improves ``L(b)``, and ``U(b)``.

    The vector is kept if it raises ``L(b)`` by more than ``max(IMPROVEMENT (1 + |Q_L|),
    GAP_FRACTION (U(b) - L(b)))``.
    """
    ex = _look(m, lo, up, idx, val)
    a = int(ex.QL.argmax())
    gain = max(IMPROVEMENT * (1.0 + abs(float(ex.QL[a]))), GAP_FRACTION * (ex.upper - ex.lower))
    if ex.QL[a] > ex.lower + gain:
        lo.add_backup(m, ex, a)
    up.update(idx, val, min(float(ex.QU.max()), ex.upper))
    budget.backups += 1


def _trial(
    m: Any,
    lo: Lower | FLower,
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
        ex = _look(m, lo, up, idx, val, forward=True)
        a = int(ex.QU.argmax())
        u = min(float(ex.QU[a]), ex.upper)
        up.update(idx, val, u)
        path.append((idx, val))
        if u - max(float(ex.QL[a]), ex.lower) <= thr:
            break
        thr = thr / g if g > 0 else math.inf
        pz = ex.pz_a(a)
        excess = pz * (ex.gap_a(a) - thr)
        z = int(excess.argmax())
        if not pz[z] > 0:
            break
        idx, val = ex.successor(a, z)
    for node in reversed(path):
        if budget.spent():
            return
        _update(m, lo, up, node[0], node[1], budget)


@dataclass(frozen=True)
class _Start:
    """The initial bounds: ``lower`` and ``upper`` ``(A, S)`` vector sets, their values at b0."""

    lower: FloatArray
    upper: FloatArray
    qmdp: float
    fib: float
    complete: bool
    stage: str


def _start_bounds(
    pomdp: POMDP, b0: FloatArray, rtol: float, atol: float, deadline: float, observed: bool
) -> _Start:
    r"""The start of the search, stage by stage, each stopped at ``deadline``.

    The constant bounds :math:`\min r / (1-\gamma) \le V^* \le \max r / (1-\gamma)`
    (free), then the sparse arrays (one ``O(nnz(P) + S A Z)`` pass, the only step not
    interrupted), QMDP (checked after each sweep), the blind vectors (after each action)
    and FIB (after each sweep). FIB stops at a change below ``1e-3`` of the target gap of
    the QMDP bracket (never below ``1e-9``) or 10,000 sweeps: a rule of the model and the
    tolerances only, so ``max_backups`` runs do not depend on the clock. Every stage keeps
    the bracket sound; ``complete`` says whether all of them finished.
    """
    r = pomdp.mdp.r
    A, S = pomdp.n_actions, pomdp.n_states
    g = pomdp.gamma
    lower = np.full((A, S), float(r.min()) / (1.0 - g))
    upper = np.full((A, S), float(r.max()) / (1.0 - g))

    def at(vecs: FloatArray) -> float:
        return float((vecs @ b0).max())

    def stop(stage: str) -> _Start:
        return _Start(lower, upper, at(upper), at(upper), False, stage)

    if time.perf_counter() >= deadline:
        return stop("set-up")
    sparse_arrays(pomdp)
    if time.perf_counter() >= deadline:
        return stop("set-up")
    Q, done = qmdp_iterate(pomdp, tol=1e-9, deadline=deadline)
    upper = np.minimum(upper, Q)
    if not done and time.perf_counter() >= deadline:
        return stop("QMDP bound")
    qmdp = at(upper)
    lower, done = blind_iterate(pomdp, deadline=deadline)
    if not done:
        return _Start(lower, upper, qmdp, qmdp, False, "blind lower bound")
    low = at(lower)
    fib_tol = max(1e-9, 1e-3 * max(rtol * abs(qmdp), atol, 0.0))
    if qmdp - low <= max(rtol * abs(qmdp), atol):
        fib_tol = math.inf  # the QMDP bracket already meets the target
    upper, done = fib_iterate(
        pomdp, tol=fib_tol, max_iter=10_000, deadline=deadline, start=upper, observed=observed
    )
    if not done and time.perf_counter() >= deadline:
        return _Start(lower, upper, qmdp, at(upper), False, "FIB bound")
    return _Start(lower, upper, qmdp, at(upper), True, "")


def _factor_of(pomdp: POMDP, b0: FloatArray, method: str) -> Factor | None:
    """The factor the search runs on: ``None`` for the flat search (see ``method``)."""
    method = choice(method, "method", ("auto", "flat", "momdp"))
    f = pomdp.factor
    if method == "flat":
        return None
    one = f is not None and np.unique(f.x[np.flatnonzero(b0)]).size == 1
    if method == "momdp" and not one:
        why = "no observed factor" if f is None else "a start belief over several observed values"
        raise ValidationError(f"method='momdp' needs a model with one observed start value: {why}")
    return f if one else None


def solve_pomdp(
    pomdp: POMDP,
    *,
    rtol: float = 1e-3,
    atol: float = 1e-6,
    max_seconds: float = 60.0,
    max_backups: int | None = None,
    callback: Callable[[Progress], Any] | None = None,
    rng: Any = 0,
    method: str = "auto",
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
        Wall-clock budget, set-up included: the QMDP, blind and FIB stages check it after
        every sweep or solve (and do not start a step that the previous one says will not
        fit), the search before every node of every trial. Only the ``O(nnz(P) + S A Z)``
        pass that builds the sparse arrays is not interrupted. Whatever stage it stops,
        the bracket is sound (down to the constant bounds ``[min r, max r] / (1-gamma)``).
    max_backups : int, optional
        Deterministic budget: stop after this many belief backups. No stage depends on the
        clock otherwise, so when ``max_backups`` (or the target gap) stops the run before
        ``max_seconds`` does, the result is identical to the run without ``max_seconds``;
        whichever budget binds first stops the run, and ``message`` says which.
    callback : callable, optional
        ``callback(info)`` with a :class:`~mdpkit.Progress` after each trial
        (``info.error_bound`` is the gap at ``b0``, ``info.method`` is the result's method);
        returning True stops the run.
    rng : numpy.random.Generator or int
        Accepted for a uniform interface; the search itself is deterministic.
    method : {'auto', 'flat', 'momdp'}
        ``'momdp'`` searches beliefs over ``y`` of one observed ``x`` of the model's
        :attr:`~mdpkit.POMDP.factor` (mixed observability: the observation is ``(x', z)``),
        with vectors of ``Y`` entries each belonging to one ``x``; it needs a factor and a
        start belief on one ``x``. ``'flat'`` ignores any factor. ``'auto'`` (default) is
        ``'momdp'`` where it applies, else ``'flat'``.

    Returns
    -------
    POMDPSolution

    Raises
    ------
    ValidationError
        On a bad argument or ``gamma = 1``, or ``method="momdp"`` on a model without a
        factor or with a start belief over several observed values.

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
    S. C. W. Ong, S. W. Png, D. Hsu and W. S. Lee, "Planning under uncertainty for robotic
    tasks with mixed observability", IJRR 29(8), 2010.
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
    b0 = check_beliefs(pomdp, pomdp.start, "start")
    fac = _factor_of(pomdp, b0, method)
    name = "momdp" if fac is not None else "hsvi"
    start = _start_bounds(pomdp, b0, rtol, atol, budget.deadline, fac is not None)
    qmdp, fib = start.qmdp, start.fib
    m: Any = None
    lo: Lower | FLower
    if fac is not None:
        m = factored_arrays(pomdp) if start.complete else None
        lo = FLower.start(start.lower, fac, m.width if m is not None else 1)
    else:
        m = sparse_arrays(pomdp) if start.complete else None
        lo = Lower.start(start.lower, np.arange(start.lower.shape[0]), pomdp.n_observations)
    up = Upper(vc=start.upper.max(axis=0), fibT=np.ascontiguousarray(start.upper.T))
    g = pomdp.gamma
    width = float(np.ptp(pomdp.mdp.r)) / (1.0 - g) + 1.0
    idx0, val0 = _sparse(b0)

    def bracket() -> tuple[float, float]:
        return lo.at(idx0, val0), min(up.at(idx0, val0), qmdp)

    S = pomdp.n_states
    trials = 0
    next_corner = 0
    next_prune = max(PRUNE_AT, 2 * lo.k)
    # without the sparse arrays the search cannot start: no compiled kernel is loaded
    low, high = bracket() if m is not None else (float((start.lower @ b0).max()), fib)
    while True:
        target = max(rtol * abs(high), atol)
        if high - low <= target:
            message = f"reached the target gap {target:.3g}"
            break
        if m is None:
            message = f"stopped at max_seconds during the {start.stage}"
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
                ex = _look(m, lo, up, np.array([next_corner]), np.ones(1))
                up.lower_corner(next_corner, float(ex.QU.max()))
                budget.backups += 1
                next_corner = (next_corner + 1) % S
        if lo.k >= next_prune:
            _prune(lo, up, b0, budget.deadline)
            next_prune = max(PRUNE_AT, 2 * lo.k)
        low, high = bracket()
        info = Progress(
            method=name,
            iteration=trials,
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
    if isinstance(lo, FLower):
        alphas, acts, xk = lo.alphas()
        rule = AlphaVectorPolicy(alphas, acts, observed=xk, factor=fac)
    else:
        alphas, acts = lo.alphas()
        rule = AlphaVectorPolicy(alphas, acts)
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
        policy=rule,
        iterations=trials,
        backups=budget.backups,
        seconds=time.perf_counter() - t0,
        converged=converged,
        message=message,
        method=name,
    )
