"""The bound-guided solver: soundness, exactness on the small files, budgets, its rule.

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
                                backup; lower 20: 24.12 only); the former dense solver
                                certified [50.3772224, 50.3772626]
shuttle.95         32.889723    exact VI is out of reach (over 200 vectors per backup;
                                lower 50: 30.50 only); the former dense solver certified
                                [32.8897217, 32.8897247]
=================  ===========  ==========================================================
"""

from __future__ import annotations

import time
import warnings

import numpy as np
import pytest

import mdpkit
from mdpkit._result import Progress
from mdpkit.errors import ConvergenceWarning, MDPKitError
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
def test_exact_to_1e8_on_every_small_file_and_sound(name, data):
    pomdp = data(name)
    sol = solve_pomdp(pomdp, rtol=1e-9, atol=1e-12, max_seconds=60)
    ref = REFERENCE[name]
    slack = REF_RTOL * abs(ref)
    assert sol.value <= ref + slack  # a lower bound ...
    assert sol.upper >= ref - slack  # ... and an upper bound
    assert sol.converged and sol.gap <= 1e-8 * abs(sol.upper)
    assert sol.upper <= sol.fib + 1e-12 and sol.upper <= sol.qmdp + 1e-12
    assert float((blind_lower_bound(pomdp) @ pomdp.start).max()) <= sol.value
    assert sol.alphas.shape == (sol.actions.shape[0], pomdp.n_states)
    np.testing.assert_allclose(sol.rule.values(pomdp.start), sol.value)


@pytest.mark.parametrize(
    ("name", "horizon"), [("1d.POMDP", 60), ("parr95.95.POMDP", 200), ("tiger.aaai.POMDP", 30)]
)
def test_the_solver_lies_inside_a_live_exact_bracket(name, horizon, data):
    pomdp = data(name)
    sol = solve_pomdp(pomdp, rtol=1e-6)
    low = solve_pomdp_exact(pomdp, horizon=horizon, initial="lower")
    up = solve_pomdp_exact(pomdp, horizon=horizon, initial="upper")
    top = up.value + up.prune_error
    assert low.value <= sol.upper and sol.value <= top
    assert sol.value >= low.value - 1e-6 * abs(low.value)


def test_the_bracket_is_sound_on_random_models(make_random):
    # H exact backups from the blind (FIB) start bound V* from below (above) for any H
    rng = np.random.default_rng(5)
    for _ in range(4):
        p = make_random(rng, 4, 2, 2)
        sol = solve_pomdp(p, rtol=1e-7, max_seconds=30)
        low = solve_pomdp_exact(p, horizon=8, initial="lower")
        up = solve_pomdp_exact(p, horizon=8, initial="upper")
        assert low.value <= sol.upper + 1e-9
        assert sol.value <= up.value + up.prune_error + 1e-9
        assert sol.value <= sol.upper and sol.converged


