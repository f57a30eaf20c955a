"""RockSample[n, k] (Smith & Simmons 2004): sample the good rocks, then leave to the east."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import scipy.sparse as sp

from mdpkit._validate import as_generator, integer, positive
from mdpkit.errors import ValidationError
from mdpkit.model import MDP, POMDP

__all__ = ["ROCK_LAYOUTS", "rocksample"]

#: Default rock positions ``(x, y)`` of the benchmark sizes: those of the RockSample models
#: distributed with the APPL (SARSOP) and DESPOT solvers, with their start cell
#: ``(0, n // 2)``, so figures compare with theirs (the paper's text lists no layout).
ROCK_LAYOUTS: dict[tuple[int, int], tuple[tuple[int, int], ...]] = {
    (4, 4): ((3, 1), (2, 1), (1, 3), (1, 0)),
    (5, 5): ((2, 4), (0, 4), (3, 3), (2, 2), (4, 1)),
    (5, 7): ((1, 0), (2, 1), (1, 2), (2, 2), (4, 2), (0, 3), (3, 4)),
    (7, 8): ((2, 0), (0, 1), (3, 1), (6, 3), (2, 4), (3, 4), (5, 5), (1, 6)),
    (11, 11): (
        (0, 3),
        (0, 7),
        (1, 8),
        (2, 4),
        (3, 3),
        (3, 8),
        (4, 3),
        (5, 8),
        (6, 1),
        (9, 3),
        (9, 9),
    ),  # fmt: skip
}
#: Largest model, in bytes of its flat arrays (``P``, ``r``, ``O``), that is built.
MAX_BYTES = 6 * 2**30
_MOVES = ((0, 1), (0, -1), (1, 0), (-1, 0))


def rock_layout(
    n: int, k: int, rocks: Any, start: Any, rng: Any
) -> tuple[tuple[tuple[int, int], ...], tuple[int, int]]:
    """Checked rock cells and start cell of RockSample[n, k].

    :data:`~mdpkit.worlds.rocksample.ROCK_LAYOUTS` for the benchmark sizes, else ``k``
    distinct cells drawn with ``rng`` (the explicit model's rule).
    """
    if k > n * n:
        raise ValidationError(f"k must be at most n^2 = {n * n} rocks, got {k}")
    if rocks is None:
        if (n, k) in ROCK_LAYOUTS:
            rocks = ROCK_LAYOUTS[(n, k)]
        else:
            cells = as_generator(rng).choice(n * n, size=k, replace=False)
            rocks = tuple((int(c) % n, int(c) // n) for c in cells)
    pos = tuple(tuple(int(v) for v in rc) for rc in rocks)
    if len(pos) != k or any(len(p) != 2 for p in pos):
        raise ValidationError(f"rocks must hold k = {k} pairs (x, y), got {rocks!r}")
    for i, (x, y) in enumerate(pos):
        if not (0 <= x < n and 0 <= y < n):
            raise ValidationError(f"rocks[{i}] = {(x, y)} is outside the {n} x {n} grid")
    if len(set(pos)) != k:
        raise ValidationError(f"rocks must be distinct cells, got {pos}")
    sx, sy = start if start is not None else (0, n // 2)
    if not (0 <= sx < n and 0 <= sy < n):
        raise ValidationError(f"start = {(sx, sy)} is outside the {n} x {n} grid")
    return pos, (int(sx), int(sy))  # type: ignore[return-value]


def rocksample(
    n: int,
    k: int,
    *,
    rocks: Any = None,
    start: tuple[int, int] | None = None,
    half_efficiency: float = 20.0,
    gamma: float = 0.95,
    rng: Any = 0,
    generative: bool = False,
) -> Any:
    r"""The RockSample[n, k] POMDP of Smith & Simmons (2004): ``n^2 2^k + 1`` states.

    A robot on an ``n x n`` grid knows its position and the positions of ``k`` rocks,
    each good or bad (independently 1/2 at the start). State ``(x + n y) 2^k + m``, where
    bit ``i`` of ``m`` says rock ``i`` is good; the last state is the exit (absorbing,
    reward 0). Actions, in order: ``North`` (``y + 1``), ``South``, ``East``, ``West``,
    ``Sample``, ``Check0 .. Check{k-1}``. The robot's cell is the model's observed factor
    (:attr:`~mdpkit.POMDP.observed`; the exit is a value of its own), so
    :func:`~mdpkit.solve_pomdp` keeps beliefs over the ``2^k`` rock states of one cell.
    Moves are deterministic (a wall leaves the robot
    in place) and cost nothing, except ``East`` from the last column, which exits with
    ``+10``. ``Sample`` on a good rock earns ``+10`` and turns it bad; on a bad rock, or
    where there is no rock, ``-10``. ``Check_i`` returns ``good`` or ``bad`` for rock ``i``,
    correct with probability :math:`(1 + \eta)/2`, :math:`\eta = 2^{-d/d_0}` for the
    Euclidean distance ``d`` to the rock and ``d_0 = half_efficiency``; every other action
    observes ``none``.

    Parameters
    ----------
    n, k : int
        Grid size and number of rocks (``n^2 2^k + 1`` states; ``k <= 16``).
    rocks : sequence of (x, y), optional
        Rock positions, distinct cells. Default: :data:`ROCK_LAYOUTS` for the benchmark
        sizes, else ``k`` distinct cells drawn with ``rng``.
    start : (x, y), optional
        Robot start cell; default ``(0, n // 2)``.
    half_efficiency : float
        The distance ``d_0`` at which a check is right with probability 3/4.
    gamma : float
        Discount (0.95 in the paper).
    rng : numpy.random.Generator or int
        Only for the default rock positions of sizes outside :data:`ROCK_LAYOUTS`.
    generative : bool
        Return the compiled simulator of the same model instead
        (:class:`~mdpkit.online.CompiledSimulator`; no flat state space, so any size).

    Returns
    -------
    POMDP or CompiledSimulator

    Raises
    ------
    ValidationError
        On a bad size or rock position, or a model whose flat arrays would exceed
        :data:`MAX_BYTES` (6 GiB; RockSample[15, 15] needs about 9 GB): the message names
        the memory.

    References
    ----------
    T. Smith and R. Simmons, "Heuristic search value iteration for POMDPs", UAI 2004,
    section 6 (RockSample).

    Examples
    --------
    >>> p = rocksample(4, 4)
    >>> p.n_states, p.n_actions, p.n_observations
    (257, 9, 3)
    >>> float(p.mdp.r[(3 + 4 * 1) * 16 + 0b0001, 4])   # sample rock 0 at (3, 1), good
    10.0
    """
    if generative:
        from mdpkit.worlds._rocksample_sim import rocksample_simulator

        return rocksample_simulator(
            n, k, rocks=rocks, start=start, half_efficiency=half_efficiency, gamma=gamma, rng=rng
        )
    n = integer(n, "n", minimum=1)
    k = integer(k, "k", minimum=0, maximum=16)
    d0 = positive(half_efficiency, "half_efficiency")
    pos, (sx, sy) = rock_layout(n, k, rocks, start, rng)
    M = 1 << k
    S, A = n * n * M + 1, 5 + k
    need = S * A * (8 + 8 + 8 + 3 * 8 + 8) + 8 * S  # P (data, indices, rows), r, O; labels
    if need > MAX_BYTES:
        raise ValidationError(
            f"rocksample({n}, {k}) has {S:,} states: its flat arrays need about "
            f"{need / 1e9:.1f} GB, above the {MAX_BYTES / 2**30:.0f} GiB this builder allows"
        )
    exit_state = S - 1
    rock_at = {p: i for i, p in enumerate(pos)}
    rows: list[int] = []
    cols: list[int] = []
    r = np.zeros((S, A))
    O = np.zeros((S, A, 3))
    O[:, :, 2] = 1.0
    for cell in range(n * n):
        x, y = cell % n, cell // n
        rock = rock_at.get((x, y))
        for m in range(M):
            s = cell * M + m
            for a in range(A):
                rows.append(s * A + a)
                if a < 4:
                    nx, ny = x + _MOVES[a][0], y + _MOVES[a][1]
                    if nx >= n:
                        cols.append(exit_state)
                        r[s, a] = 10.0
                        continue
                    if not (0 <= nx < n and 0 <= ny < n):
                        nx, ny = x, y
                    cols.append((nx + n * ny) * M + m)
                elif a == 4:
                    good = rock is not None and bool(m >> rock & 1)
                    r[s, a] = 10.0 if good else -10.0
                    cols.append(cell * M + (m & ~(1 << rock)) if rock is not None else s)
                else:
                    cols.append(s)
    for a in range(A):
        rows.append(exit_state * A + a)
        cols.append(exit_state)
    P = sp.csr_array((np.ones(len(rows)), (rows, cols)), shape=(S * A, S))
    for i, (rx, ry) in enumerate(pos):
        a = 5 + i
        for cell in range(n * n):
            x, y = cell % n, cell // n
            eta = 2.0 ** (-math.hypot(x - rx, y - ry) / d0)
            right = (1.0 + eta) / 2.0
            for m in range(M):
                s = cell * M + m
                good = bool(m >> i & 1)
                O[s, a, :] = (right, 1.0 - right, 0.0) if good else (1.0 - right, right, 0.0)
    b0 = np.zeros(S)
    b0[(sx + n * sy) * M : (sx + n * sy + 1) * M] = 1.0 / M
    actions = ("North", "South", "East", "West", "Sample") + tuple(f"Check{i}" for i in range(k))
    labels = [f"({c % n},{c // n}) rocks={m:0{max(k, 1)}b}" for c in range(n * n) for m in range(M)]
    labels.append("exit")
    mdp = MDP(P, r, gamma, state_labels=labels, action_labels=actions)
    observed = np.append(np.repeat(np.arange(n * n), M), n * n)
    return POMDP(mdp, O, start=b0, observation_labels=("good", "bad", "none"), observed=observed)
