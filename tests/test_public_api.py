"""Every public callable refuses garbage with an MDPKitError (issue 12, item 8).

The walk covers ``mdpkit.__all__`` and the public names of ``mdpkit.worlds``, ``mdpkit.io``
and ``mdpkit.plot``. Each callable has a recipe: a valid call, built lazily. The test then
replaces, one at a time, the model argument and each numeric argument (parameters annotated
``int`` or ``float``, seeds, and those a recipe names) by values of the wrong type or NaN,
and expects an :class:`~mdpkit.MDPKitError` (the per-module tests check that the message
names the argument). A public name without a recipe fails the test
until it gets one (or a reason to be skipped), so new public functions are walked too.
"""

from __future__ import annotations

import inspect
import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np
import pytest

import mdpkit
from mdpkit import MDPKitError, io, plot, worlds

#: Values of the wrong type (and NaN) given in place of a model or a number.
GARBAGE: dict[str, Any] = {
    "None": None,
    "dict": {},
    "str": "1",
    "complex": 1j,
    "nan": math.nan,
}

#: Public names that take no user input worth walking: result records, protocols, errors.
NOT_WALKED = {
    "Progress": "a record the library builds",
    "Method": "a registry entry (tests/planning/test_methods.py)",
    **dict.fromkeys(
        (
            "bellman_residual",
            "greedy",
            "optimal_actions",
            "policy_model",
            "policy_optimal",
            "q_values",
            "row_max",
        ),
        "a Bellman kernel on arrays its callers validated (checks would cost each sweep)",
    ),
    "exact_backup": "a kernel of solve_pomdp_exact on vectors it built",
    "prune": "a kernel of solve_pomdp_exact on vectors it built",
    "ScalingResult": "a result scaling_study builds",
    "ScalingRow": "a row scaling_study builds",
    "History": "a record the learners build",
    "LearningComparison": "a result compare_with_exact builds",
    "StepSize": "a schedule built by constant, harmonic, polynomial, rescaled_linear",
    "Transitions": "a record sample_transitions builds",
    "BeliefRule": "a protocol",
    "EpisodeStats": "a record evaluate_pomdp_policy builds",
    "EpisodeTrace": "a record simulate_episode builds",
    "MLSPolicy": "a rule mls_policy builds",
    "IRLComparison": "a result compare_irl builds",
    "ZeroRewardWarning": "a warning",
    "Result": "a protocol",
    "Estimate": "a result the learners build",
    "Solution": "a result the planners build",
    "AverageRewardSolution": "a result relative_value_iteration builds",
    "FiniteHorizonSolution": "a result finite_horizon builds",
    "LPIRLResult": "a result lp_irl_result builds",
    "MaxEntIRLResult": "a result maxent_irl_result builds",
    "ExactSolution": "a result solve_pomdp_exact builds",
    "POMDPEvaluation": "a result evaluate_pomdp_policy builds",
    "POMDPSolution": "a result solve_pomdp builds",
    "AlphaVectorPolicy": "a rule the POMDP solvers build",
    "Grid": "geometry the world builders attach",
    "MDPKitError": "an exception",
    "ParseError": "an exception",
    "SolverError": "an exception",
    "ValidationError": "an exception",
    "ConvergenceWarning": "a warning",
    "io": "a module",
    "worlds": "a module",
}


@cache
def _world() -> mdpkit.MDP:
    return worlds.lab("deterministic")


@cache
def _pomdp() -> mdpkit.POMDP:
    return worlds.lab_pomdp()


@cache
def _policy() -> np.ndarray:
    return mdpkit.policy_iteration(_world()).policy


@cache
def _demos() -> tuple[np.ndarray, np.ndarray]:
    return mdpkit.sample_demonstrations(_world(), 32, 10.0, 0)


@dataclass(frozen=True)
class Recipe:
    """A valid call ``make() -> (args, kwargs)``; ``numeric`` adds arguments to walk."""

    make: Callable[[], tuple[tuple[Any, ...], dict[str, Any]]]
    numeric: tuple[str, ...] = ()
    model: str | None = None


def _fig() -> Any:
    from matplotlib.figure import Figure

    return Figure()


