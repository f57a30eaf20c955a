"""``mdpkit.testing.check_solver`` over every planning method, learner and POMDP solver."""

from __future__ import annotations

import dataclasses

import pytest

import mdpkit
from mdpkit import worlds
from mdpkit.planning import METHODS
from mdpkit.testing import check_solver

MDP_ = worlds.lab("stochastic")


@pytest.fixture(scope="module")
def exact():
    return mdpkit.policy_iteration(MDP_, tol=1e-12)


@pytest.mark.parametrize("key", sorted(METHODS))
def test_every_planning_method(key, exact):
    res = check_solver(METHODS[key].load(), MDP_, V_star=exact.V)
    assert res.method == METHODS[key].function_name and res.converged


def test_the_average_reward_and_distributed_planners(exact):
    from mdpkit import distributed

    assert check_solver(mdpkit.relative_value_iteration, MDP_).converged
    for fn in (distributed.value_iteration, distributed.modified_policy_iteration):
        res = check_solver(fn, distributed.from_mdp(MDP_))
        assert res.converged and res.method == fn.__name__


@pytest.mark.parametrize(
    ("fn", "options"),
    [
        (mdpkit.td0, {"n_steps": 150_000}),
        (mdpkit.td_lambda, {"n_steps": 150_000, "lam": 0.5}),
    ],
)
def test_the_policy_evaluation_learners(fn, options, exact):
    res = check_solver(fn, MDP_, exact.policy, rng=0, **options)
    assert res.method == fn.__name__


@pytest.mark.parametrize("fn", [mdpkit.q_learning, mdpkit.rtdp])
def test_the_control_learners(fn):
    assert check_solver(fn, MDP_, n_steps=150_000, rng=0).method == fn.__name__


def test_maximum_entropy_irl(exact):
    from mdpkit.irl import maxent_irl_result

    demos = mdpkit.sample_demonstrations(MDP_, 64, 10.0, 0)
    assert check_solver(maxent_irl_result, MDP_, demos, 10.0, max_iter=30).method == "maxent_irl"


def test_the_pomdp_solvers():
    pomdp = worlds.lab_pomdp()
    hsvi = check_solver(mdpkit.solve_pomdp, pomdp, max_seconds=5.0, max_backups=400, rng=0)
    assert hsvi.method == "hsvi"
    assert check_solver(mdpkit.pomdp.solve_pomdp_exact, pomdp, horizon=2).method == "exact"


def _renamed_progress(mdp, *, callback=None, **options):
    """Value iteration whose progress records carry another method name."""

    def relay(info):
        return callback(dataclasses.replace(info, method="other")) if callback else None

    return mdpkit.value_iteration(mdp, callback=relay, **options)


def _ignores_stop(mdp, *, callback=None):
    """Value iteration that reports progress but never stops for the callback."""
    return mdpkit.value_iteration(mdp, callback=lambda info: callback(info) and False)


@pytest.mark.parametrize(
    ("fn", "message"),
    [
        (_renamed_progress, "Progress.method 'other' != 'value_iteration'"),
        (_ignores_stop, "a callback returning True left converged=True"),
    ],
)
def test_a_broken_solver_is_caught(fn, message):
    with pytest.raises(AssertionError, match=message):
        check_solver(fn, MDP_)