@pytest.mark.parametrize("name", ["hallway.POMDP", "network.POMDP", "4x3.95.POMDP"])
def test_lower_below_upper_on_a_budget(name, data):
    pomdp = data(name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        sol = solve_pomdp(pomdp, max_backups=400)
    assert sol.value <= sol.upper <= min(sol.fib, sol.qmdp) + 1e-12
    ev = evaluate_pomdp_policy(pomdp, sol.rule, n_episodes=400, horizon=150, rng=2)
    assert ev.mean >= sol.value - 3 * ev.std / np.sqrt(400) - 0.95**150 * 50


def test_the_bounds_are_ordered(data, tiger):
    for model in (tiger, data("cheese.95.POMDP"), data("shuttle.95.POMDP")):
        qmdp, fib = qmdp_upper_bound(model), fib_upper_bound(model)
        assert np.all(fib <= qmdp + 1e-12)
        assert np.all(blind_lower_bound(model) <= fib + 1e-9)
    # tiger at the uniform belief: QMDP 189; FIB solves U = 8.5 + 0.9025 U, i.e. 87.18
    assert (qmdp_upper_bound(tiger) @ tiger.start).max() == pytest.approx(189.0, abs=1e-6)
    assert (fib_upper_bound(tiger) @ tiger.start).max() == pytest.approx(8.5 / 0.0975, abs=1e-6)
    # blind: listening forever, -1 / 0.05
    assert (blind_lower_bound(tiger) @ tiger.start).max() == pytest.approx(-20.0)


def test_fib_warns_when_it_stops_at_max_iter(tiger):
    with pytest.warns(ConvergenceWarning, match="fib_upper_bound: stopped at max_iter=2"):
        Q = fib_upper_bound(tiger, max_iter=2)
    assert np.all(Q >= fib_upper_bound(tiger) - 1e-12)


def test_the_alpha_vector_rule_earns_its_lower_bound(tiger):
    sol = solve_pomdp(tiger)
    ev = evaluate_pomdp_policy(tiger, sol.rule, n_episodes=3000, horizon=300, rng=1)
    se = ev.std / np.sqrt(3000)
    assert sol.value - 4 * se <= ev.mean <= sol.upper + 4 * se


def test_the_lab_pomdp_converges(lab_pomdp):
    sol = solve_pomdp(lab_pomdp)
    assert sol.converged and sol.iterations > 0 and sol.backups > 0
    v_full = float(lab_pomdp.start @ mdpkit.value_iteration(lab_pomdp.mdp).V)
    assert sol.value <= sol.upper <= v_full + 1e-6
    assert "gap" in sol.summary() and sol.message.startswith("reached the target gap")


def test_the_result_follows_the_protocol(tiger):
    sol = solve_pomdp(tiger)
    for f in ("method", "converged", "message", "iterations", "seconds"):
        assert hasattr(sol, f)
    assert isinstance(sol, mdpkit.POMDPSolution) and not hasattr(mdpkit, "PomdpSolution")
    with pytest.raises(ValueError):
        sol.alphas[0, 0] = 1.0
    assert sol.policy is sol.rule and sol.policy(tiger.start) in (0, 1, 2)


def test_the_deadline_is_honoured_on_hallway(data):
    hallway = data("hallway.POMDP")
    with warnings.catch_warnings():  # compile the kernels first: a fresh clone has no cache
        warnings.simplefilter("ignore")
        solve_pomdp(hallway, max_backups=20)
    start = time.perf_counter()
    with pytest.warns(ConvergenceWarning, match="stopped at max_seconds"):
        sol = solve_pomdp(hallway, max_seconds=5, rtol=0)
    wall = time.perf_counter() - start
    assert wall <= 1.1 * 5 + 1
    assert not sol.converged and sol.value <= sol.upper


def test_a_short_budget_warns_and_still_returns_valid_bounds(data):
    hallway = data("hallway.POMDP")
    with pytest.warns(ConvergenceWarning, match="solve_pomdp"):
        sol = solve_pomdp(hallway, max_seconds=0.5)
    assert not sol.converged and sol.value <= sol.upper <= sol.fib


def test_a_deterministic_budget_gives_identical_results(data):
    hallway = data("hallway.POMDP")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        a = solve_pomdp(hallway, max_backups=150, rng=3)
        b = solve_pomdp(hallway, max_backups=150, rng=np.random.default_rng(3))
    assert a.backups == b.backups == 150
    np.testing.assert_array_equal(a.alphas, b.alphas)
    np.testing.assert_array_equal(a.actions, b.actions)
    np.testing.assert_array_equal(a.beliefs.toarray(), b.beliefs.toarray())
    assert (a.value, a.upper) == (b.value, b.upper)


def test_more_backups_never_loosen_the_bracket(data):
    cheese = data("cheese.95.POMDP")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        few = solve_pomdp(cheese, max_backups=20, rtol=0, atol=0)
        more = solve_pomdp(cheese, max_backups=200, rtol=0, atol=0)
    assert more.value >= few.value and more.upper <= few.upper


def test_the_callback_gets_the_gap_and_can_stop(data):
    seen: list[Progress] = []

    def cb(info: Progress) -> bool:
        seen.append(info)
        return info.iteration >= 3

    with pytest.warns(ConvergenceWarning, match="stopped by the callback"):
        sol = solve_pomdp(data("hallway.POMDP"), callback=cb)
    assert [i.iteration for i in seen] == [1, 2, 3] and sol.iterations == 3
    assert seen[-1].error_bound == pytest.approx(sol.gap) and seen[-1].method == sol.method


def test_tag_policy_earns_its_lower_bound():
    tag = mdpkit.worlds.tag()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        sol = solve_pomdp(tag, max_backups=600)
    assert sol.value <= sol.upper
    assert sol.value > float((blind_lower_bound(tag) @ tag.start).max())
    n = 1000
    ev = evaluate_pomdp_policy(tag, sol.rule, n_episodes=n, horizon=200, rng=4)
    assert ev.mean >= sol.value - 3 * ev.std / np.sqrt(n) - 0.95**200 * 200


def test_rocksample_policy_earns_its_lower_bound():
    rs = mdpkit.worlds.rocksample(4, 4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        sol = solve_pomdp(rs, rtol=1e-2, max_seconds=60)
    assert sol.value <= sol.upper and sol.relative_gap <= 0.05
    n = 1000
    ev = evaluate_pomdp_policy(rs, sol.rule, n_episodes=n, horizon=200, rng=5)
    assert ev.mean >= sol.value - 3 * ev.std / np.sqrt(n) - 0.95**200 * 200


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
        ({"rtol": "x"}, "rtol must be a real number, got 'x'"),
        ({"rtol": -1.0}, "rtol must be a finite number >= 0, got -1.0"),
        ({"atol": np.inf}, "atol must be a finite number >= 0"),
        ({"max_seconds": 0}, "max_seconds must be a finite number > 0, got 0"),
        ({"max_backups": 1.5}, "max_backups must be an integer >= 0, got 1.5"),
        ({"callback": 3}, "callback must be callable"),
        ({"rng": "seed"}, "rng must be a numpy.random.Generator or an int seed"),
    ],
)
def test_bad_options(tiger, kwargs, message):
    with pytest.raises(MDPKitError, match=message):
        solve_pomdp(tiger, **kwargs)


def test_a_model_of_the_wrong_type_is_refused():
    with pytest.raises(MDPKitError, match="pomdp must be an mdpkit.POMDP, got dict"):
        solve_pomdp({})


def test_point_backup_checks_its_arrays(tiger):
    with pytest.raises(MDPKitError, match=r"alphas must have shape \(K, 2\)"):
        point_backup(tiger, np.zeros((2, 3)), np.ones((1, 2)) / 2)
    with pytest.raises(MDPKitError, match=r"beliefs must have shape \(N, 2\)"):
        point_backup(tiger, np.zeros((2, 2)), np.ones(2) / 2)
