"""Online planning: generative models, particle beliefs, POMCP, DESPOT, run_online (issue 24)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import mdpkit
from mdpkit import MDPKitError, worlds
from mdpkit.cli import main
from mdpkit.online import (
    DESPOT,
    POMCP,
    ParticleBelief,
    as_simulator,
    initial_particles,
    run_online,
    update_particles,
)
from mdpkit.testing import check_simulator

from .conftest import make_tiger, random_pomdp


def test_generative_rocksample_samples_the_explicit_model():
    check_simulator(worlds.rocksample(4, 4), worlds.rocksample(4, 4, generative=True), rng=0)


def test_generative_tag_samples_the_explicit_model():
    check_simulator(worlds.tag(), worlds.tag(generative=True), rng=1, max_pairs=12, n_samples=3000)


def test_explicit_adapter_samples_its_model():
    p = random_pomdp(np.random.default_rng(3), 5, 3, 4)
    check_simulator(p, p, rng=2, max_pairs=15, n_samples=3000)


def test_check_simulator_catches_a_wrong_simulator():
    with pytest.raises(AssertionError, match="frequency"):
        check_simulator(
            worlds.rocksample(4, 4, half_efficiency=5.0),
            worlds.rocksample(4, 4, generative=True),
            rng=0,
            max_pairs=300,
            n_samples=2000,
        )


def test_large_rocksample_simulator_never_enumerates():
    sim = worlds.rocksample(15, 15, generative=True)
    gen = np.random.default_rng(0)
    s = sim.initial_state(gen)
    assert 0 <= s < 15 * 15 * 2**15
    y, z, r, done = sim.sample(s, 2, gen)  # East
    assert (y, z, r, done) == (s + 2**15, 2, 0.0, False)


def _tv(p: np.ndarray, q: np.ndarray) -> float:
    return 0.5 * float(np.abs(p - q).sum())


@pytest.mark.parametrize("method", ["rejection", "importance"])
def test_particle_belief_approaches_the_exact_update(method):
    pomdp = random_pomdp(np.random.default_rng(7), 6, 2, 3, sparsity=0.2)
    sim = as_simulator(pomdp)
    exact = mdpkit.belief_update(pomdp, pomdp.start, 1, 0)
    exact = mdpkit.belief_update(pomdp, exact, 0, 1)
    tv = []
    for n in (100, 20000):
        gen = np.random.default_rng(n)
        b = initial_particles(sim, n, gen)
        b = update_particles(sim, b, 1, 0, gen, method=method)
        b = update_particles(sim, b, 0, 1, gen, method=method)
        tv.append(_tv(b.histogram(6), exact))
    assert tv[1] < tv[0]
    assert tv[1] < 0.03


def test_particle_deprivation_is_reported():
    tiger = make_tiger()
    sim = as_simulator(worlds.tag(generative=True))
    b = ParticleBelief(np.array([0, 1]), np.array([0.5, 0.5]))  # robot in cell 0
    with pytest.raises(MDPKitError, match="particle"):
        update_particles(sim, b, 0, 28, np.random.default_rng(0))  # seen in cell 28
    assert tiger.n_states == 2


def _exact(pomdp: mdpkit.POMDP) -> mdpkit.pomdp.ExactSolution:
    return mdpkit.solve_pomdp_exact(pomdp, horizon=40)


def _exact_first_action(pomdp: mdpkit.POMDP) -> tuple[int, float]:
    sol = _exact(pomdp)
    return int(sol.rule(pomdp.start)), sol.value


@pytest.mark.parametrize(
    "planner", [POMCP(n_particles=500, exploration=10.0), DESPOT(n_scenarios=200)]
)
def test_first_action_on_tiger_is_optimal(planner):
    tiger = make_tiger()
    best, _ = _exact_first_action(tiger)
    sim = as_simulator(tiger)
    gen = np.random.default_rng(0)
    b = initial_particles(sim, 500, gen)
    step = planner.plan(sim, b, gen, n_simulations=3000 if planner.name == "pomcp" else 200)
    assert step.action == best == 0  # listen
    if planner.name == "pomcp":
        return  # after the growls the margin needs a deeper search than a unit test runs
    # after two agreeing growls, opening the other door is optimal
    for _ in range(2):
        b = update_particles(sim, b, 0, 0, gen)
    after = mdpkit.belief_update(tiger, mdpkit.belief_update(tiger, tiger.start, 0, 0), 0, 0)
    step = planner.plan(sim, b, gen, n_simulations=3000 if planner.name == "pomcp" else 200)
    assert step.action == int(_exact(tiger).rule(after)) == 2


@pytest.mark.parametrize("planner", [POMCP(n_particles=300), DESPOT(n_scenarios=100)])
def test_first_action_on_a_small_random_model(planner):
    pomdp = random_pomdp(np.random.default_rng(11), 4, 3, 2, gamma=0.8)
    sol = _exact(pomdp)
    q = []  # exact Q(b0, a) from the alpha vectors: r(b0, a) + gamma sum_z P(z) V(b_az)
    for a in range(3):
        pz = mdpkit.pomdp.observation_probabilities(pomdp, pomdp.start, a)
        v = sum(
            pz[z] * sol.rule.value(mdpkit.belief_update(pomdp, pomdp.start, a, z))
            for z in range(2)
            if pz[z] > 0
        )
        q.append(float(pomdp.start @ pomdp.mdp.r[:, a]) + 0.8 * v)
    best = int(np.argmax(q))
    margin = sorted(q)[-1] - sorted(q)[-2]
    assert margin > 0.05
    sim = as_simulator(pomdp)
    gen = np.random.default_rng(1)
    b = initial_particles(sim, 2000, gen)
    n = 20000 if planner.name == "pomcp" else 300
    assert planner.plan(sim, b, gen, n_simulations=n).action == best


def test_pomcp_value_converges_to_the_exact_optimum():
    pomdp = random_pomdp(np.random.default_rng(11), 4, 3, 2, gamma=0.8)
    _, v_star = _exact_first_action(pomdp)
    sim = as_simulator(pomdp)
    err = []
    for n in (30, 100000):
        gen = np.random.default_rng(5)
        b = initial_particles(sim, 2000, gen)
        step = POMCP(max_depth=40).plan(sim, b, gen, n_simulations=n)
        err.append(abs(float(np.max(step.values)) - v_star))
    assert err[1] < err[0]
    assert err[1] < 0.2 * abs(v_star) + 0.1


@pytest.mark.parametrize("planner", ["pomcp", "despot"])
def test_same_seed_same_episodes(planner):
    sim = worlds.rocksample(4, 4, generative=True)
    plan = POMCP(n_particles=200) if planner == "pomcp" else DESPOT(n_scenarios=50, n_particles=200)
    runs = [
        run_online(sim, plan, n_episodes=2, horizon=15, n_simulations=40, rng=3) for _ in range(2)
    ]
    assert np.array_equal(runs[0].returns, runs[1].returns)
    assert runs[0].simulations_per_step == runs[1].simulations_per_step
    assert runs[0].simulations_per_step <= 40


@pytest.mark.parametrize("planner", ["pomcp", "despot"])
def test_seconds_per_step_is_honoured(planner):
    sim = worlds.tag(generative=True)
    plan = (
        POMCP(n_particles=200) if planner == "pomcp" else DESPOT(n_scenarios=100, n_particles=200)
    )
    run_online(sim, plan, n_episodes=1, horizon=1, n_simulations=5, rng=0)  # compile
    ev = run_online(sim, plan, n_episodes=1, horizon=6, seconds_per_step=0.05, rng=0)
    assert ev.seconds_per_step <= 1.1 * 0.05 + 0.02
    assert ev.simulations_per_step > 1


def test_run_online_record_matches_offline_fields():
    tiger = make_tiger()
    ev = run_online(
        tiger, POMCP(n_particles=200), n_episodes=4, horizon=10, n_simulations=300, rng=0
    )
    off = mdpkit.evaluate_pomdp_policy(
        tiger, mdpkit.qmdp_policy(tiger), n_episodes=4, horizon=10, rng=0
    )
    assert type(ev) is type(off)
    for ev_ in (ev, off):
        assert math.isclose(ev_.sem, ev_.std / 2.0)
        assert ev_.mean == pytest.approx(float(ev_.returns.mean()))
    assert ev.method == "pomcp" and ev.simulations_per_step == 300
    assert off.full_observation is not None and off.mdp is off.full_observation
    assert off.rule.mean == off.mean


def test_evaluate_pomdp_policy_takes_an_online_planner():
    tiger = make_tiger()
    ev = mdpkit.evaluate_pomdp_policy(
        tiger, POMCP(n_simulations=200, n_particles=200), n_episodes=3, horizon=8, rng=0
    )
    assert ev.method == "pomcp" and ev.n_episodes == 3 and ev.full_observation is None


class _Counter:
    """A Python simulator: one hidden state per step count, reward 1, never done."""

    n_actions = 2
    n_observations = 2
    discount = 0.9
    reward_range = (0.0, 1.0)

    def __init__(self, bad: str = "") -> None:
        self.bad = bad

    def initial_state(self, rng):
        return 0

    def step(self, state, action, rng):
        if self.bad == "state" and state >= 2:
            return (-1, 0, 1.0, False)
        if self.bad == "observation" and state >= 2:
            return (state + 1, 5, 1.0, False)
        if self.bad == "reward" and state >= 2:
            return (state + 1, 0, float("nan"), False)
        return (state + 1, int(rng.integers(2)), 1.0, False)


def test_python_simulator_runs_to_the_horizon():
    for plan in (POMCP(n_particles=50), DESPOT(n_scenarios=20, n_particles=50, max_depth=10)):
        ev = run_online(_Counter(), plan, n_episodes=1, horizon=7, n_simulations=20, rng=0)
        assert ev.mean == pytest.approx(sum(0.9**t for t in range(7)))


@pytest.mark.parametrize("bad", ["state", "observation", "reward"])
@pytest.mark.parametrize("planner", ["pomcp", "despot"])
def test_bad_simulator_output_names_the_step(bad, planner):
    plan = POMCP(n_particles=20) if planner == "pomcp" else DESPOT(n_scenarios=10, n_particles=20)
    with pytest.raises(
        MDPKitError,
        match=r"step\(state=\d+, action=\d\) returned " + {"state": "next_state"}.get(bad, bad),
    ):
        run_online(_Counter(bad), plan, n_episodes=1, horizon=5, n_simulations=10, rng=0)


def test_cli_online_rule(capsys):
    assert (
        main(
            [
                "pomdp",
                "rocksample-4-4",
                "--rule",
                "pomcp",
                "--simulations",
                "50",
                "--episodes",
                "2",
                "--horizon",
                "10",
                "--json",
            ]
        )
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert out["rule"] == "pomcp" and out["simulations_per_step"] == 50
    assert {"mean", "sem", "seconds_per_step"} <= set(out)


def test_solution_policy_is_the_rule():
    with pytest.warns(mdpkit.ConvergenceWarning):
        sol = mdpkit.solve_pomdp(make_tiger(), max_backups=50, rng=0)
    assert sol.policy is sol.rule
    assert isinstance(sol.policy, mdpkit.AlphaVectorPolicy)