RECIPES: dict[str, Recipe] = {
    # models
    "MDP": Recipe(lambda: ((np.eye(2)[:, None, :], np.zeros((2, 1)), 0.9), {}), model="P"),
    "POMDP": Recipe(lambda: ((_world(), np.ones((16, 5, 1))), {})),
    "EpsilonGreedy": Recipe(lambda: ((0.2,), {})),
    # planning
    "evaluate_policy": Recipe(lambda: ((_world(), _policy(), "iterative"), {})),
    "q_from_v": Recipe(lambda: ((_world(), np.zeros(16)), {})),
    "value_iteration": Recipe(lambda: ((_world(),), {})),
    "policy_iteration": Recipe(lambda: ((_world(),), {})),
    "solve": Recipe(lambda: ((_world(),), {})),
    "relative_value_iteration": Recipe(lambda: ((_world(),), {})),
    "finite_horizon": Recipe(lambda: ((_world(), 3), {})),
    "modified_policy_iteration": Recipe(lambda: ((_world(),), {})),
    "gauss_seidel": Recipe(lambda: ((_world(),), {})),
    "linear_program": Recipe(lambda: ((_world(),), {})),
    "as_policy": Recipe(lambda: ((_world(), _policy()), {})),
    "auto_method": Recipe(lambda: ((_world(),), {})),
    "method_options": Recipe(lambda: (("vi",), {}), model="key"),
    "method_table": Recipe(lambda: ((), {})),
    # learning, POMDP and inverse-RL building blocks
    "compare_with_exact": Recipe(lambda: ((_world(), "td0"), {"n_steps": 100, "rng": 0})),
    "constant": Recipe(lambda: ((0.1,), {}), model="alpha"),
    "harmonic": Recipe(lambda: ((), {})),
    "polynomial": Recipe(lambda: ((0.7,), {}), model="omega"),
    "rescaled_linear": Recipe(lambda: ((0.9,), {}), model="gamma"),
    "sample_transitions": Recipe(lambda: ((_world(),), {"n_steps": 10, "rng": 0})),
    "blind_lower_bound": Recipe(lambda: ((_pomdp(),), {})),
    "default_goal_states": Recipe(lambda: ((_pomdp(),), {})),
    "fib_upper_bound": Recipe(lambda: ((_pomdp(),), {})),
    "qmdp_upper_bound": Recipe(lambda: ((_pomdp(),), {})),
    "observation_probabilities": Recipe(lambda: ((_pomdp(), _pomdp().start, 0), {})),
    "point_backup": Recipe(lambda: ((_pomdp(), np.zeros((1, 16)), _pomdp().start[None]), {})),
    "simulate_episode": Recipe(
        lambda: ((_pomdp(), mdpkit.qmdp_policy(_pomdp())), {"horizon": 3, "rng": 0})
    ),
    "as_demonstrations": Recipe(lambda: ((_world(), _demos()), {})),
    "boltzmann_policy": Recipe(lambda: ((np.zeros((16, 5)), 10.0), {}), model="Q"),
    "compare_irl": Recipe(lambda: ((_world(),), {})),
    "demo_counts": Recipe(lambda: ((_world(), _demos()), {})),
    "goal_states": Recipe(lambda: ((_world(),), {})),
    "match_policies": Recipe(
        lambda: ((np.zeros((16, 5)), _policy(), _policy()), {}), model="Q_true"
    ),
    "ml_q": Recipe(lambda: ((_world(), _demos(), 10.0), {})),
    "soft_bellman": Recipe(lambda: ((_world(), _world().r, 10.0), {})),
    # scaling and testing
    "planners": Recipe(lambda: ((), {})),
    "scaling_study": Recipe(lambda: ((_world(),), {"max_goals": 1, "repeats": 1})),
    "builtin_models": Recipe(lambda: ((), {})),
    "check_all": Recipe(lambda: ((_world(),), {})),
    "check_determinism": Recipe(lambda: ((_world(),), {})),
    "check_mdp": Recipe(lambda: ((_world(),), {})),
    "check_pomdp": Recipe(lambda: ((_pomdp(),), {})),
    "check_sampling": Recipe(lambda: ((_world(),), {})),
    "check_simulator": Recipe(
        lambda: ((_pomdp(), _pomdp()), {"n_samples": 200, "max_pairs": 4}), model="pomdp"
    ),
    "check_solver": Recipe(lambda: ((mdpkit.value_iteration, _world()), {}), model="fn"),
    "random_mdp": Recipe(lambda: ((8, 2, 2, 0), {}), model="n_states"),
    # learning
    "td0": Recipe(lambda: ((_world(), _policy()), {"n_steps": 100, "rng": 0})),
    "td_lambda": Recipe(lambda: ((_world(), _policy()), {"lam": 0.5, "n_steps": 100, "rng": 0})),
    "q_learning": Recipe(lambda: ((_world(),), {"n_steps": 100, "rng": 0})),
    "rtdp": Recipe(lambda: ((_world(),), {"n_steps": 100, "rng": 0})),
    # inverse RL
    "lp_irl": Recipe(lambda: ((_world(), _policy()), {})),
    "lp_irl_result": Recipe(lambda: ((_world(), _policy()), {})),
    "sample_demonstrations": Recipe(lambda: ((_world(), 16, 10.0, 0), {})),
    "ml_irl": Recipe(lambda: ((_world(), _demos(), 10.0), {})),
    "maxent_irl": Recipe(lambda: ((_world(), _demos(), 10.0), {"max_iter": 3})),
    "maxent_irl_result": Recipe(lambda: ((_world(), _demos(), 10.0), {"max_iter": 3})),
    # POMDPs
    "belief_update": Recipe(lambda: ((_pomdp(), _pomdp().start, 0, 0), {}), numeric=("a", "z")),
    "mls_policy": Recipe(lambda: ((_pomdp(),), {})),
    "qmdp_policy": Recipe(lambda: ((_pomdp(),), {})),
    "observed_partition": Recipe(lambda: ((_pomdp(),), {})),
    "evaluate_pomdp_policy": Recipe(
        lambda: (
            (_pomdp(), mdpkit.qmdp_policy(_pomdp())),
            {"n_episodes": 5, "horizon": 5, "rng": 0},
        )
    ),
    "solve_pomdp": Recipe(lambda: ((_pomdp(),), {"max_seconds": 2.0, "max_backups": 20, "rng": 0})),
    "solve_pomdp_exact": Recipe(lambda: ((_pomdp(),), {"horizon": 2})),
    "run_online": Recipe(
        lambda: (
            (_pomdp(), mdpkit.online.POMCP(n_particles=20)),
            {"n_episodes": 1, "horizon": 2, "n_simulations": 5, "rng": 0},
        )
    ),
    # worlds
    "lab": Recipe(lambda: (("stochastic",), {}), model="name"),
    "lab_pomdp": Recipe(lambda: (("stochastic",), {}), model="name"),
    "grid": Recipe(lambda: ((["..G"],), {}), model="layout"),
    "sequential": Recipe(lambda: ((_world(), [3]), {})),
    "goal_sensor_pomdp": Recipe(lambda: ((_world(),), {})),
    "tag": Recipe(lambda: ((), {})),
    "rocksample": Recipe(lambda: ((4, 2), {})),
    # io
    "format_mdp": Recipe(lambda: ((_world(),), {})),
    "format_pomdp": Recipe(lambda: ((_pomdp(),), {})),
    "from_gymnasium": Recipe(lambda: ((_gym_env(), 0.9), {}), model="env"),
    "load": Recipe(lambda: (("missing.npz",), {}), model="path"),
    "load_sharded": Recipe(lambda: (("missing-shards",), {}), model="folder"),
    "read_mdp": Recipe(lambda: (("missing.MDP",), {}), model="path"),
    "read_pomdp": Recipe(lambda: (("missing.POMDP",), {}), model="path"),
    "read_model": Recipe(lambda: (("missing.npz",), {}), model="path"),
    "parse_mdp": Recipe(lambda: ((io.format_mdp(_world()),), {}), model="text"),
    "parse_pomdp": Recipe(lambda: ((io.format_pomdp(_pomdp()),), {}), model="text"),
    "save": Recipe(lambda: ((_world(), "out.npz"), {})),
    "save_sharded": Recipe(lambda: ((_world(), "shards", 2), {})),
    "from_mdptoolbox": Recipe(
        lambda: ((np.stack([np.eye(2), np.eye(2)[::-1]]), np.zeros((2, 2)), 0.9), {}), model="P"
    ),
    "write_mdp": Recipe(lambda: ((_world(), "out.MDP"), {})),
    "write_pomdp": Recipe(lambda: ((_pomdp(), "out.POMDP"), {})),
    "format_pomdpx": Recipe(lambda: ((_pomdp(),), {})),
    "parse_pomdpx": Recipe(lambda: ((io.format_pomdpx(_pomdp()),), {}), model="text"),
    "read_pomdpx": Recipe(lambda: (("missing.pomdpx",), {}), model="path"),
    "write_pomdpx": Recipe(lambda: ((_pomdp(), "out.pomdpx"), {})),
    "terminal_states": Recipe(lambda: ((_pomdp(),), {})),
    "read_policy": Recipe(lambda: (("missing.policy",), {}), model="path"),
    "write_policy": Recipe(lambda: ((mdpkit.qmdp_policy(_pomdp()), "out.policy"), {})),
    # plot
    "policy": Recipe(lambda: ((_world(), _policy()), {})),
    "values": Recipe(lambda: ((_world(), np.zeros(16)), {})),
    "policy_text": Recipe(lambda: ((_world(), _policy()), {})),
    "values_text": Recipe(lambda: ((_world(), np.zeros(16)), {})),
    "irl_comparison": Recipe(lambda: ((_world(), np.zeros(16)), {})),
    "learning_curve": Recipe(
        lambda: (
            (mdpkit.td0(_world(), _policy(), n_steps=100, rng=0, reference=np.zeros(16)),),
            {},
        ),
        model="results",
    ),
    "scaling_curve": Recipe(
        lambda: ((mdpkit.scaling.scaling_study(_world(), max_goals=1, repeats=1),), {}),
        model="result",
    ),
    "belief_episode": Recipe(lambda: ((_pomdp(), _belief_trace()), {})),
    "policy_differences": Recipe(
        lambda: ((_world(), _policy(), _policy(), mdpkit.policy_iteration(_world()).Q), {})
    ),
    "reward_per_action": Recipe(lambda: ((_world(), _world().r), {})),
    "error_bar_curves": Recipe(
        lambda: (([1.0, 2.0], {"a": np.ones((2, 2))}), {}), model="series", numeric=("x",)
    ),
    "save_figure": Recipe(lambda: ((_fig(), "out.png"), {}), model="fig"),
}

