"""The point-based solver on the small files of shared/data/pomdp, bounds, and its rule.

How each reference value V*(b0) at the file's start belief was established (mdpkit's own
exact solver, ``solve_pomdp_exact``, run offline; "lower H" starts from the blind-policy
lower bound, "upper H" from the FIB upper bound, so after H exact backups the two values
bracket V* whatever H is):

=================  ===========  ==========================================================
file               V*(b0)       established by
=================  ===========  ==========================================================
tiger.95           19.371370    lower 300: 19.3713599, upper 300: 19.3713822 (the value in
                                the literature is 19.37)
tiger.aaai         1.9334390    lower 80: 1.93343898, upper 80: 1.93343899
1d                 1.2603448    lower 80 = upper 80 = 1.26034483
parr95.95          7.2010399    lower 400 = upper 400 = 7.20103992
paint.95           3.2935971    lower 400: 3.29359708, upper 400: 3.29359709
cheese.95          3.4862065    lower 300: 3.48620615, upper 300: 3.48620682
mini-hall2         2.7142810    lower 300: 2.71428071 (gamma^300 tail 9e-7)
stand-tiger.95     50.377242    exact VI is out of reach (over 100 vectors and seconds per
                                backup; lower 20: 24.12 only); solve_pomdp(rtol=1e-6)
                                certified [50.3772224, 50.3772626]
shuttle.95         32.889723    exact VI is out of reach (over 200 vectors per backup;
                                lower 50: 30.50 only); solve_pomdp(rtol=1e-6) certified
                                [32.8897217, 32.8897247]
=================  ===========  ==========================================================

The two references that rest on ``solve_pomdp`` itself use the same bound machinery that
the seven exact references check here, and every test also checks the solver's own
certificate ``upper - value <= 0.5 % |upper|`` (``value <= V* <= upper``).
"""

from __future__ import annotations

import time

import numpy as np
import pytest

import mdpkit
from mdpkit.errors import MDPKitError
from mdpkit.pomdp import (
    blind_lower_bound,
    evaluate_pomdp_policy,
    fib_upper_bound,
    point_backup,
    qmdp_upper_bound,
    solve_pomdp,
    solve_pomdp_exact,
)

REFERENCE = {
    "tiger.95.POMDP": 19.371370,
    "tiger.aaai.POMDP": 1.9334390,
    "1d.POMDP": 1.2603448,
    "parr95.95.POMDP": 7.2010399,
    "paint.95.POMDP": 3.2935971,
    "stand-tiger.95.POMDP": 50.377242,
    "cheese.95.POMDP": 3.4862065,
    "mini-hall2.POMDP": 2.7142810,
    "shuttle.95.POMDP": 32.889723,
}
#: Relative precision of the reference values above.
REF_RTOL = 1e-6


@pytest.mark.parametrize("name", list(REFERENCE))
def test_within_half_a_percent_of_the_optimum_in_under_a_minute(name, data):
    pomdp = data(name)
    start = time.perf_counter()
    sol = solve_pomdp(pomdp)
    assert time.perf_counter() - start < 60
    ref = REFERENCE[name]
    slack = REF_RTOL * abs(ref)
    assert sol.value <= ref + slack  # a lower bound ...
    assert sol.upper >= ref - slack  # ... and an upper bound
    assert ref - sol.value <= 0.005 * abs(ref)
    assert sol.converged and sol.gap <= 0.005 * abs(sol.upper)
    assert sol.upper <= sol.fib <= sol.qmdp + 1e-9
    assert float((blind_lower_bound(pomdp) @ pomdp.start).max()) <= sol.value
    assert sol.alphas.shape == (sol.actions.shape[0], pomdp.n_states)
    np.testing.assert_allclose(sol.policy.values(pomdp.start), sol.value)


@pytest.mark.parametrize(
    ("name", "horizon"), [("1d.POMDP", 60), ("parr95.95.POMDP", 200), ("tiger.aaai.POMDP", 30)]
)
def test_the_solver_lies_inside_a_live_exact_bracket(name, horizon, data):
    pomdp = data(name)
    sol = solve_pomdp(pomdp)
    low = solve_pomdp_exact(pomdp, horizon=horizon, initial="lower")
    up = solve_pomdp_exact(pomdp, horizon=horizon, initial="upper")
    top = up.value + up.prune_error
    assert low.value <= sol.upper and sol.value <= top
    assert sol.value >= (1 - 0.005) * top


