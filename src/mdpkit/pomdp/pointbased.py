"""Point-based POMDP solver: PBVI backups on reachable beliefs, bracketed by a sawtooth bound.

The lower bound is point-based value iteration (Pineau, Gordon & Thrun 2003) on a set of
beliefs reachable from the start; the upper bound is the sawtooth interpolation
(Hauskrecht 2000) refined by point updates on the same set, as in HSVI (Smith & Simmons
2004). Where the two bounds still disagree at the start belief, HSVI trials grow the belief set
and update both bounds along the way until they meet there.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp

from mdpkit._typing import FloatArray, IntArray
from mdpkit._validate import as_generator, integer
from mdpkit.errors import ValidationError
from mdpkit.model import POMDP
from mdpkit._validate import require_discounted
from mdpkit.pomdp._arrays import Arrays, model_arrays
from mdpkit.pomdp._sim import sample_observations
from mdpkit.pomdp.belief import check_beliefs, update
from mdpkit.pomdp.bounds import blind_lower_bound, fib_upper_bound, qmdp_upper_bound
from mdpkit.pomdp.rules import AlphaVectorPolicy

__all__ = ["PomdpSolution", "collect_beliefs", "point_backup", "solve_pomdp"]

#: Beliefs closer than this in every coordinate are treated as the same point.
BELIEF_RESOLUTION = 1e-7
#: Largest ``A*Z*K*N`` block of projected values formed at once by a backup.
_BLOCK = 4_000_000
#: Largest number of stored sawtooth coefficients (queries x interpolation points).
_SAWTOOTH_ENTRIES = 8_000_000


@dataclass(frozen=True)
class PomdpSolution:
    """Result of :func:`solve_pomdp`.

    Attributes
    ----------
    value : float
        Lower bound on the optimal value at ``pomdp.start``: ``max_k b0 . alphas[k]``. Every
        vector is the exact value of an executable plan, so the bound is achievable.
    upper : float
        Upper bound on the optimal value at ``pomdp.start``: the smallest of the sawtooth
        bound on the belief set, the FIB bound and the QMDP bound there.
    fib, qmdp : float
        The fast informed bound and the QMDP bound at the start belief (both ``>= upper``).
    alphas : (K, S) float array
        Alpha vectors of the lower bound.
    actions : (K,) int array
        First action of each vector's plan.
    beliefs : (N, S) float array
        The belief set (the ``S`` corners of the simplex first, then the start belief).
    upper_values : (N,) float array
        Upper-bound values at ``beliefs``.
    iterations : int
        Synchronous PBVI sweeps over the phase-1 belief set.
    trials : int
        HSVI trials of phase 2 (0 when phase 1 closed the gap).
    seconds : float
    converged : bool
        Whether ``upper - value <= max(rtol * |upper|, atol)`` was reached.
    policy : AlphaVectorPolicy
        Greedy rule of the alpha vectors, usable in
        :func:`~mdpkit.pomdp.evaluate_pomdp_policy`.
    method : str
        ``"pbvi"``.
    """

    value: float
    upper: float
    fib: float
    qmdp: float
    alphas: FloatArray
    actions: IntArray
    beliefs: FloatArray
    upper_values: FloatArray
    iterations: int
    trials: int
    seconds: float
    converged: bool
    policy: AlphaVectorPolicy
    method: str = "pbvi"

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
            f"PBVI: value at start in [{self.value:.6g}, {self.upper:.6g}] "
            f"(gap {100 * self.relative_gap:.3g} %; FIB {self.fib:.6g}, QMDP {self.qmdp:.6g}); "
            f"{self.alphas.shape[0]} vectors, {self.beliefs.shape[0]} beliefs, "
            f"{self.iterations} sweeps, {self.trials} trials, {self.seconds:.2f} s"
        )


# ---------------------------------------------------------------------------- kernels
def _successors(arr: Arrays, B: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Successor beliefs ``(A, Z, N, S)`` (zero rows where impossible) and ``P(z | b, a)``."""
    pred = np.einsum("nx,axy->any", B, arr.T)
    joint = pred[:, None, :, :] * arr.O.transpose(0, 2, 1)[:, :, None, :]
    pz = joint.sum(axis=3)
    ok = pz > 0
    succ = np.zeros_like(joint)
    np.divide(joint, pz[..., None], out=succ, where=ok[..., None])
    return succ, pz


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

    Notes
    -----
    Cost ``O(A Z K S^2)`` for the projections plus ``O(A Z K S N)`` to choose among them.
    """
    arr = model_arrays(pomdp)
    G = np.asarray(alphas, dtype=np.float64)
    B = np.asarray(beliefs, dtype=np.float64)
    if G.ndim != 2 or G.shape[1] != pomdp.n_states or G.shape[0] == 0:
        raise ValidationError(f"alphas must have shape (K, {pomdp.n_states}), got {G.shape}")
    if B.ndim != 2 or B.shape[1] != pomdp.n_states:
        raise ValidationError(f"beliefs must have shape (N, {pomdp.n_states}), got {B.shape}")
    return _backup(arr, _project(arr, G), B)


def _project(arr: Arrays, G: FloatArray) -> FloatArray:
    """``gamma * g^k_{az}`` for every vector, shape ``(A, Z, K, S)``."""
    A, Z, S, _ = arr.M.shape
    g = (arr.M.reshape(A * Z * S, S) @ G.T).reshape(A, Z, S, -1).transpose(0, 1, 3, 2)
    return np.ascontiguousarray(g * arr.gamma)


def _backup(arr: Arrays, g: FloatArray, B: FloatArray) -> tuple[FloatArray, IntArray]:
    A, Z, K, S = g.shape
    N = B.shape[0]
    out = np.empty((N, S))
    acts = np.empty(N, dtype=np.int64)
    flat = g.reshape(A * Z * K, S)
    step = max(1, _BLOCK // max(1, A * Z * K))
    for s in range(0, N, step):
        b = B[s : s + step]
        n = b.shape[0]
        best = (flat @ b.T).reshape(A, Z, K, n).argmax(axis=2)
        a_idx = np.arange(A)[:, None, None]
        z_idx = np.arange(Z)[None, :, None]
        chosen = g[a_idx, z_idx, best]
        vec = arr.R[:, None, :] + chosen.sum(axis=1)
        val = np.einsum("ans,ns->an", vec, b)
        a_best = val.argmax(axis=0)
        out[s : s + n] = vec[a_best, np.arange(n)]
        acts[s : s + n] = a_best
    return out, acts


def _pbvi(
    arr: Arrays,
    B: FloatArray,
    G: FloatArray,
    acts: IntArray,
    *,
    tol: float,
    max_iter: int,
    deadline: float,
) -> tuple[FloatArray, IntArray, int]:
    """Synchronous point-based value iteration on ``B`` until no belief gains more than ``tol``.

    Keeps a new vector only where it improves its belief, and only vectors maximal at some
    belief of ``B``, so ``|G| <= |B|`` and the value on ``B`` never decreases.
    """
    V = (B @ G.T).max(axis=1)
    it = 0
    while it < max_iter:
        new, new_a = _backup(arr, _project(arr, G), B)
        better = np.einsum("ns,ns->n", new, B) > V
        cand = np.vstack([G, new[better]])
        cand_a = np.concatenate([acts, new_a[better]])
        vals = B @ cand.T
        used = np.unique(vals.argmax(axis=1))
        G, acts = cand[used], cand_a[used]
        V_new = vals[:, used].max(axis=1)
        gain = float(np.max(V_new - V))
        V = V_new
        it += 1
        if gain <= tol or time.perf_counter() > deadline:
            break
    return G, acts, it


def _sawtooth_coefficients(points: FloatArray, queries: FloatArray, S: int) -> sp.csr_array:
    r"""``C[q, j] = \min_{x: b_j(x) > 0} q(x) / b_j(x)`` for the non-corner points ``j >= S``."""
    mask = points > 0
    inv = np.zeros(points.shape)
    np.divide(1.0, points, out=inv, where=mask)
    blocks = []
    step = max(1, _BLOCK // max(1, points.shape[0] * S))
    for s in range(0, queries.shape[0], step):
        q = queries[s : s + step]
        c = np.where(mask[None, :, :], q[:, None, :] * inv[None, :, :], np.inf).min(axis=2)
        c[:, :S] = 0.0
        blocks.append(sp.csr_array(c))
    return sp.csr_array(sp.vstack(blocks)) if blocks else sp.csr_array((0, points.shape[0]))


def _sawtooth(points: FloatArray, v: FloatArray, C: sp.csr_array, queries: FloatArray, S: int):
    r"""Sawtooth bound at ``queries``: :math:`U(q) = q \cdot v_c + \min(0, \min_j C_{qj} d_j)`.

    ``v_c = v[:S]`` are the corner values and :math:`d_j = v_j - b_j \cdot v_c \le 0`.
    """
    vc = v[:S]
    d = np.minimum(v - points @ vc, 0.0)
    inner = C.multiply(d[None, :]).min(axis=1)
    inner = np.asarray(inner.todense() if sp.issparse(inner) else inner).reshape(-1)
    return queries @ vc + np.minimum(inner, 0.0)


def _upper_sweeps(
    arr: Arrays, B: FloatArray, v: FloatArray, *, tol: float, max_iter: int, deadline: float
) -> FloatArray:
    """Point updates of the sawtooth bound at all of ``B`` until none moves by more than ``tol``."""
    A, Z, S, _ = arr.M.shape
    succ, pz = _successors(arr, B)
    queries = succ.reshape(-1, S)
    C = _sawtooth_coefficients(B, queries, S)
    rb = B @ arr.R.T
    for _ in range(max_iter):
        U = _sawtooth(B, v, C, queries, S).reshape(A, Z, -1)
        nv = (rb.T + arr.gamma * (pz * U).sum(axis=1)).max(axis=0)
        nv = np.minimum(nv, v)
        change = float(np.max(v - nv))
        v = nv
        if change <= tol or time.perf_counter() > deadline:
            break
    return v


# ----------------------------------------------------------------------- belief sets
def _keys(B: FloatArray) -> list[bytes]:
    return [row.tobytes() for row in np.round(B / BELIEF_RESOLUTION).astype(np.int64)]


def collect_beliefs(
    pomdp: POMDP,
    *,
    n_beliefs: int = 500,
    n_walks: int = 100,
    walk_length: int = 60,
    rng: Any = 0,
) -> FloatArray:
    """A set of beliefs reachable from ``pomdp.start``, for point-based solvers.

    Breadth-first search over successor beliefs (every action and possible observation)
    fills up to half of the set; random walks of ``n_walks`` simulated episodes (uniform
    random actions, true hidden states, ``walk_length`` steps, stepping as one batch)
    fill the rest. Beliefs equal to within :data:`BELIEF_RESOLUTION` are merged. The
    ``S`` corners of the simplex come first, then the start belief.

    Returns
    -------
    (N, S) float array, ``N <= S + n_beliefs``.
    """
    arr = model_arrays(pomdp)
    gen = as_generator(rng)
    S, A = pomdp.n_states, pomdp.n_actions
    b0 = check_beliefs(pomdp, pomdp.start, "start")
    pts = [np.eye(S), b0[None, :]]
    seen = set(_keys(pts[0])) | set(_keys(pts[1]))
    count = 1
    frontier = b0[None, :]
    half = max(1, n_beliefs // 2)
    while count < half and frontier.shape[0]:
        succ, pz = _successors(arr, frontier)
        cand = succ[pz > 0]
        fresh = [i for i, k in enumerate(_keys(cand)) if k not in seen]
        if not fresh:
            break
        frontier = cand[fresh]
        room = half - count
        if frontier.shape[0] > room:
            frontier = frontier[np.sort(gen.permutation(frontier.shape[0])[:room])]
        seen.update(_keys(frontier))
        pts.append(frontier)
        count += frontier.shape[0]
    if n_walks > 0 and walk_length > 0 and count < n_beliefs:
        x = gen.choice(S, size=n_walks, p=b0 / b0.sum())
        Bw = np.tile(b0, (n_walks, 1))
        for _ in range(walk_length):
            a = gen.integers(A, size=n_walks)
            y, _r = pomdp.mdp.step(x, a, gen)
            z = sample_observations(pomdp, y, a, gen)
            Bw = update(pomdp, Bw, a, z)
            x = y
            take: list[int] = []
            for i, k in enumerate(_keys(Bw)):
                if k not in seen and count + len(take) < n_beliefs:
                    seen.add(k)
                    take.append(i)
            if take:
                pts.append(Bw[take])
                count += len(take)
            if count >= n_beliefs:
                break
    return np.vstack(pts)


def _sawtooth_at(points: FloatArray, v: FloatArray, q: FloatArray, S: int) -> FloatArray:
    """Sawtooth bound at a few beliefs ``q`` (dense coefficients, ``O(len(q) N S)``)."""
    mask = points[S:] > 0
    inv = np.zeros(mask.shape)
    np.divide(1.0, points[S:], out=inv, where=mask)
    c = np.where(mask[None, :, :], q[:, None, :] * inv[None, :, :], np.inf).min(axis=2)
    vc = v[:S]
    d = np.minimum(v[S:] - points[S:] @ vc, 0.0)
    inner = (c * d[None, :]).min(axis=1) if d.size else np.zeros(q.shape[0])
    return q @ vc + np.minimum(inner, 0.0)


@dataclass
class _Bounds:
    """Mutable working state of the HSVI phase (never returned)."""

    B: FloatArray
    v: FloatArray
    G: FloatArray
    acts: IntArray
    index: dict[bytes, int]

    def add(self, b: FloatArray, value: float) -> int:
        key = _keys(b[None, :])[0]
        hit = self.index.get(key)
        if hit is not None:
            return hit
        self.index[key] = self.B.shape[0]
        self.B = np.vstack([self.B, b[None, :]])
        self.v = np.append(self.v, value)
        return self.B.shape[0] - 1


def _local(
    arr: Arrays, st: _Bounds, b: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """At one belief: successors ``(A, Z, S)``, ``P(z|b,a)``, and both bounds at the successors."""
    A, Z, S, _ = arr.M.shape
    succ, pz = _successors(arr, b[None, :])
    q = succ[:, :, 0, :].reshape(A * Z, S)
    U = _sawtooth_at(st.B, st.v, q, S).reshape(A, Z)
    L = (q @ st.G.T).max(axis=1).reshape(A, Z)
    return succ[:, :, 0, :], pz[:, :, 0], U, L


def _hsvi(
    arr: Arrays,
    st: _Bounds,
    fib_vecs: FloatArray,
    *,
    b0: FloatArray,
    target: Callable[[], float],
    scale: float,
    deadline: float,
    max_beliefs: int,
) -> int:
    """HSVI trials from ``b0`` with local updates of both bounds (Smith & Simmons 2004).

    Each trial follows the upper-bound greedy action and the observation of largest
    weighted excess gap ``P(z|b,a) (U - L - eps gamma^{-t})`` until the gap at depth ``t``
    is below ``eps gamma^{-t}``; then a point backup (lower) and a point update (upper) are
    made at each visited belief, deepest first. Returns the number of trials.
    """
    S = arr.M.shape[2]
    g = arr.gamma
    trials = 0
    if g == 0:
        return trials  # one-step problem: the first phase is exact
    while time.perf_counter() <= deadline and st.B.shape[0] < max_beliefs:
        eps = target()
        if st.v[S] - float((st.G @ b0).max()) <= eps:
            break
        depth_cap = int(min(1000, np.ceil(np.log(eps / max(scale, eps)) / np.log(g)) + 2))
        path: list[int] = []
        b = b0
        for t in range(depth_cap):
            succ, pz, U, L = _local(arr, st, b)
            qu = arr.R @ b + g * (pz * U).sum(axis=1)
            start_v = min(
                float(_sawtooth_at(st.B, st.v, b[None, :], S)[0]), float((fib_vecs @ b).max())
            )
            i = st.add(b, start_v)
            st.v[i] = min(st.v[i], float(qu.max()))
            if st.v[i] - float((st.G @ b).max()) <= eps * g ** (-t):
                break
            path.append(i)
            a = int(qu.argmax())
            excess = pz[a] * (U[a] - L[a] - eps * g ** (-(t + 1)))
            z = int(excess.argmax())
            if not pz[a, z] > 0:
                break
            b = succ[a, z]
        for i in reversed(path):
            b = st.B[i]
            vec, act = _backup(arr, _project(arr, st.G), b[None, :])
            if float(vec[0] @ b) > float((st.G @ b).max()):
                st.G = np.vstack([st.G, vec])
                st.acts = np.append(st.acts, act)
            succ, pz, U, _L = _local(arr, st, b)
            st.v[i] = min(st.v[i], float((arr.R @ b + g * (pz * U).sum(axis=1)).max()))
        trials += 1
        if trials % 16 == 0:
            used = np.unique((st.B @ st.G.T).argmax(axis=1))
            st.G, st.acts = st.G[used], st.acts[used]
    return trials


# ----------------------------------------------------------------------------- solver
def solve_pomdp(
    pomdp: POMDP,
    *,
    rtol: float = 1e-3,
    atol: float = 1e-6,
    n_beliefs: int = 500,
    max_beliefs: int = 5_000,
    tol: float | None = None,
    max_iter: int = 5_000,
    max_seconds: float = 60.0,
    rng: Any = 0,
) -> PomdpSolution:
    r"""Solve a discounted POMDP by point-based value iteration with a certified gap.

    Phase 1 works on a belief set ``B`` reachable from the start belief ``b0``
    (:func:`collect_beliefs`):

    * PBVI: synchronous point backups (:func:`point_backup`) of all of ``B`` from the
      blind-policy lower bound, until no belief gains more than ``tol``. Every vector is
      the value of a plan, so ``value = max_k b0 . alpha_k <= V*(b0)``;
    * sawtooth: point updates of an upper bound on ``B`` from the FIB bound,

      .. math:: \bar v(b) \leftarrow \min\Big(\bar v(b), \max_a \big[ b \cdot r_a +
                \gamma \textstyle\sum_z P(z | b, a)\, \bar U(b^{az}) \big]\Big),

      where :math:`b^{az}` is eq. (1) and :math:`\bar U` the sawtooth interpolation of the
      point values, so ``upper >= V*(b0)``.

    If ``upper - value > max(rtol * |upper|, atol)`` then, phase 2, HSVI trials from
    ``b0`` add the beliefs where the bounds disagree and update both bounds there, until
    the gap closes, ``max_beliefs`` or ``max_seconds`` is reached.

    Parameters
    ----------
    pomdp : POMDP
        Needs ``gamma < 1``.
    rtol, atol : float
        Target gap at ``b0``, relative and absolute.
    n_beliefs : int
        Size of the phase-1 belief set.
    max_beliefs : int
        Stop growing the belief set beyond this size.
    tol : float, optional
        Per-sweep improvement below which a phase-1 bound counts as converged; default
        ``0.1 (1 - gamma)`` times the target gap (so the fixed point on ``B`` is within
        about a tenth of the target).
    max_iter : int
        Sweeps per phase-1 bound.
    max_seconds : float
        Wall-clock budget (phase-1 PBVI stops at half of it, the sawtooth sweeps at 80 %);
        the result is still valid (``converged=False``) if it runs out.
    rng : numpy.random.Generator or int
        For the random walks of :func:`collect_beliefs`.

    Returns
    -------
    PomdpSolution

    Notes
    -----
    A sweep of PBVI costs ``O(A Z K S^2 + A Z K S N)`` for ``K`` vectors and ``N``
    beliefs; a sawtooth sweep ``O(A Z N^2)`` at most (sparse coefficients, computed once in
    ``O(A Z N^2 S)``); a trial of depth ``d`` costs ``O(d A Z (N S + K S^2))``.

    Examples
    --------
    >>> import numpy as np, mdpkit
    >>> T = np.array([[[1, 0], [0, 1]], [[.5, .5], [.5, .5]], [[.5, .5], [.5, .5]]])
    >>> O = np.array([[[.85, .15], [.15, .85]], [[.5, .5], [.5, .5]], [[.5, .5], [.5, .5]]])
    >>> r = np.array([[-1, -100, 10], [-1, 10, -100]])
    >>> tiger = mdpkit.POMDP(mdpkit.MDP(T.transpose(1, 0, 2), r, 0.95), O.transpose(1, 0, 2))
    >>> sol = solve_pomdp(tiger)
    >>> round(sol.value, 1), round(sol.upper, 1), sol.converged   # V* = 19.371
    (19.4, 19.4, True)
    """
    require_discounted(pomdp.mdp, "solve_pomdp")
    for name, val in (("rtol", rtol), ("atol", atol)):
        if not (np.isfinite(val) and val >= 0):
            raise ValidationError(f"{name} must be a finite number >= 0, got {val!r}")
    for name, n in (("n_beliefs", n_beliefs), ("max_beliefs", max_beliefs), ("max_iter", max_iter)):
        integer(n, name)
    if not max_seconds > 0:
        raise ValidationError(f"max_seconds must be > 0, got {max_seconds!r}")
    if tol is not None and not (np.isfinite(tol) and tol > 0):
        raise ValidationError(f"tol must be a finite number > 0, got {tol!r}")
    gen = as_generator(rng)
    t0 = time.perf_counter()
    deadline = t0 + float(max_seconds)
    arr = model_arrays(pomdp)
    S = pomdp.n_states
    g = arr.gamma
    b0 = check_beliefs(pomdp, pomdp.start, "start")
    scale = max(float(np.max(np.abs(arr.R))) / (1.0 - g), 1e-300)

    qmdp = float((qmdp_upper_bound(pomdp) @ b0).max())
    fib_vecs = fib_upper_bound(pomdp)
    fib = float((fib_vecs @ b0).max())
    G = blind_lower_bound(pomdp)
    acts = np.arange(G.shape[0], dtype=np.int64)
    B = collect_beliefs(pomdp, n_beliefs=n_beliefs, rng=gen)
    v = (B @ fib_vecs.T).max(axis=1)
    upper = min(fib, qmdp)
    step_tol = (
        tol
        if tol is not None
        else max(1e-12 * scale, 0.1 * (1.0 - g) * max(rtol * abs(upper), atol))
    )
    # on a budget, the lower bound may use half of it and the upper bound most of the rest
    G, acts, iterations = _pbvi(
        arr, B, G, acts, tol=step_tol, max_iter=max_iter, deadline=t0 + 0.5 * max_seconds
    )
    if time.perf_counter() < deadline:
        # the sawtooth coefficients take N_up * A * Z * N_up entries: interpolate through the
        # first N_up beliefs only (the closest to b0), and start the others from them
        A, Z = pomdp.n_actions, pomdp.n_observations
        n_up = int(min(B.shape[0], max(S + 1, np.sqrt(_SAWTOOTH_ENTRIES / (A * Z)))))
        v[:n_up] = _upper_sweeps(
            arr,
            B[:n_up],
            v[:n_up],
            tol=step_tol,
            max_iter=max_iter,
            deadline=t0 + 0.8 * max_seconds,
        )
        for s in range(n_up, B.shape[0], 256):
            rest = B[s : s + 256]
            v[s : s + 256] = np.minimum(v[s : s + 256], _sawtooth_at(B[:n_up], v[:n_up], rest, S))
    st = _Bounds(B=B, v=v, G=G, acts=acts, index={k: i for i, k in enumerate(_keys(B))})

    def target() -> float:
        return max(rtol * abs(min(float(st.v[S]), fib, qmdp)), atol)

    trials = _hsvi(
        arr,
        st,
        fib_vecs,
        b0=b0,
        target=target,
        scale=scale,
        deadline=deadline,
        max_beliefs=max_beliefs,
    )
    used = np.unique((st.B @ st.G.T).argmax(axis=1))
    G, acts = st.G[used], st.acts[used]
    value = float((G @ b0).max())
    upper = min(float(st.v[S]), fib, qmdp)
    return PomdpSolution(
        value=value,
        upper=upper,
        fib=fib,
        qmdp=qmdp,
        alphas=G,
        actions=acts,
        beliefs=st.B,
        upper_values=st.v,
        iterations=iterations,
        trials=trials,
        seconds=time.perf_counter() - t0,
        converged=upper - value <= max(rtol * abs(upper), atol),
        policy=AlphaVectorPolicy(G, acts),
    )