#: Model-like first parameters, walked with garbage.
_MODEL_NAMES = ("mdp", "pomdp", "world", "model")
#: Annotations of numeric parameters.
_NUMERIC = re.compile(r"^(int|float)( \| None)?$")
#: Parameters that are seeds or sources of randomness, walked like numbers.
_SEEDS = ("rng", "seed")


def _gym_env() -> Any:
    gym = pytest.importorskip("gymnasium")
    return gym.make("FrozenLake-v1")


def _belief_trace() -> Any:
    pomdp = _pomdp()
    from mdpkit.pomdp import simulate_episode

    return simulate_episode(pomdp, mdpkit.qmdp_policy(pomdp), horizon=3, rng=0)


def _namespaces() -> dict[str, Any]:
    import mdpkit.irl
    import mdpkit.learning
    import mdpkit.planning
    import mdpkit.pomdp
    import mdpkit.scaling
    import mdpkit.testing

    return {
        "mdpkit": mdpkit,
        "worlds": worlds,
        "io": io,
        "plot": plot,
        "planning": mdpkit.planning,
        "learning": mdpkit.learning,
        "pomdp": mdpkit.pomdp,
        "irl": mdpkit.irl,
        "scaling": mdpkit.scaling,
        "testing": mdpkit.testing,
    }


