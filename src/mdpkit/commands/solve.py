"""``mdpkit solve WORLD [--method M] [--goals 10,16] [--tol T] [--max-iter N] [--json]``.

``M`` is ``auto`` or any planner of :data:`mdpkit.planning.METHODS`; ``--plot FILE`` draws
the policy.
"""

from __future__ import annotations

import argparse

from mdpkit.cli import COMMANDS
from mdpkit.commands import distributed
from mdpkit.commands._common import (
    add_world_argument,
    check_plot_path,
    count,
    emit_json,
    labels,
    load_world,
    number,
)
from mdpkit.errors import ValidationError
from mdpkit.model import MDP
from mdpkit.planning import solve
from mdpkit.planning.methods import METHODS
from mdpkit.plot.text import policy_text, values_text


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``solve`` subcommand to ``sub``."""
    p = sub.add_parser(
        "solve",
        help=COMMANDS["solve"],
        description="Solve an MDP, print the handout-style summary and the policy on the grid.",
    )
    add_world_argument(p)
    p.add_argument(
        "--method",
        default="auto",
        metavar="METHOD",
        help=_method_help(),
    )
    p.add_argument(
        "--goals",
        metavar="G1,G2,...",
        help="visit these cells (lab labels, 1-based) in order, then stop (assignment 1.3)",
    )
    p.add_argument(
        "--tol",
        type=number(low=0, low_open=True),
        default=1e-8,
        help="bound on max |V - V*| (default 1e-8)",
    )
    p.add_argument(
        "--max-iter", type=count(), default=None, metavar="N", help="iteration budget of the solver"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    p.add_argument("--plot", metavar="FILE.png", help="write the policy drawn on the grid")
    distributed.add_arguments(p)
    p.set_defaults(run=_run)


def _method_help() -> str:
    """``--method``'s help, from the registry (each method, its function name and summary)."""
    items = [
        f"{m.name} = {m.function_name}, {m.summary}"
        + (", also --distributed" if m.distributed is not None else "")
        for m in METHODS.values()
    ]
    return (
        "auto (default) = the rule of mdpkit.planning.auto_method, mpi where it picks a "
        f"method --distributed cannot run; {'; '.join(items)}. Function names are accepted too"
    ).replace("%", "%%")


def parse_goals(text: str) -> list[int]:
    """``"10,16"`` (lab labels) -> ``[9, 15]`` (state indices)."""
    return labels(text, "--goals")


def _model(args: argparse.Namespace) -> MDP:
    mdp = load_world(args.world)
    if args.goals is None:
        return mdp
    from mdpkit.worlds import sequential

    goals = parse_goals(args.goals)
    for g in goals:
        if g >= mdp.n_states:
            raise ValidationError(
                f"--goals: {g + 1} is not a state label of {args.world} (valid 1..{mdp.n_states})"
            )
    return sequential(mdp, goals)


def _run(args: argparse.Namespace) -> int:
    if args.distributed or args.out is not None:
        return distributed.run(args)
    plot_path = check_plot_path(args.plot)
    mdp = _model(args)
    options = {} if args.max_iter is None else {"max_iter": args.max_iter}
    sol = solve(mdp, args.method, tol=args.tol, **options)
    if plot_path is not None:
        from mdpkit import plot

        title = f"{args.world}: optimal policy ({sol.method.replace('_', ' ')})"
        plot.save(plot.policy(mdp, sol.policy, title=title), plot_path)
    if args.json:
        emit_json(
            {
                "world": args.world,
                "goals": None if args.goals is None else parse_goals(args.goals),
                "method": sol.method,
                "n_states": mdp.n_states,
                "n_actions": mdp.n_actions,
                "gamma": mdp.gamma,
                "V": sol.V,
                "Q": sol.Q,
                "policy": sol.policy,
                "iterations": sol.iterations,
                "seconds": sol.seconds,
                "seconds_per_iteration": sol.seconds_per_iteration,
                "residual": sol.residual,
                "error_bound": sol.error_bound,
                "converged": sol.converged,
                "message": sol.message,
                "plot": None if plot_path is None else str(plot_path),
            }
        )
        return 0
    print(
        f"World: {args.world}"
        + (f", goals {args.goals}" if args.goals else "")
        + f" ({mdp.n_states} states, {mdp.n_actions} actions, nnz(P) = {mdp.nnz}, "
        f"gamma = {mdp.gamma:g})"
    )
    print(sol.summary())
    print(
        f"Bellman residual: {sol.residual:.3g}; certified max |V - V*| <= {sol.error_bound:.3g} "
        f"(tolerance {args.tol:g})"
    )
    print()
    print("Policy (↑ N  ↓ S  → E  ← W  ○ NoOp):" if mdp.geometry is not None else "Policy:")
    print(policy_text(mdp, sol.policy))
    print()
    print("Values:")
    print(values_text(mdp, sol.V, "{:.3f}"))
    if plot_path is not None:
        print(f"\nPolicy plot written to {plot_path}")
    return 0
