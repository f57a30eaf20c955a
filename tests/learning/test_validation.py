"""Every learner refuses bad input with a ValidationError naming the field (and index)."""

from __future__ import annotations

import numpy as np
import pytest

from mdpkit import MDP, EpsilonGreedy, ValidationError, q_learning, rtdp, td0, td_lambda, worlds
from mdpkit.learning import StepSize, constant, harmonic, polynomial, rescaled_linear

M = worlds.lab("deterministic")
POL = np.zeros(16, dtype=int)
LEARNERS = {
    "td0": lambda **kw: td0(M, POL, **kw),
    "td_lambda": lambda **kw: td_lambda(M, POL, lam=0.5, **kw),
    "q_learning": lambda **kw: q_learning(M, **kw),
    "rtdp": lambda **kw: rtdp(M, **kw),
}


@pytest.fixture(params=sorted(LEARNERS))
def learn(request):
    return LEARNERS[request.param]


@pytest.mark.parametrize(
    "n, msg",
    [
        (0, "n_steps must be an integer >= 1, got 0"),
        (-5, "n_steps must be an integer >= 1, got -5"),
        (1.5, "n_steps must be an integer >= 1, got 1.5"),
        (True, "n_steps must be an integer >= 1, got True"),
    ],
)
def test_n_steps(learn, n, msg):
    with pytest.raises(ValidationError, match=msg):
        learn(n_steps=n, rng=0)


@pytest.mark.parametrize(
    "rng, msg",
    [
        (None, "rng must be a numpy.random.Generator or an int seed, got NoneType"),
        (-1, "rng seed must be >= 0"),
        ("seed", "got str"),
    ],
)
def test_rng(learn, rng, msg):
    with pytest.raises(ValidationError, match=msg):
        learn(n_steps=10, rng=rng)


@pytest.mark.parametrize(
    "kw, msg",
    [
        ({"episode_length": 0}, "episode_length must be an integer >= 1, got 0"),
        ({"start": np.ones(16)}, "start sums to 16, expected 1"),
        (
            {"start": -np.eye(16)[0] + 2 * np.eye(16)[1]},
            r"start\[0\] is -1, expected a probability >= 0",
        ),
        ({"start": np.ones(3) / 3}, r"start must have shape \(16,\), got \(3,\)"),
        ({"checkpoints": 0}, r"checkpoints must be an integer in 1..10, got 0"),
        ({"checkpoints": 10**9}, r"checkpoints must be an integer in 1..10, got 1000000000"),
        ({"checkpoints": 11}, r"checkpoints must be an integer in 1..10, got 11"),
        ({"checkpoints": [5, 3]}, r"checkpoints\[1\] is 3, expected strictly increasing"),
        ({"checkpoints": [5, 11]}, r"checkpoints\[1\] is 11, expected 1..n_steps=10"),
        ({"checkpoints": [2.5]}, "checkpoints must be a count or a 1-D array of sample counts"),
        ({"start": np.r_[np.nan, np.ones(15) / 15]}, r"start\[0\] is nan, expected a finite"),
        ({"start": "uniform"}, "start must be a real numeric array"),
        ({"reference": np.zeros(3)}, "reference must have shape"),
        ({"reference": np.full(16, np.inf)}, r"reference\[0\] is inf, expected a finite number"),
        ({"callback": 3}, "callback must be callable"),
    ],
)
def test_common_options(learn, kw, msg):
    with pytest.raises(ValidationError, match=msg):
        learn(n_steps=10, rng=0, **kw)


@pytest.mark.parametrize("name", sorted(LEARNERS))
def test_undiscounted_model_is_refused(name):
    m = M.with_gamma(1.0)
    call = {
        "td0": lambda: td0(m, POL, n_steps=10, rng=0),
        "td_lambda": lambda: td_lambda(m, POL, lam=0.5, n_steps=10, rng=0),
        "q_learning": lambda: q_learning(m, n_steps=10, rng=0),
        "rtdp": lambda: rtdp(m, n_steps=10, rng=0),
    }[name]
    with pytest.raises(ValidationError, match=f"gamma = 1 is not supported by {name}"):
        call()


def test_not_a_model():
    with pytest.raises(ValidationError, match="mdp must be an mdpkit.MDP, got dict"):
        q_learning({}, n_steps=10, rng=0)