#: The public namespaces walked (distributed needs MPI blocks: tests/distributed does it).
NAMESPACES = _namespaces()


def _public() -> list[tuple[str, str, Any]]:
    """``(namespace, name, object)`` for every public callable walked."""
    out = []
    for ns, module in NAMESPACES.items():
        for name in module.__all__:
            obj = getattr(module, name)
            if callable(obj) and not inspect.ismodule(obj):
                out.append((ns, name, obj))
    return out


def _key(ns: str, name: str) -> str:
    return "save_figure" if (ns, name) == ("plot", "save") else name


def _skipped(obj: Any) -> bool:
    """Exceptions and warnings take a message, not user input: nothing to walk."""
    return inspect.isclass(obj) and issubclass(obj, BaseException)


def _recipe(ns: str, name: str, obj: Any) -> Recipe | None:
    """Return the recipe of a public callable.

    A function whose only required argument is the model gets one built from its signature
    (so new planners are walked without a new entry).
    """
    key = _key(ns, name)
    if key in RECIPES:
        return RECIPES[key]
    try:
        params = list(inspect.signature(obj).parameters.values())
    except (TypeError, ValueError):
        return None
    required = [
        p
        for p in params
        if p.default is inspect.Parameter.empty and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
    ]
    models = {"mdp": _world, "pomdp": _pomdp}
    if len(required) == 1 and required[0].name in models:
        make = models[required[0].name]
        return Recipe(lambda: ((make(),), {}))
    return None


