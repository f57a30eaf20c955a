"""Exact finite-horizon POMDP value iteration with LP pruning (incremental pruning).

For small models only: the number of alpha vectors can grow quickly with the horizon.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.optimize import linprog

from mdpkit._result import Progress, freeze, notify, warn_not_converged
from mdpkit._typing import FloatArray, IntArray
from mdpkit._validate import callback as check_callback
from mdpkit._validate import choice, integer, nonnegative, require_discounted, require_pomdp
from mdpkit.errors import SolverError, ValidationError
from mdpkit.model import POMDP
from mdpkit.pomdp._arrays import model_arrays
from mdpkit.pomdp.belief import check_beliefs
from mdpkit.pomdp.bounds import blind_lower_bound, fib_upper_bound
from mdpkit.pomdp.rules import AlphaVectorPolicy

__all__ = ["ExactSolution", "exact_backup", "prune", "solve_pomdp_exact"]

#: Default tolerance of the LP filter: a vector must beat the others by more than this.
PRUNE_TOL = 1e-9
#: Candidates tested per block-diagonal LP.
_LP_BATCH = 256


@dataclass(frozen=True)
class ExactSolution:
    """Result of :func:`solve_pomdp_exact`.

    Attributes
    ----------
    alphas : (K, S) float array
        The pruned alpha vectors of ``V_H``: ``V_H(b) = max_k b . alphas[k]``.
    actions : (K,) int array
        First action of the plan behind each vector.
    value : float
        ``V_H(b0)`` at ``pomdp.start``.
    horizon : int
        Number of exact backups ``H``.
    initial : str
        ``"zero"``, ``"lower"`` or ``"upper"`` (the ``V_0`` used, see :func:`solve_pomdp_exact`).
    tail : float
        A bound on ``|V*(b) - V_H(b)|`` for every belief ``b`` (``inf`` when ``gamma = 1``):
        ``gamma^H * sup |V* - V_0|``, where ``V*`` is the infinite-horizon optimum.
    prune_error : float
        How much the tolerance of the pruning may have lowered ``V_H`` in all:
        ``2 Z tol sum_{t<H} gamma^t``. So ``value <= V_H(b0) <= value + prune_error``.
    n_vectors : tuple of int
        ``|V_t|`` after each backup ``t = 1..H``.
    seconds : float
    rule : AlphaVectorPolicy
        The greedy rule of ``V_H`` (usable in :func:`~mdpkit.pomdp.evaluate_pomdp_policy`).
    iterations : int
        Backups done (``= horizon``).
    converged : bool
        True when all ``H`` backups asked for were done (they are exact up to
        ``prune_error``); False when the callback stopped the run earlier.
    message : str
    method : str
        ``"exact"``.
    """

    alphas: FloatArray
    actions: IntArray
    value: float
    horizon: int
    initial: str
    tail: float
    prune_error: float
    n_vectors: tuple[int, ...]
    seconds: float
    rule: AlphaVectorPolicy
    iterations: int = 0
    converged: bool = True
    message: str = ""
    method: str = "exact"

    def __post_init__(self) -> None:
        """Make the arrays of the result read-only."""
        freeze(self)


def _unique_rows(W: FloatArray, tol: float) -> IntArray:
    """Indices of rows of ``W`` kept after merging rows within ``tol`` (sup norm) of each other."""
    if W.shape[0] <= 1:
        return np.arange(W.shape[0])
    keys = np.round(W / tol) if tol > 0 else W
    _, first = np.unique(keys, axis=0, return_index=True)
    return np.sort(first)


def _undominated(W: FloatArray, tol: float) -> IntArray:
    """Indices of rows not pointwise dominated by another row.

    Row ``i`` is dropped when some row ``j`` has ``W[j] >= W[i] - tol`` everywhere and a larger
    sum (ties: lower index); the sum orders near-equal rows so that one of them survives.
    """
    n = W.shape[0]
    total = W.sum(axis=1)
    keep = np.ones(n, dtype=bool)
    chunk = max(1, 2_000_000 // max(1, n * W.shape[1]))
    for s in range(0, n, chunk):
        block = W[s : s + chunk]
        rows = np.arange(s, s + block.shape[0])
        dom = (W[None, :, :] >= block[:, None, :] - tol).all(axis=2)
        ahead = (total[None, :] > total[rows, None]) | (
            (total[None, :] == total[rows, None]) & (np.arange(n)[None, :] < rows[:, None])
        )
        keep[rows] = ~(dom & ahead).any(axis=1)
    return np.flatnonzero(keep)


def _best_at(W: FloatArray, b: FloatArray) -> int:
    """Index of the best row of ``W`` at ``b``, ties broken lexicographically (a maximal row)."""
    v = W @ b
    top = np.flatnonzero(v >= v.max() - 1e-12 * max(1.0, abs(float(v.max()))))
    if top.size == 1:
        return int(top[0])
    order = np.lexsort(W[top].T[::-1])
    return int(top[order[-1]])


def _witnesses(D: FloatArray, W: FloatArray) -> tuple[FloatArray, FloatArray]:
    r"""Solve the witness LP of every row ``w`` of ``W``.

    Each LP is :math:`\max_{b, \delta} \delta` subject to
    :math:`b \cdot (w - d) \ge \delta` for all ``d`` in ``D``, ``b`` in the simplex.

    The ``m`` independent LPs are solved as one block-diagonal HiGHS LP (``m (S + 1)``
    variables, ``m (|D| + 1)`` rows), which shares the solver's set-up cost.
    Returns ``(delta (m,), b (m, S))``.
    """
    m, S = W.shape
    k = D.shape[0]
    n = S + 1
    rows = np.arange(m * k).reshape(m, k)
    diff = D[None, :, :] - W[:, None, :]
    r_b = np.repeat(rows[:, :, None], S, axis=2)
    c_b = (np.arange(m)[:, None, None] * n + np.arange(S)[None, None, :]).repeat(k, axis=1)
    r_d = rows
    c_d = np.repeat((np.arange(m) * n + S)[:, None], k, axis=1)
    A_ub = sp.csr_array(
        (
            np.concatenate([diff.ravel(), np.ones(m * k)]),
            (
                np.concatenate([r_b.ravel(), r_d.ravel()]),
                np.concatenate([c_b.ravel(), c_d.ravel()]),
            ),
        ),
        shape=(m * k, m * n),
    )
    A_eq = sp.csr_array(
        (
            np.ones(m * S),
            (
                np.repeat(np.arange(m), S),
                (np.arange(m)[:, None] * n + np.arange(S)[None, :]).ravel(),
            ),
        ),
        shape=(m, m * n),
    )
    c = np.zeros(m * n)
    c[S::n] = -1.0
    span = 2.0 * (float(np.max(np.abs(D))) + float(np.max(np.abs(W))) + 1.0)
    lo = np.zeros(m * n)
    hi = np.ones(m * n)
    lo[S::n] = -span
    hi[S::n] = span
    res = linprog(
        c,
        A_ub=A_ub,
        b_ub=np.zeros(m * k),
        A_eq=A_eq,
        b_eq=np.ones(m),
        bounds=np.column_stack([lo, hi]),
        method="highs",
    )
    if res.status != 0:
        raise SolverError(f"HiGHS failed on a pruning LP: {res.message} (status {res.status})")
    x = res.x.reshape(m, n)
    return x[:, S], np.clip(x[:, :S], 0.0, None)


def prune(W: FloatArray, *, tol: float = PRUNE_TOL) -> IntArray:
    r"""Indices of a minimal subset of the rows of ``W`` with the same upper envelope.

    Lark's filter (White 1991): after removing near-duplicates and pointwise-dominated
    rows, the best row at each corner of the simplex is kept; every other candidate
    ``w`` is tested by a linear program against the kept set ``D``,

    .. math:: \delta^* = \max_{b \in \Delta, \delta} \delta \quad \text{s.t.}\quad
              b \cdot (w - d) \ge \delta \ \ \forall d \in D.

    A candidate with :math:`\delta^* \le tol` is dropped (it can raise the envelope by at
    most ``tol``); at the witness belief ``b`` of any other, the best remaining candidate
    joins ``D``. The LPs of all open candidates are solved together as one block-diagonal
    HiGHS problem per pass, and each pass adds at least one vector to ``D``. Cost: one LP of
    ``O(K (S + 1))`` variables per pass, plus ``O(K^2 S)`` for the dominance prefilter.

    Parameters
    ----------
    W : (K, S) float array
    tol : float

    Returns
    -------
    (K',) int array
        Sorted indices into ``W``.
    """
    W = np.asarray(W, dtype=np.float64)
    if W.ndim != 2:
        raise ValidationError(f"W must be a 2-D array (K, S), got shape {W.shape}")
    if W.shape[0] == 0:
        return np.arange(0)
    idx = _unique_rows(W, tol)
    idx = idx[_undominated(W[idx], tol)]
    if idx.size <= 1:
        return idx
    cand = W[idx]
    S = W.shape[1]
    alive = np.ones(idx.size, dtype=bool)
    kept: list[int] = []
    for x in range(S):
        j = _best_at(cand, np.eye(S)[x])
        if alive[j]:
            alive[j] = False
            kept.append(j)
    while alive.any():
        D = cand[kept]
        open_ = np.flatnonzero(alive)
        beaten = (cand[open_, None, :] - D[None, :, :]).max(axis=2).min(axis=1) <= tol
        alive[open_[beaten]] = False
        open_ = open_[~beaten][:_LP_BATCH]
        if open_.size == 0:
            continue
        delta, wit = _witnesses(D, cand[open_])
        # re-check each witness exactly: HiGHS solves to its own feasibility tolerance
        wit /= wit.sum(axis=1, keepdims=True)
        gain = np.einsum("ms,ms->m", cand[open_], wit) - (wit @ D.T).max(axis=1)
        good = (delta > tol) & (gain > tol)
        alive[open_[~good]] = False
        for b in wit[good]:
            rest = np.flatnonzero(alive)
            if rest.size == 0:
                break
            j = int(rest[_best_at(cand[rest], b)])
            if float(cand[j] @ b) > float((cand[kept] @ b).max()) + tol:
                alive[j] = False
                kept.append(j)
    return np.sort(idx[np.array(kept, dtype=np.int64)])


def _prune_with(W: FloatArray, acts: IntArray, tol: float) -> tuple[FloatArray, IntArray]:
    keep = prune(W, tol=tol)
    return W[keep], acts[keep]


def exact_backup(
    pomdp: POMDP, alphas: FloatArray, *, tol: float = PRUNE_TOL
) -> tuple[FloatArray, IntArray]:
    r"""One exact dynamic-programming backup by incremental pruning (Cassandra et al. 1997).

    .. math::

        V'(b) = \max_a \Big[ b \cdot r_a + \gamma \sum_z \max_{\alpha \in V}
                \sum_{x, y} b(x) P(x, a, y) O(y, a, z) \alpha(y) \Big]

    For each action the sets :math:`\{r_a / Z + \gamma M_{az}\alpha\}` are pruned, cross-summed
    one observation at a time with a prune after each sum, and the union over actions is
    pruned once more. Cost: ``O(A Z K S^2)`` to project plus the LPs of :func:`prune`
    on sets of size up to ``|V_{az}| * |partial sum|``.
    """
    arr = model_arrays(pomdp)
    A, Z, S, _ = arr.M.shape
    alphas = np.asarray(alphas, dtype=np.float64)
    if alphas.ndim != 2 or alphas.shape[1] != S or alphas.shape[0] == 0:
        raise ValidationError(f"alphas must have shape (K, {S}) with K >= 1, got {alphas.shape}")
    proj = np.einsum("azxy,ky->azkx", arr.M, alphas) * arr.gamma
    proj += arr.R[:, None, None, :] / Z
    out_w: list[FloatArray] = []
    out_a: list[IntArray] = []
    for a in range(A):
        acc = proj[a, 0][prune(proj[a, 0], tol=tol)]
        for z in range(1, Z):
            part = proj[a, z][prune(proj[a, z], tol=tol)]
            cross = (acc[:, None, :] + part[None, :, :]).reshape(-1, S)
            acc = cross[prune(cross, tol=tol)]
        out_w.append(acc)
        out_a.append(np.full(acc.shape[0], a, dtype=np.int64))
    return _prune_with(np.vstack(out_w), np.concatenate(out_a), tol)


def solve_pomdp_exact(
    pomdp: POMDP,
    *,
    horizon: int,
    initial: str = "zero",
    tol: float | None = None,
    max_vectors: int = 5_000,
    callback: Callable[[Progress], Any] | None = None,
) -> ExactSolution:
    r"""Exact value iteration for ``horizon`` steps with LP pruning (incremental pruning).

    .. math:: V_{t+1} = H V_t, \qquad V_0 \in \{0,\ \text{blind lower bound},\ \text{FIB}\}

    where :math:`H` is the exact POMDP backup (:func:`exact_backup`). With
    ``initial="zero"``, ``V_H`` is the optimal ``H``-step value (any ``gamma`` in
    ``[0, 1]``, including the ``gamma = 1`` files). For ``gamma < 1``,
    ``initial="lower"`` starts from :func:`blind_lower_bound` and ``initial="upper"``
    from :func:`fib_upper_bound`; the backup is monotone and these satisfy
    :math:`H V_0 \ge V_0` (resp. :math:`\le`), so every ``V_H`` is then a lower (resp.,
    after adding ``prune_error``, an upper) bound on the infinite-horizon :math:`V^*`, and
    running both brackets it.

    For small models only: the number of vectors can grow doubly exponentially with ``H``
    in the worst case; each backup costs ``O(A Z K S^2)`` plus one small LP per candidate.

    Parameters
    ----------
    pomdp : POMDP
    horizon : int
        Number of backups ``H >= 0``.
    initial : {"zero", "lower", "upper"}
    tol : float, optional
        Pruning tolerance: each prune may lower the envelope by at most ``tol``. Default
        ``1e-8 * scale``, ``scale = max|r| / (1 - gamma)`` (``max|r| * H`` when
        ``gamma = 1``); much smaller values keep many near-identical vectors.
    max_vectors : int
        Stop with :class:`~mdpkit.errors.SolverError` if a backup yields more vectors.
    callback : callable, optional
        ``callback(info)`` with a :class:`~mdpkit.Progress` after each backup
        (``iteration = t``, ``total = horizon``, ``alphas`` the vectors ``(K, S)``);
        returning True stops the run (the result then holds the ``t`` backups done, with
        ``converged=False`` if ``t < horizon``).

    Returns
    -------
    ExactSolution

    Raises
    ------
    ValidationError
        On a bad argument.
    SolverError
        When a backup yields more than ``max_vectors`` vectors.

    Examples
    --------
    >>> import mdpkit
    >>> tiger = mdpkit.io.parse_pomdp('''discount: 0.95
    ... values: reward
    ... states: left right
    ... actions: listen open-left open-right
    ... observations: hear-left hear-right
    ... T: listen identity
    ... T: open-left uniform
    ... T: open-right uniform
    ... O: listen 0.85 0.15 0.15 0.85
    ... O: open-left uniform
    ... O: open-right uniform
    ... R: listen : * : * : * -1
    ... R: open-left : left : * : * -100
    ... R: open-left : right : * : * 10
    ... R: open-right : left : * : * 10
    ... R: open-right : right : * : * -100''')
    >>> sol = solve_pomdp_exact(tiger, horizon=2)    # listen twice: -1 - 0.95
    >>> round(sol.value, 6), sol.n_vectors
    (-1.95, (3, 5))
    """
    require_pomdp(pomdp)
    integer(horizon, "horizon", minimum=0)
    choice(initial, "initial", ("zero", "lower", "upper"))
    max_vectors = integer(max_vectors, "max_vectors")
    check_callback(callback)
    if tol is not None:
        tol = nonnegative(tol, "tol")
    if initial != "zero":
        require_discounted(pomdp.mdp, f"solve_pomdp_exact(initial={initial!r})")
    b0 = check_beliefs(pomdp, pomdp.start, "start")
    t0 = time.perf_counter()
    arr = model_arrays(pomdp)
    S, Z = pomdp.n_states, pomdp.n_observations
    g = arr.gamma
    H = int(horizon)
    r_max = float(np.max(np.abs(arr.R)))
    if tol is None:
        tol = max(1e-8 * r_max * (1.0 / (1.0 - g) if g < 1 else max(H, 1)), 1e-12)
    if initial == "zero":
        alphas = np.zeros((1, S))
        acts = np.zeros(1, dtype=np.int64)
        span = r_max / (1 - g) if g < 1 else np.inf
    else:
        low = blind_lower_bound(pomdp)
        up = fib_upper_bound(pomdp)
        span = float(up.max() - low.min(axis=1).max())
        alphas = low if initial == "lower" else up
        acts = np.arange(alphas.shape[0], dtype=np.int64)
        alphas, acts = _prune_with(alphas, acts, tol)
    counts: list[int] = []
    message = f"{H} exact backups"
    for _ in range(H):
        alphas, acts = exact_backup(pomdp, alphas, tol=tol)
        counts.append(int(alphas.shape[0]))
        info = Progress(
            method="exact",
            iteration=len(counts),
            total=H,
            seconds=time.perf_counter() - t0,
            alphas=alphas,
        )
        if alphas.shape[0] > max_vectors:
            raise SolverError(
                f"exact value iteration produced {alphas.shape[0]} vectors at step "
                f"{len(counts)} (max_vectors={max_vectors}); use solve_pomdp for this model"
            )
        if notify(callback, info) and len(counts) < H:
            message = f"stopped by the callback after {len(counts)} of {H} backups"
            break
    converged = len(counts) == H
    if not converged:
        warn_not_converged("exact", message)
    H = len(counts)
    tail = g**H * span if g < 1 else np.inf
    prune_error = 2 * Z * tol * (H if g >= 1 else (1 - g**H) / (1 - g))
    return ExactSolution(
        alphas=alphas,
        actions=acts,
        value=float(np.max(alphas @ b0)),
        horizon=H,
        initial=initial,
        tail=float(tail),
        prune_error=float(prune_error),
        n_vectors=tuple(counts),
        seconds=time.perf_counter() - t0,
        rule=AlphaVectorPolicy(alphas, acts),
        iterations=H,
        converged=converged,
        message=message,
    )