@pytest.mark.parametrize(
    "lam, msg",
    [
        (1.5, "lam must be a finite number >= 0 and <= 1, got 1.5"),
        (-0.1, "lam must be a finite number >= 0 and <= 1, got -0.1"),
        (float("nan"), "lam must be a finite number >= 0 and <= 1, got nan"),
        ("0.5", "lam must be a real number, got '0.5'"),
        (0.5j, r"lam must be a real number, got 0.5j"),
    ],
)
def test_lambda(lam, msg):
    with pytest.raises(ValidationError, match=msg):
        td_lambda(M, POL, lam=lam, n_steps=10, rng=0)


def test_trace_tol():
    with pytest.raises(
        ValidationError, match="trace_tol must be a finite number >= 0 and <= 1, got -1.0"
    ):
        td_lambda(M, POL, lam=0.5, n_steps=10, rng=0, trace_tol=-1.0)


@pytest.mark.parametrize(
    "policy, msg",
    [
        (np.zeros(15, dtype=int), r"policy must have shape \(S,\) = \(16,\)"),
        (np.full(16, 5), r"policy\[0\] is 5, expected an action in 0..4"),
        (np.full((16, 5), 0.3), r"policy\[0, :\] sums to 1.5"),
    ],
)
def test_td_policy(policy, msg):
    with pytest.raises(ValidationError, match=msg):
        td0(M, policy, n_steps=10, rng=0)


@pytest.mark.parametrize("f", [q_learning, rtdp])
@pytest.mark.parametrize(
    "behavior, msg",
    [
        ("greedy", "behavior is 'greedy', expected 'uniform', an EpsilonGreedy or a policy array"),
        (0.1, "behavior is 0.1, expected"),
        (np.full((16, 5), 0.5), r"behavior\[0, :\] sums to 2.5"),
    ],
)
def test_behaviour(f, behavior, msg):
    with pytest.raises(ValidationError, match=msg):
        f(M, n_steps=10, rng=0, behavior=behavior)


@pytest.mark.parametrize("eps", [-0.1, 1.5, float("inf")])
def test_epsilon(eps):
    with pytest.raises(ValidationError, match="epsilon must be a finite number >= 0 and <= 1, got"):
        EpsilonGreedy(eps)


def test_initial_estimates():
    with pytest.raises(ValidationError, match=r"V0 must have shape \(16,\), got \(3,\)"):
        td0(M, POL, n_steps=10, rng=0, V0=np.zeros(3))
    with pytest.raises(ValidationError, match=r"Q0 must have shape \(16, 5\)"):
        q_learning(M, n_steps=10, rng=0, Q0=np.zeros(16))
    with pytest.raises(ValidationError, match=r"Q0\[2, 1\] is nan, expected a finite number"):
        Q0 = np.zeros((16, 5))
        Q0[2, 1] = np.nan
        rtdp(M, n_steps=10, rng=0, Q0=Q0)


def test_step_size_counter_must_suit_the_learner():
    with pytest.raises(
        ValidationError, match="step_size.by must be one of global, state; got 'pair'"
    ):
        td0(M, POL, n_steps=10, rng=0, step_size=harmonic(by="pair"))
    with pytest.raises(ValidationError, match="step_size must be a StepSize"):
        q_learning(M, n_steps=10, rng=0, step_size=0.1)


@pytest.mark.parametrize(
    "make, msg",
    [
        (lambda: constant(0.0), "step size scale must be a finite number > 0 and <= 1, got 0.0"),
        (lambda: constant(1.5), "step size scale must be a finite number > 0 and <= 1, got 1.5"),
        (lambda: polynomial(1.2), "step size omega must be a finite number >= 0 and <= 1, got 1.2"),
        (
            lambda: polynomial(0.7, offset=-1),
            "step size offset must be a finite number >= 0, got -1",
        ),
        (
            lambda: polynomial(0.7, by="episode"),
            "step size by must be one of global, state, pair; got 'episode'",
        ),
        (lambda: StepSize(scale="big"), "step size scale must be a real number, got 'big'"),
        (
            lambda: StepSize(omega=float("nan")),
            "step size omega must be a finite number >= 0 and <= 1, got nan",
        ),
        (lambda: rescaled_linear(1.0), "gamma must be a finite number >= 0 and < 1, got 1.0"),
    ],
)
def test_step_size_parameters(make, msg):
    with pytest.raises(ValidationError, match=msg):
        make()


def test_sparse_model_with_few_successors_is_accepted():
    P = np.zeros((3, 1, 3))
    P[0, 0, 1] = P[1, 0, 2] = P[2, 0, 0] = 1.0
    est = q_learning(MDP(P, [[1.0], [0.0], [0.0]], 0.5), n_steps=30_000, rng=0)
    exact = 1.0 / (1.0 - 0.5**3)
    assert est.Q[0, 0] == pytest.approx(exact, abs=1e-3)
