"""Tools for testing code built on mdpkit: random sparse MDPs and model conformance checks.

:func:`check_solver` checks that a solver or learner keeps the result contract (the
``Result`` fields, read-only arrays, the ``Progress`` records, the callback stop and its one
``ConvergenceWarning``, a certified ``error_bound``).

:func:`check_mdp` and :func:`check_pomdp` check a model's invariants; :func:`check_sampling`
and :func:`check_determinism` check its behaviour as a simulator, in the manner of
Gymnasium's environment checker; :func:`builtin_models` yields every kind of model the
package builds (no data files needed), and :func:`check_all` runs every check over them.
"""

from __future__ import annotations

import dataclasses
import inspect
import warnings
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import scipy.sparse as sp

from mdpkit._result import Progress, Result
from mdpkit._validate import as_generator, integer, positive, require_mdp, require_pomdp
from mdpkit.errors import ConvergenceWarning, ValidationError
from mdpkit.model import MDP, POMDP, ROW_SUM_TOL

__all__ = [
    "builtin_models",
    "check_all",
    "check_determinism",
    "check_mdp",
    "check_pomdp",
    "check_sampling",
    "check_simulator",
    "check_solver",
    "random_mdp",
]

#: Default width of the sampling check, in standard deviations of a binomial frequency.
SAMPLING_SIGMAS = 6.0