def test_the_bounds_are_ordered(data, tiger):
    for model in (tiger, data("cheese.95.POMDP"), data("shuttle.95.POMDP")):
        qmdp, fib = qmdp_upper_bound(model), fib_upper_bound(model)
        assert np.all(fib <= qmdp + 1e-12)
        assert np.all(blind_lower_bound(model) <= fib.max(axis=0) + 1e-9)
    # tiger at the uniform belief: QMDP 189; FIB solves U = 8.5 + 0.9025 U, i.e. 87.18
    assert (qmdp_upper_bound(tiger) @ tiger.start).max() == pytest.approx(189.0, abs=1e-6)
    assert (fib_upper_bound(tiger) @ tiger.start).max() == pytest.approx(8.5 / 0.0975, abs=1e-6)
    # blind: listening forever, -1 / 0.05
    assert (blind_lower_bound(tiger) @ tiger.start).max() == pytest.approx(-20.0)


def test_the_alpha_vector_policy_earns_its_lower_bound(tiger):
    sol = solve_pomdp(tiger)
    ev = evaluate_pomdp_policy(tiger, sol.policy, n_episodes=3000, horizon=300, rng=1)
    se = ev.std / np.sqrt(3000)
    assert sol.value - 4 * se <= ev.mean <= sol.upper + 4 * se


def test_the_lab_pomdp_closes_its_gap_with_trials(lab_pomdp):
    sol = solve_pomdp(lab_pomdp)
    assert sol.converged and sol.trials > 0 and sol.seconds < 60
    # the value of full observation (QMDP at the start belief) is an upper bound
    v_full = float(lab_pomdp.start @ mdpkit.value_iteration(lab_pomdp.mdp).V)
    assert sol.value <= sol.upper <= v_full + 1e-6
    ev = evaluate_pomdp_policy(lab_pomdp, sol.policy, n_episodes=300, horizon=50, rng=0)
    assert ev.mean < ev.mdp.mean and ev.success_rate > 0.9
    assert "gap" in sol.summary()


def test_same_seed_same_solution(data):
    cheese = data("cheese.95.POMDP")
    a, b = solve_pomdp(cheese, rng=3), solve_pomdp(cheese, rng=np.random.default_rng(3))
    np.testing.assert_array_equal(a.alphas, b.alphas)
    np.testing.assert_array_equal(a.beliefs, b.beliefs)


def test_a_short_budget_still_returns_valid_bounds(data):
    hallway = data("hallway.POMDP")
    sol = solve_pomdp(hallway, max_seconds=0.5, n_beliefs=60)
    assert not sol.converged and sol.value <= sol.upper <= sol.fib


def test_point_backups_never_lose_value(tiger):
    rng = np.random.default_rng(0)
    alphas = blind_lower_bound(tiger)
    B = rng.dirichlet(np.ones(2), size=30)
    vecs, acts = point_backup(tiger, alphas, B)
    assert np.all(np.einsum("ns,ns->n", vecs, B) >= (B @ alphas.T).max(axis=1) - 1e-12)
    assert acts.shape == (30,) and set(acts.tolist()) <= {0, 1, 2}


def test_undiscounted_models_are_refused(data):
    with pytest.raises(MDPKitError, match="gamma = 1 is not supported by solve_pomdp"):
        solve_pomdp(data("concert.POMDP"))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"rtol": -1.0}, "rtol must be a finite number >= 0, got -1.0"),
        ({"atol": np.inf}, "atol must be a finite number >= 0"),
        ({"n_beliefs": 0}, "n_beliefs must be an integer >= 1, got 0"),
        ({"max_iter": 1.5}, "max_iter must be an integer >= 1, got 1.5"),
        ({"max_seconds": 0}, "max_seconds must be > 0, got 0"),
        ({"tol": 0.0}, "tol must be a finite number > 0, got 0.0"),
        ({"rng": "seed"}, "rng must be a numpy.random.Generator or an int seed"),
    ],
)
def test_bad_options(tiger, kwargs, message):
    with pytest.raises(MDPKitError, match=message):
        solve_pomdp(tiger, **kwargs)


def test_point_backup_checks_its_arrays(tiger):
    with pytest.raises(MDPKitError, match=r"alphas must have shape \(K, 2\)"):
        point_backup(tiger, np.zeros((2, 3)), np.ones((1, 2)) / 2)
    with pytest.raises(MDPKitError, match=r"beliefs must have shape \(N, 2\)"):
        point_backup(tiger, np.zeros((2, 2)), np.ones(2) / 2)