def _cases() -> list[Any]:
    cases = []
    for ns, name, obj in _public():
        recipe = _recipe(ns, name, obj)
        if _key(ns, name) in NOT_WALKED or _skipped(obj) or recipe is None:
            continue
        try:
            params = inspect.signature(obj).parameters
        except (TypeError, ValueError):
            continue
        walked = []
        model = recipe.model or next((p for p in params if p in _MODEL_NAMES), None)
        if model is not None:
            walked.append(model)
        for p in params.values():
            text = p.annotation if isinstance(p.annotation, str) else ""
            if (_NUMERIC.match(text) or p.name in _SEEDS or p.name in recipe.numeric) and (
                p.name not in walked
            ):
                walked.append(p.name)
        for arg in walked:
            optional = arg in params and (
                params[arg].default is None or "None" in str(params[arg].annotation)
            )
            for label, value in GARBAGE.items():
                if value is None and optional:
                    continue
                cases.append(pytest.param(ns, name, arg, value, id=f"{ns}.{name}-{arg}-{label}"))
    return cases


def test_every_public_callable_has_a_recipe():
    missing = [
        f"{ns}.{name}"
        for ns, name, _ in _public()
        if _key(ns, name) not in RECIPES and _key(ns, name) not in NOT_WALKED
    ]
    assert missing == []


def _obj(ns: str, name: str) -> Any:
    return next(o for s, n, o in _public() if (s, n) == (ns, name))


def _call(ns: str, name: str, arg: str, value: Any) -> Any:
    obj = _obj(ns, name)
    recipe = _recipe(ns, name, obj)
    assert recipe is not None
    args, kwargs = recipe.make()
    bound = inspect.signature(obj).bind_partial(*args, **kwargs)
    bound.arguments[arg] = value
    return obj(*bound.args, **bound.kwargs)


@pytest.mark.filterwarnings("ignore::mdpkit.ConvergenceWarning")
@pytest.mark.parametrize(("ns", "name", "arg", "value"), _cases())
def test_garbage_raises_an_mdpkit_error(ns, name, arg, value, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(MDPKitError):
        _call(ns, name, arg, value)


@pytest.mark.filterwarnings("ignore::mdpkit.ConvergenceWarning")
@pytest.mark.parametrize(
    ("ns", "name"), sorted({(ns, name) for ns, name, _ in _public() if _key(ns, name) in RECIPES})
)
def test_recipes_are_valid_calls(ns, name, tmp_path, monkeypatch):
    """Each recipe itself runs, so the errors above come from the garbage alone."""
    if name in (
        "load",
        "load_sharded",
        "read_mdp",
        "read_pomdp",
        "read_model",
        "read_pomdpx",
        "read_policy",
    ):
        pytest.skip("the recipe names a missing file; the garbage is the path itself")
    monkeypatch.chdir(tmp_path)
    obj = _obj(ns, name)
    recipe = _recipe(ns, name, obj)
    assert recipe is not None
    args, kwargs = recipe.make()
    obj(*args, **kwargs)


# ------------------------------------------------------------------ the issue's examples
def _vi_max_iter_float():
    mdpkit.value_iteration(_world(), max_iter=2.5)


def _vi_dict():
    mdpkit.value_iteration({})


def _vi_tol_string():
    mdpkit.value_iteration(_world(), tol="1e-3")


def _pi_max_iter_zero():
    mdpkit.policy_iteration(_world(), max_iter=0)


def _evaluate_max_iter_zero():
    mdpkit.evaluate_policy(_world(), _policy(), "iterative", max_iter=0)


def _solve_pi_v0():
    mdpkit.solve(_world(), "pi", V0=np.zeros(16))


def _pomdp_rtol_string():
    mdpkit.solve_pomdp(_pomdp(), rtol="x")


def _grid_success_string():
    worlds.grid(["..G"], success="a")


def _env_nan_start():
    pytest.importorskip("gymnasium")
    from mdpkit.envs import MDPEnv

    MDPEnv(_world(), start=np.r_[np.nan, np.full(15, 1 / 15)])


def _issue(fn: Callable[[], None]) -> Any:
    return pytest.param(fn, id=fn.__name__.strip("_"))


@pytest.mark.parametrize(
    "example",
    [
        _issue(_vi_max_iter_float),
        _issue(_vi_dict),
        _issue(_vi_tol_string),
        _issue(_pi_max_iter_zero),
        _issue(_evaluate_max_iter_zero),
        _issue(_solve_pi_v0),
        _issue(_pomdp_rtol_string),
        _issue(_grid_success_string),
        _issue(_env_nan_start),
    ],
)
def test_issue_examples_raise_an_mdpkit_error(example):
    with pytest.raises(MDPKitError):
        example()