def random_mdp(
    n_states: int,
    n_actions: int,
    n_successors: int,
    rng: Any,
    *,
    gamma: float = 0.95,
) -> MDP:
    """Build a random sparse MDP.

    Each ``(x, a)`` has ``n_successors`` successors drawn uniformly (with replacement, so
    possibly fewer distinct ones) with random weights; ``r ~ N(0, 1)``.

    Built straight into CSR arrays: memory ``O(S * A * n_successors)``.

    Parameters
    ----------
    n_states, n_actions, n_successors : int
        ``S``, ``A`` and successors drawn per pair, all ``>= 1``.
    rng : numpy.random.Generator or int
        Randomness; the same seed gives the same model.
    gamma : float, keyword-only
        The discount.

    Returns
    -------
    MDP

    Examples
    --------
    >>> m = random_mdp(10, 2, 3, rng=0)
    >>> m.n_states, m.n_actions, m.P.shape, bool(m.P.nnz <= 10 * 2 * 3)
    (10, 2, (20, 10), True)
    """
    n_states = integer(n_states, "n_states")
    n_actions = integer(n_actions, "n_actions")
    n_successors = integer(n_successors, "n_successors")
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

    Parameters
    ----------
    mdp : MDP

    Raises
    ------
    AssertionError
        Naming the first invariant that fails.
    ValidationError
        When ``mdp`` is not an :class:`~mdpkit.MDP`.

    Examples
    --------
    >>> from mdpkit import worlds
    >>> check_mdp(worlds.lab("stochastic"))
    """
    require_mdp(mdp)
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


def check_pomdp(pomdp: POMDP) -> None:
    """Raise ``AssertionError`` unless ``pomdp`` honours every invariant of :class:`POMDP`.

    Checks its MDP with :func:`check_mdp`, then that ``O`` has shape ``(S, A, Z)``, is
    finite, non-negative and row-stochastic, that the start belief is a distribution over
    the states, that the arrays are read-only and that there is one label per observation.

    Parameters
    ----------
    pomdp : POMDP

    Raises
    ------
    AssertionError
        Naming the first invariant that fails.
    ValidationError
        When ``pomdp`` is not a :class:`~mdpkit.POMDP`.

    Examples
    --------
    >>> from mdpkit import worlds
    >>> check_pomdp(worlds.lab_pomdp())
    """
    require_pomdp(pomdp)
    check_mdp(pomdp.mdp)
    S, A = pomdp.n_states, pomdp.n_actions
    obs = pomdp.O
    shape_ok = obs.ndim == 3 and obs.shape[:2] == (S, A)
    _require(shape_ok, f"O has shape {obs.shape}, expected (S, A, Z)")
    Z = obs.shape[2]
    _require(Z >= 1 and Z == pomdp.n_observations, f"n_observations is {pomdp.n_observations}")
    _require(bool(np.all(np.isfinite(obs)) and np.all(obs >= 0)), "O has a negative or NaN entry")
    sums_ok = bool(np.all(np.abs(obs.sum(axis=2) - 1) <= ROW_SUM_TOL))
    _require(sums_ok, "a row of O does not sum to 1")
    b0 = pomdp.start
    _require(b0.shape == (S,), f"start has shape {b0.shape}, expected {(S,)}")
    _require(
        bool(np.all(b0 >= 0)) and abs(float(b0.sum()) - 1) <= ROW_SUM_TOL,
        "start is not a distribution over the states",
    )
    _require(not obs.flags.writeable and not b0.flags.writeable, "POMDP arrays are writable")
    n_labels = len(pomdp.observation_labels)
    _require(n_labels == Z, f"{n_labels} observation labels for {Z} observations")


def _pairs(mdp: MDP, max_pairs: int, gen: np.random.Generator) -> np.ndarray:
    """Row indices ``x*A + a`` to sample: all of them, or ``max_pairs`` drawn at random."""
    n_rows = mdp.n_states * mdp.n_actions
    if n_rows <= max_pairs:
        return np.arange(n_rows)
    return np.sort(gen.choice(n_rows, size=max_pairs, replace=False))


def check_sampling(
    mdp: MDP,
    rng: Any = 0,
    *,
    n_samples: int = 4000,
    max_pairs: int = 64,
    sigmas: float = SAMPLING_SIGMAS,
) -> None:
    r"""Raise ``AssertionError`` unless :meth:`MDP.step` samples ``P`` and ``r`` faithfully.

    For every pair (or ``max_pairs`` pairs drawn at random) it draws ``n`` = ``n_samples``
    next states with one vectorised ``step`` call and checks that

    - every sampled successor has ``P[x, a, y] > 0`` and every reward equals ``r[x, a]``;
    - each empirical frequency :math:`\hat p` is within the statistical tolerance
      :math:`|\hat p - p| \le k \sqrt{p (1 - p) / n} + 1/n` of ``p = P[x, a, y]``, with
      ``k = sigmas`` (default 6: a correct sampler fails an entry with probability below
      about ``1e-8`` by the normal approximation, plus the ``1/n`` rounding slack).

    Cost ``O(pairs * n_samples * log nnz(P))``.

    Parameters
    ----------
    mdp : MDP
    rng : numpy.random.Generator or int
        Randomness of the draws (default seed 0).
    n_samples : int, keyword-only
        Draws per pair.
    max_pairs : int, keyword-only
        At most this many state-action pairs are checked.
    sigmas : float, keyword-only
        Width of the tolerance ``k``.

    Raises
    ------
    AssertionError
        Naming the first pair and successor that fails.

    Examples
    --------
    >>> from mdpkit import worlds
    >>> check_sampling(worlds.lab("stochastic"), rng=1)
    """
    require_mdp(mdp)
    n = integer(n_samples, "n_samples")
    k = positive(sigmas, "sigmas")
    gen = as_generator(rng)
    A = mdp.n_actions
    rows = _pairs(mdp, integer(max_pairs, "max_pairs"), gen)
    xs, acts = np.repeat(rows // A, n), np.repeat(rows % A, n)
    y, reward = mdp.step(xs, acts, gen)
    _require(bool(np.all(reward == mdp.r[xs, acts])), "step returned a reward other than r[x, a]")
    P = mdp.P
    for j, row in enumerate(rows):
        x, a = divmod(int(row), A)
        got = np.bincount(y[j * n : (j + 1) * n], minlength=mdp.n_states) / n
        p = np.zeros(mdp.n_states)
        lo, hi = P.indptr[row], P.indptr[row + 1]
        np.add.at(p, P.indices[lo:hi], P.data[lo:hi])
        outside = np.flatnonzero((p == 0) & (got > 0))
        _require(
            outside.size == 0,
            f"step({x}, {a}) sampled state {outside[:1].tolist()} where P[{x}, {a}, y] = 0",
        )
        bound = k * np.sqrt(p * (1 - p) / n) + 1.0 / n
        off = np.flatnonzero(np.abs(got - p) > bound)
        if off.size:
            z = int(off[0])
            raise AssertionError(
                f"step({x}, {a}) sampled state {z} with frequency {got[z]:.4f} over {n} draws; "
                f"P[{x}, {a}, {z}] = {p[z]:.4f} (tolerance {bound[z]:.4f})"
            )


def check_simulator(
    pomdp: POMDP,
    simulator: Any,
    rng: Any = 0,
    *,
    n_samples: int = 4000,
    max_pairs: int = 32,
    sigmas: float = SAMPLING_SIGMAS,
) -> None:
    r"""Raise ``AssertionError`` unless a generative model samples the explicit ``pomdp``.

    The sibling of :func:`check_sampling` for simulators
    (:class:`~mdpkit.online.GenerativePOMDP` or :class:`~mdpkit.online.CompiledSimulator`,
    e.g. ``worlds.rocksample(4, 4, generative=True)`` against ``worlds.rocksample(4, 4)``):
    states must be numbered alike. For every pair (or ``max_pairs`` pairs drawn at random)
    it draws ``n`` = ``n_samples`` steps and checks that every reward equals ``r[x, a]``
    and that each joint frequency of ``(y, z)`` is within
    :math:`k \sqrt{p (1 - p) / n} + 1/n` of :math:`p = P[x, a, y]\, O[y, a, z]`
    (``k = sigmas``, default 6). Cost ``O(pairs * n_samples)`` simulator steps.

    Raises
    ------
    AssertionError
        Naming the first pair and outcome that fails.
    """
    from mdpkit.online import as_simulator

    require_pomdp(pomdp)
    sim = as_simulator(simulator)
    n = integer(n_samples, "n_samples")
    k = positive(sigmas, "sigmas")
    gen = as_generator(rng)
    S, A, Z = pomdp.n_states, pomdp.n_actions, pomdp.n_observations
    _require(sim.n_actions == A, f"simulator has {sim.n_actions} actions, the model {A}")
    P, O, r = pomdp.mdp.P, pomdp.O, pomdp.mdp.r
    for row in _pairs(pomdp.mdp, integer(max_pairs, "max_pairs"), gen):
        x, a = divmod(int(row), A)
        counts = np.zeros((S, Z))
        for _ in range(n):
            y, z, reward, _ = sim.sample(x, a, gen)
            _require(0 <= y < S and 0 <= z < Z, f"step({x}, {a}) returned ({y}, {z}) out of range")
            _require(reward == r[x, a], f"step({x}, {a}) returned reward {reward}, r = {r[x, a]}")
            counts[y, z] += 1
        p = np.zeros(S)
        lo, hi = P.indptr[row], P.indptr[row + 1]
        np.add.at(p, P.indices[lo:hi], P.data[lo:hi])
        joint = p[:, None] * O[:, a, :]
        got = counts / n
        bound = k * np.sqrt(joint * (1 - joint) / n) + 1.0 / n
        bad = np.argwhere((np.abs(got - joint) > bound) | ((joint == 0) & (got > 0)))
        if bad.size:
            y, z = (int(v) for v in bad[0])
            raise AssertionError(
                f"step({x}, {a}) gave (y, z) = ({y}, {z}) with frequency {got[y, z]:.4f} over "
                f"{n} draws; P[x, a, y] O[y, a, z] = {joint[y, z]:.4f} (tolerance "
                f"{bound[y, z]:.4f})"
            )


def check_determinism(mdp: MDP, seed: int = 0, *, n_steps: int = 200) -> None:
    """Raise ``AssertionError`` unless the same seed gives the same step sequence.

    Follows one trajectory of ``n_steps`` uniformly random actions twice from
    ``numpy.random.default_rng(seed)`` (actions and next states drawn from the one
    generator) and compares the states, actions and rewards; a third run with another seed
    must also be a valid trajectory. With gymnasium installed, the same is checked for
    :class:`mdpkit.envs.MDPEnv` through ``reset(seed=seed)``.

    Parameters
    ----------
    mdp : MDP
    seed : int
        The seed replayed.
    n_steps : int, keyword-only
        Length of the trajectory.

    Raises
    ------
    AssertionError
        When the two runs differ.

    Examples
    --------
    >>> from mdpkit import worlds
    >>> check_determinism(worlds.lab("soft_obstacle"), seed=3)
    """
    require_mdp(mdp)
    as_generator(seed, name="seed")
    T = integer(n_steps, "n_steps")

    def trajectory(s: int) -> tuple[list[int], list[int], list[float]]:
        gen = np.random.default_rng(s)
        x = int(gen.integers(mdp.n_states))
        states, actions, rewards = [x], [], []
        for _ in range(T):
            a = int(gen.integers(mdp.n_actions))
            x, reward = mdp.step(x, a, gen)
            states.append(int(x))
            actions.append(a)
            rewards.append(float(reward))
        return states, actions, rewards

    first, again = trajectory(seed), trajectory(seed)
    _require(first == again, f"two runs with seed {seed} gave different step sequences")
    other = trajectory(seed + 1)
    P = mdp.P
    for x, a, y in zip(other[0][:-1], other[1], other[0][1:], strict=True):
        _require(
            P[x * mdp.n_actions + a, y] > 0,
            f"step({x}, {a}) went to state {y}, which has probability 0",
        )
    try:
        from mdpkit.envs import MDPEnv, gymnasium
    except ImportError:  # pragma: no cover - the module itself always imports
        return
    if gymnasium is None:
        return

    def episode() -> list[tuple[int, float]]:
        env = MDPEnv(mdp)
        obs, _ = env.reset(seed=seed)
        env.action_space.seed(seed)
        out = [(int(obs), 0.0)]
        for _ in range(min(T, 50)):
            y, reward, *_ = env.step(env.action_space.sample())
            out.append((int(y), float(reward)))
        return out

    _require(episode() == episode(), f"MDPEnv.reset(seed={seed}) did not replay the episode")


def builtin_models() -> Iterator[tuple[str, MDP | POMDP]]:
    """``(name, model)`` for every kind of model the package builds, without data files.

    The four lab worlds, a sequential task, a custom grid with every cell kind, the lab's
    goal-sensor POMDP, a random sparse MDP, and the POMDP benchmark worlds where the
    package provides them. Small sizes, so the checks over them run in seconds.

    Examples
    --------
    >>> names = [name for name, _ in builtin_models()]
    >>> names[:4]
    ['deterministic', 'stochastic', 'hard_obstacle', 'soft_obstacle']
    """
    from mdpkit import worlds

    for name in worlds.LAB_WORLDS:
        yield name, worlds.lab(name)
    yield "sequential", worlds.sequential(worlds.lab("hard_obstacle"), [9, 14, 9])
    yield "grid", worlds.grid(["..#~", "G..."], 0.5, 0.3, 0.2, gamma=0.9)
    yield "lab_pomdp", worlds.lab_pomdp()
    yield "random", random_mdp(40, 3, 4, 0)
    if hasattr(worlds, "tag"):
        yield "tag", worlds.tag()
    if hasattr(worlds, "rocksample"):
        yield "rocksample", worlds.rocksample(4, 4)


def check_all(model: MDP | POMDP, rng: Any = 0) -> None:
    """Every check of this module on ``model``: invariants, sampling and determinism.

    Examples
    --------
    >>> from mdpkit import worlds
    >>> check_all(worlds.lab_pomdp())
    """
    if isinstance(model, POMDP):
        check_pomdp(model)
        mdp = model.mdp
    else:
        check_mdp(model)
        mdp = model
    check_sampling(mdp, rng)
    check_determinism(mdp)


def _check_result(res: Any) -> None:
    """The :class:`~mdpkit.Result` fields, with their types, and read-only arrays."""
    _require(isinstance(res, Result), f"result {type(res).__name__} lacks the Result fields")
    _require(isinstance(res.method, str) and res.method, f"method {res.method!r}")
    _require(isinstance(res.converged, bool), f"converged {res.converged!r} is not a bool")
    _require(isinstance(res.message, str) and res.message, f"message {res.message!r}")
    _require(isinstance(res.iterations, int) and res.iterations >= 0, "iterations")
    _require(isinstance(res.seconds, float) and res.seconds >= 0, f"seconds {res.seconds!r}")
    for f in dataclasses.fields(res):
        value = getattr(res, f.name)
        if isinstance(value, np.ndarray):
            _require(not value.flags.writeable, f"result.{f.name} is writeable")


def _check_records(records: list[Any], res: Any) -> None:
    """Every :class:`~mdpkit.Progress` record names the result's method and counts within."""
    last = 0
    for info in records:
        _require(isinstance(info, Progress), f"callback got {type(info).__name__}")
        _require(info.method == res.method, f"Progress.method {info.method!r} != {res.method!r}")
        _require(info.iteration >= last, f"iteration went back from {last} to {info.iteration}")
        _require(info.total == 0 or info.iteration <= info.total, "iteration > total")
        _require(info.iteration <= res.iterations, "Progress.iteration > result.iterations")
        for name in ("value", "policy"):
            a = getattr(info, name)
            _require(a is None or not a.flags.writeable, f"Progress.{name} is writeable")
        last = info.iteration


