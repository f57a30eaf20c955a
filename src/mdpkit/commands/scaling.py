"""``mdpkit scaling``: solve time of sequential tasks against their length (assignment 1.3 f)."""

from __future__ import annotations

import argparse
from typing import Any

from mdpkit._progress import progress
from mdpkit.cli import COMMANDS
from mdpkit.commands._common import check_plot_path, count, emit_json, load_world
from mdpkit.errors import ValidationError
from mdpkit.scaling import ScalingResult, planners, scaling_study
from mdpkit.worlds import LAB_WORLDS

__all__ = ["register"]


def register(subparsers: Any) -> None:
    """Add the ``scaling`` subcommand to the CLI's subparsers."""
    p = subparsers.add_parser(
        "scaling",
        help=COMMANDS["scaling"],
        description=(
            "For each length L = 1..K, solve R tasks 'visit L random goals in order, then "
            "stop' on WORLD and report the states (L * S), the iterations and the median "
            "solve time."
        ),
    )
    p.add_argument(
        "--world",
        default="deterministic",
        metavar="WORLD",
        help=f"base world: {', '.join(LAB_WORLDS)} or a model file (default: deterministic)",
    )
    p.add_argument(
        "--max-goals",
        type=count(),
        default=10,
        metavar="K",
        help="longest task length (default: 10)",
    )
    p.add_argument(
        "--repeats",
        type=count(),
        default=5,
        metavar="R",
        help="random goal sequences per length (default: 5)",
    )
    p.add_argument(
        "--seed", type=int, default=0, metavar="S", help="seed of the goal sequences (default: 0)"
    )
    p.add_argument(
        "--method",
        choices=list(planners()),
        default="vi",
        help="planner to time (default vi, value iteration)",
    )
    p.add_argument("--plot", metavar="FILE.png", help="draw solve time and states against length")
    p.add_argument(
        "--json", action="store_true", help="print one JSON object (goals as 0-based state indices)"
    )
    p.set_defaults(run=_run)


#: Largest estimated work of one study, in state updates: a task of length ``L`` has
#: ``L * S`` states and takes about ``L`` sweeps, so a study costs about
#: ``R * S * sum(L**2)`` updates (10**10 is under an hour on one core).
MAX_WORK = 10**10


def _work(n_states: int, max_goals: int, repeats: int) -> int:
    """``repeats * n_states * sum_{L=1..K} L**2``, the estimate :data:`MAX_WORK` bounds."""
    K = max_goals
    return repeats * n_states * K * (K + 1) * (2 * K + 1) // 6


def check_reach(n_states: int, max_goals: int, repeats: int) -> None:
    """Refuse, up front, a study whose estimated work exceeds :data:`MAX_WORK`."""
    work = _work(n_states, max_goals, repeats)
    if work <= MAX_WORK:
        return
    lo, hi = 1, max_goals  # the longest length that fits: _work(lo) <= MAX_WORK < _work(hi)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if _work(n_states, mid, repeats) <= MAX_WORK else (lo, mid)
    fits = f"--max-goals {lo:_} or less fits" if _work(n_states, 1, repeats) <= MAX_WORK else ""
    raise ValidationError(
        f"--max-goals {max_goals:_} is out of reach: its longest task has "
        f"{max_goals * n_states:_} states and the study needs about {work:.1e} state updates "
        f"(at most {MAX_WORK:.0e}); {fits or 'lower --repeats'}"
    )


def _run(args: argparse.Namespace) -> int:
    plot_path = check_plot_path(args.plot)
    world = load_world(args.world)
    check_reach(world.n_states, args.max_goals, args.repeats)
    with progress(args.max_goals * args.repeats, "scaling study") as advance:
        result = scaling_study(
            world,
            max_goals=args.max_goals,
            repeats=args.repeats,
            rng=args.seed,
            method=args.method,
            callback=lambda info: advance(1),
        )
    if plot_path is not None:
        from mdpkit import plot

        plot.save(plot.scaling_curve(result), plot_path)
    if args.json:
        emit_json(_as_json(result, args))
    else:
        print(_as_text(result, args))
        if plot_path is not None:
            print(f"plot written to {plot_path}")
    return 0


def _as_json(result: ScalingResult, args: argparse.Namespace) -> dict[str, Any]:
    return {
        "world": args.world,
        "method": result.method,
        "repeats": result.repeats,
        "seed": args.seed,
        "base_states": result.base_states,
        "seconds": result.seconds,
        "rows": [
            {
                "length": row.length,
                "n_states": row.n_states,
                "nnz": row.nnz,
                "iterations": row.median_iterations,
                "seconds": row.median_seconds,
                "build_seconds": row.median_build_seconds,
                "all_iterations": list(row.iterations),
                "all_seconds": list(row.seconds),
                "goals": [list(g) for g in row.goals],
            }
            for row in result.rows
        ],
        "plot": args.plot,
    }


def _as_text(result: ScalingResult, args: argparse.Namespace) -> str:
    name = result.method.replace("_", " ")
    lines = [
        f"Sequential tasks on {args.world!r} ({result.base_states} states per stage): "
        f"{name}, median of {result.repeats} random goal sequences per length (seed {args.seed})",
        *result.table(),
    ]
    return "\n".join(lines)
