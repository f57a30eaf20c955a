"""Mixed observability: the factored search against the flat model with observation (x', z)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import mdpkit
from mdpkit.errors import ConvergenceWarning, ValidationError
from mdpkit.pomdp import observed_partition, solve_pomdp
from mdpkit.worlds.rocksample import ROCK_LAYOUTS


def random_momdp(
    rng: np.random.Generator, X: int, Y: int, A: int, Z: int, gamma: float
) -> tuple[mdpkit.POMDP, mdpkit.POMDP]:
    """A random MOMDP (states x * Y + y) and its flat twin whose observation is (x', z)."""
    S = X * Y
    P = rng.random((S, A, S)) ** 3
    P /= P.sum(axis=2, keepdims=True)
    O = rng.random((S, A, Z)) ** 2 + 1e-3
    O /= O.sum(axis=2, keepdims=True)
    r = rng.normal(size=(S, A))
    x = np.repeat(np.arange(X), Y)
    b0 = np.zeros(S)
    x0 = int(rng.integers(X))
    b0[x0 * Y : (x0 + 1) * Y] = rng.random(Y) + 0.1
    b0 /= b0.sum()
    mdp = mdpkit.MDP(P, r, gamma)
    twin = np.zeros((S, A, X * Z))
    for s in range(S):
        twin[s, :, x[s] * Z : (x[s] + 1) * Z] = O[s]
    return mdpkit.POMDP(mdp, O, start=b0, observed=x), mdpkit.POMDP(mdp, twin, start=b0)


def solve(p: mdpkit.POMDP, **kw: object) -> mdpkit.POMDPSolution:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        return solve_pomdp(p, rtol=0, atol=1e-10, max_backups=4_000, max_seconds=60, **kw)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**32 - 1),
    X=st.integers(1, 3),
    Y=st.integers(1, 2),
    A=st.integers(1, 2),
    Z=st.integers(1, 2),
)
def test_the_momdp_bracket_is_the_flat_twins_to_1e8(seed, X, Y, A, Z):
    mo, flat = random_momdp(np.random.default_rng(seed), X, Y, A, Z, 0.5)
    a, b = solve(mo), solve(flat)
    assert a.method == "momdp" and b.method == "hsvi"
    assert a.alphas.shape[1] == Y and b.alphas.shape[1] == X * Y
    # both brackets are sound for the same problem, so they overlap
    assert a.value <= b.upper + 1e-12 and b.value <= a.upper + 1e-12
    # point-based bounds close slowly on some random models: where both have closed to
    # 1e-8 they name the same value to 1e-8, and the model's bracket is that value
    if max(a.gap, b.gap) <= 1e-8:
        assert a.value == pytest.approx(b.value, abs=1e-8)
        assert a.upper == pytest.approx(b.upper, abs=1e-8)


def test_the_momdp_and_flat_searches_close_on_the_same_value():
    mo, flat = random_momdp(np.random.default_rng(0), 2, 2, 2, 2, 0.5)
    a, b = solve(mo), solve(flat)
    assert a.gap <= 1e-8 and b.gap <= 1e-8
    assert a.value == pytest.approx(b.value, abs=1e-8)


def test_a_larger_momdp_stays_inside_the_flat_bracket():
    mo, flat = random_momdp(np.random.default_rng(3), 3, 3, 2, 2, 0.9)
    a, b = solve(mo), solve(flat)
    assert a.value <= b.upper + 1e-9 and b.value <= a.upper + 1e-9
    rule = a.rule
    assert rule.factor is mo.factor and rule.value(mo.start) == pytest.approx(a.value)


def test_auto_picks_and_flat_is_kept(tiger):
    mo, _ = random_momdp(np.random.default_rng(4), 2, 2, 2, 2, 0.9)
    assert solve(mo).method == "momdp"
    assert solve(mo, method="flat").method == "hsvi"
    assert solve(tiger).method == "hsvi"
    with pytest.raises(ValidationError, match="method='momdp' needs"):
        solve_pomdp(tiger, method="momdp")
    with pytest.raises(ValidationError, match="method must be one of"):
        solve_pomdp(tiger, method="sarsop")


def test_the_benchmark_worlds_declare_their_factor():
    rs = mdpkit.worlds.rocksample(4, 4)
    f = rs.factor
    assert f is not None and (f.n_x, f.n_y) == (17, 16)  # 16 cells and the exit
    assert np.all(f.x[:-1] == np.arange(256) // 16)
    t = mdpkit.worlds.tag()
    assert t.factor is not None and (t.factor.n_x, t.factor.n_y) == (29, 30)
    assert ROCK_LAYOUTS[(11, 11)][0] == (0, 3) and len(ROCK_LAYOUTS[(11, 11)]) == 11


def test_rocksample_15_15_is_refused_with_its_memory():
    with pytest.raises(ValidationError, match=r"rocksample\(15, 15\) has 7,372,801 states.*GB"):
        mdpkit.worlds.rocksample(15, 15)


def test_the_momdp_policy_earns_its_lower_bound_on_rocksample_7_8():
    p = mdpkit.worlds.rocksample(7, 8)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        # a short run: whatever stops it, the rule earns at least the lower bound
        sol = solve_pomdp(p, max_backups=100, max_seconds=10)
        ev = mdpkit.evaluate_pomdp_policy(p, sol.rule, n_episodes=100, horizon=100, rng=3)
    assert sol.method == "momdp" and sol.alphas.shape[1] == 256
    se = ev.std / np.sqrt(100)
    assert ev.mean >= sol.value - 3 * se - 0.95**100 * 30


def test_a_partition_revealed_by_the_observations_is_found(tiger):
    mo, flat = random_momdp(np.random.default_rng(5), 3, 2, 2, 2, 0.9)
    x = observed_partition(flat)
    assert x is not None
    # the partition is the factor's, up to the naming of the blocks
    pairs = {(int(a), int(b)) for a, b in zip(x, mo.observed, strict=True)}
    assert len(pairs) == 3 == len({a for a, _ in pairs})
    assert observed_partition(tiger) is None