def _run(fn: Callable[..., Any], args: tuple[Any, ...], options: dict[str, Any]) -> Any:
    """``fn(*args, **options)`` and the :class:`~mdpkit.ConvergenceWarning` s it issued."""
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        res = fn(*args, **options)
    n = sum(issubclass(w.category, ConvergenceWarning) for w in seen)
    _require(
        n == (0 if res.converged else 1), f"{n} ConvergenceWarnings, converged={res.converged}"
    )
    return res


def check_solver(fn: Callable[..., Any], *args: Any, V_star: Any = None, **options: Any) -> Any:
    """Check that the solver or learner ``fn`` keeps mdpkit's result contract.

    Runs ``fn(*args, **options)`` (with a recording ``callback`` if ``fn`` takes one) and
    asserts: the result has the :class:`~mdpkit.Result` fields with their types and only
    read-only arrays; each :class:`~mdpkit.Progress` record has the result's ``method``,
    ``iteration <= total`` (where ``total > 0``) and ``<= result.iterations``, and read-only
    arrays; one :class:`~mdpkit.ConvergenceWarning` exactly when ``converged`` is False; with
    ``V_star``, ``max |V - V*| <= error_bound``. Then, if ``fn`` takes a callback, a run
    whose callback returns ``True`` must end with ``converged=False`` and exactly one
    warning. Raises ``AssertionError`` naming the broken rule; returns the first result.

    Examples
    --------
    >>> import mdpkit
    >>> from mdpkit import worlds
    >>> check_solver(mdpkit.value_iteration, worlds.lab("stochastic")).method
    'value_iteration'
    """
    if not callable(fn):
        raise ValidationError(f"fn must be a solver function, got {type(fn).__name__}")
    takes_callback = "callback" in inspect.signature(fn).parameters
    records: list[Any] = []
    first = dict(options, callback=records.append) if takes_callback else options
    res = _run(fn, args, first)
    _check_result(res)
    _check_records(records, res)
    if V_star is not None:
        err = float(np.max(np.abs(np.asarray(res.V) - np.asarray(V_star))))
        _require(err <= res.error_bound + 1e-12, f"|V - V*| = {err} > error_bound")
    if takes_callback:
        calls: list[Any] = []

        def stop(info: Any) -> bool:
            calls.append(info)
            return True

        stopped = _run(fn, args, dict(options, callback=stop))
        _require(calls, "the callback was never called")
        _require(not stopped.converged, "a callback returning True left converged=True")
        _check_records(calls, stopped)
    return res
