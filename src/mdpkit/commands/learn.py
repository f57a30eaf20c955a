"""``mdpkit learn WORLD --algo td0|td-lambda|q-learning|rtdp [--steps N] [--seed S] ...``."""

from __future__ import annotations

import argparse
from typing import Any

from mdpkit._progress import progress
from mdpkit._result import Progress
from mdpkit.cli import COMMANDS
from mdpkit.commands._common import (
    add_world_argument,
    check_plot_path,
    count,
    emit_json,
    load_world,
)
from mdpkit.errors import ValidationError
from mdpkit.learning import EpsilonGreedy, compare_with_exact
from mdpkit.plot.text import policy_text, values_text

ALGOS = ("td0", "td-lambda", "q-learning", "rtdp")
TITLES = {"td0": "TD(0)", "td-lambda": "TD(λ)", "q-learning": "Q-learning", "rtdp": "RTDP"}
DEFAULT_STEPS = 2_000_000
DEFAULT_LAMBDA = 0.9
#: Runs at least this long report their progress (a bar on a terminal, else lines when long).
PROGRESS_MIN_STEPS = 1_000_000


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``learn`` subcommand to the CLI's subparsers."""
    p = sub.add_parser(
        "learn",
        help=COMMANDS["learn"],
        description="Learn from simulated samples and compare with the exact answer: max error "
        "and policy agreement (judged by values, so tied actions agree).",
    )
    add_world_argument(p)
    p.add_argument("--algo", required=True, choices=ALGOS, help="the learner")
    p.add_argument(
        "--steps",
        type=count(maximum=10**12),
        default=DEFAULT_STEPS,
        metavar="N",
        help=f"samples, one update each (default {DEFAULT_STEPS:_}; 2e6 and 2_000_000 "
        "are accepted)",
    )
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument(
        "--lambda",
        dest="lam",
        type=float,
        metavar="L",
        help=f"trace decay for td-lambda, 0 <= L <= 1 (default {DEFAULT_LAMBDA})",
    )
    p.add_argument(
        "--epsilon",
        type=float,
        metavar="E",
        help="epsilon-greedy behaviour for q-learning and rtdp (default: uniformly random actions)",
    )
    p.add_argument(
        "--episode-length",
        type=count(),
        metavar="T",
        help="restart from a uniformly random state every T samples (default 10)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    p.add_argument("--plot", metavar="FILE.png", help="write the learning curve (error vs samples)")
    p.set_defaults(run=_run)


def _check_options(args: argparse.Namespace) -> None:
    if args.lam is not None and args.algo != "td-lambda":
        raise ValidationError(f"--lambda applies to --algo td-lambda only, not {args.algo}")
    if args.epsilon is not None and args.algo not in ("q-learning", "rtdp"):
        raise ValidationError(f"--epsilon applies to q-learning and rtdp only, not {args.algo}")


def _side_by_side(left: str, right: str, titles: tuple[str, str]) -> str:
    a, b = left.splitlines(), right.splitlines()
    width = max(len(titles[0]), *(len(s) for s in a)) + 4
    rows = [titles[0].ljust(width) + titles[1]]
    rows += [
        (a[k] if k < len(a) else "").ljust(width) + (b[k] if k < len(b) else "")
        for k in range(max(len(a), len(b)))
    ]
    return "\n".join(r.rstrip() for r in rows)


def _run(args: argparse.Namespace) -> int:
    plot_path = check_plot_path(args.plot)
    n_steps = args.steps
    _check_options(args)
    mdp = load_world(args.world)
    is_td = args.algo in ("td0", "td-lambda")
    lam = (DEFAULT_LAMBDA if args.lam is None else args.lam) if args.algo == "td-lambda" else None
    options: dict[str, Any] = {}
    if lam is not None:
        options["lam"] = lam
    if args.episode_length is not None:
        options["episode_length"] = args.episode_length
    if args.epsilon is not None:
        options["behavior"] = EpsilonGreedy(args.epsilon)

    title = TITLES[args.algo] if lam is None else f"TD(λ={lam:g})"
    with progress(
        n_steps,
        f"{title} on {args.world}",
        enabled=None if n_steps >= PROGRESS_MIN_STEPS else False,
    ) as advance:
        done = [0]

        def callback(info: Progress) -> None:
            advance(info.iteration - done[0])
            done[0] = info.iteration

        cmp = compare_with_exact(
            mdp,
            args.algo.replace("-", "_"),
            n_steps=n_steps,
            rng=args.seed,
            callback=callback,
            **options,
        )
    est, exact = cmp.estimate, cmp.exact

    if plot_path is not None:
        from mdpkit import plot

        fig = plot.learning_curve(est, title=f"{args.world}: {title}, seed {args.seed}")
        plot.save(fig, plot_path)
    if args.json:
        emit_json(
            {
                "world": args.world,
                "algo": args.algo,
                "steps": n_steps,
                "iterations": est.iterations,
                "seed": args.seed,
                "lambda": lam,
                "seconds": est.seconds,
                "updates_per_second": est.updates_per_second,
                "V": est.V,
                "V_exact": cmp.V_exact,
                "Q": None if is_td else est.Q,
                "Q_exact": exact.Q,
                "policy": cmp.policy,
                "policy_exact": exact.policy,
                "max_error_V": cmp.max_error_V,
                "max_error_Q": cmp.max_error_Q,
                "policy_agreement": cmp.policy_agreement,
                "agrees": cmp.agrees,
                "history": {"steps": est.history.steps, "error": est.history.error},
                "plot": None if plot_path is None else str(plot_path),
            }
        )
        return 0

    S = mdp.n_states
    target = "V^π of the optimal policy" if is_td else "Q*"
    print(f"World: {args.world} ({S} states, {mdp.n_actions} actions, gamma = {mdp.gamma:g})")
    print(
        f"{title} estimating {target}: {n_steps:,} samples in {est.seconds:.3f} s "
        f"({est.updates_per_second / 1e6:.1f} M updates/s), seed {args.seed}"
    )
    print("Compared with the exact answer (policy iteration, exact evaluation):")
    if cmp.max_error_Q is not None:
        print(f"  max |Q - Q*| = {cmp.max_error_Q:.4g}")
    print(f"  max |V - V{'^π' if is_td else '*'}| = {cmp.max_error_V:.4g}")
    how = "greedy in Q from the learned V (eq. 4)" if is_td else "greedy in the learned Q"
    print(
        f"  policy agreement: {int(cmp.agrees.sum())}/{S} states ({how}; an action agrees "
        f"when Q*(x, a) >= max_b Q*(x, b) - {cmp.tie_tol:g}, so tied optimal actions count)"
    )
    print()
    print(
        _side_by_side(
            policy_text(mdp, cmp.policy),
            policy_text(mdp, exact.policy),
            ("Learned policy:", "Optimal policy:"),
        )
    )
    print()
    print(
        _side_by_side(
            values_text(mdp, est.V),
            values_text(mdp, cmp.V_exact),
            ("Learned values:", "Exact values:"),
        )
    )
    if plot_path is not None:
        print(f"\nLearning curve written to {plot_path}")
    return 0
