"""``mdpkit irl WORLD --method lp|ml|maxent [--l1 λ] [--eta η] [--demos N] [--seed S]``.

Also ``--json`` (one JSON object) and ``--plot FILE.png`` (rewards and induced policy).
"""

from __future__ import annotations

import argparse

import numpy as np

from mdpkit.cli import COMMANDS
from mdpkit.commands._common import (
    add_world_argument,
    check_plot_path,
    count,
    emit_json,
    load_world,
)
from mdpkit.irl.compare import DEMOS_PER_STATE, IRL_METHODS, IRLComparison, compare_irl
from mdpkit.irl.lp import DEFAULT_L1
from mdpkit.model import MDP
from mdpkit.plot.text import policy_text

_TITLES = {
    "lp": "LP IRL (handout problem 13, Ng & Russell 2000)",
    "ml": "maximum-likelihood IRL (handout closed form)",
    "maxent": "maximum-entropy IRL (Ziebart et al. 2008/2010, L-BFGS)",
}


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``irl`` subcommand to the CLI's subparsers."""
    p = sub.add_parser(
        "irl",
        help=COMMANDS["irl"],
        description=(
            "Inverse RL on a world: recover a reward from its optimal policy (--method lp) or "
            "from softmax demonstrations (--method ml | maxent), print it beside the true "
            "reward, and check state by state whether the recovered reward's optimal policy "
            "matches the original."
        ),
    )
    add_world_argument(p)
    p.add_argument(
        "--method",
        choices=IRL_METHODS,
        default="lp",
        help="LP IRL from the optimal policy (default), ML IRL or MaxEnt IRL from demonstrations",
    )
    p.add_argument(
        "--l1",
        type=float,
        default=DEFAULT_L1,
        metavar="λ",
        help=f"LP: weight of the l1 penalty (default {DEFAULT_L1:g})",
    )
    p.add_argument(
        "--r-max",
        type=float,
        default=1.0,
        metavar="R",
        help="LP: upper bound on the reward (default 1)",
    )
    p.add_argument(
        "--r-min",
        type=float,
        default=0.0,
        metavar="R",
        help="LP: lower bound on the reward (default 0, as in the handout)",
    )
    p.add_argument(
        "--eta",
        type=float,
        default=10.0,
        metavar="η",
        help="ml/maxent: the demonstrator's confidence (default 10)",
    )
    p.add_argument(
        "--demos",
        type=count(),
        default=None,
        metavar="N",
        help=f"ml/maxent: number of demonstrated pairs (default {DEMOS_PER_STATE} "
        "per state, every state covered)",
    )
    p.add_argument("--seed", type=int, default=0, help="ml/maxent: demonstration seed (default 0)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    p.add_argument(
        "--plot",
        metavar="FILE.png",
        help="write true and recovered rewards as heat maps and the induced policy",
    )
    p.set_defaults(run=_run)


def _fmt_reward(row: np.ndarray) -> str:
    if np.ptp(row) <= 1e-12:
        return f"{row[0]:.4g}"
    return " ".join(f"{v:.3g}" for v in row)


def _run(args: argparse.Namespace) -> int:
    plot_path = check_plot_path(args.plot)
    mdp = load_world(args.world)
    cmp = compare_irl(
        mdp,
        args.method,
        l1=args.l1,
        r_max=args.r_max,
        r_min=args.r_min,
        eta=args.eta,
        n_demos=args.demos,
        rng=args.seed,
    )
    if plot_path is not None:
        from mdpkit import plot

        title = f"{args.world}: {_TITLES[args.method]}"
        plot.save(plot.irl_comparison(mdp, cmp.r, title=title), plot_path)
    if args.json:
        emit_json(
            {
                "world": args.world,
                "method": args.method,
                "n_states": mdp.n_states,
                "n_actions": mdp.n_actions,
                "gamma": mdp.gamma,
                "r_true": mdp.r,
                "r": cmp.r,
                "policy_true": cmp.true.policy,
                "policy": cmp.recovered.policy,
                "V": cmp.recovered.V,
                "match": list(cmp.match),
                "n_match": cmp.n_match,
                "n_tie": cmp.n_tie,
                "goal_states": list(cmp.goal_states),
                **cmp.details,
                "seconds": cmp.seconds,
                "plot": None if plot_path is None else str(plot_path),
            }
        )
        return 0
    _print_text(args, mdp, cmp)
    if plot_path is not None:
        print(f"\nIRL plot written to {plot_path}")
    return 0


def _print_text(args: argparse.Namespace, mdp: MDP, cmp: IRLComparison) -> None:
    info, r, match, goals = cmp.details, cmp.r, list(cmp.match), cmp.goal_states
    original, recovered = cmp.true.policy, cmp.recovered.policy
    labels = mdp.action_labels
    print(
        f"World: {args.world} ({mdp.n_states} states, {mdp.n_actions} actions, "
        f"gamma = {mdp.gamma:g})"
    )
    print(f"Method: {_TITLES[args.method]}")
    if args.method == "lp":
        print(
            f"  l1 = {info['l1']:g}, {info['r_min']:g} <= r <= {info['r_max']:g}; "
            f"HiGHS status {info['status']}: {info['message']}"
        )
        print(
            f"  objective F(r) - l1*|r|_1 = {info['objective']:.6g} (F(r) = {info['F']:.6g}); "
            f"smallest margin {info['min_margin']:.3g}"
        )
    else:
        print(
            f"  eta = {info['eta']:g}, {info['n_demos']} demonstrated pairs (seed {info['seed']})"
            + (f", pseudo-count {info['alpha']:g}" if args.method == "ml" else "")
        )
        if args.method == "maxent":
            print(
                f"  log-likelihood {info['log_likelihood']:.4f} per pair, "
                f"{info['iterations']} L-BFGS iterations"
                + ("" if info["converged"] else f" (not converged: {info['message']})")
            )
    print(f"  {cmp.seconds:.3f} seconds")
    print()
    true_txt = [_fmt_reward(row) for row in mdp.r]
    rr = np.asarray(r)
    rec_txt = [_fmt_reward(rr[x] if rr.ndim == 2 else rr[x : x + 1]) for x in range(mdp.n_states)]
    w_true = max(len("true r"), *map(len, true_txt))
    w_rec = max(len("recovered r"), *map(len, rec_txt))
    print(
        f"{'state':>5}  {'true r':<{w_true}}  {'recovered r':<{w_rec}}  "
        f"{'original':<8}  {'recovered':<9}  match"
    )
    for x in range(mdp.n_states):
        note = " (goal)" if x in goals else ""
        print(
            f"{mdp.state_labels[x]:>5}  {true_txt[x]:<{w_true}}  {rec_txt[x]:<{w_rec}}  "
            f"{labels[original[x]]:<8}  {labels[recovered[x]]:<9}  {match[x]}{note}"
        )
    print(f"(a reward that differs across actions is listed as {' '.join(labels)})")
    print()
    S = mdp.n_states
    print(
        f"{match.count('yes')}/{S} states take the original action; "
        f"{match.count('tie')} take another action optimal for the true reward (tie); "
        f"{match.count('no')} do not."
    )
    if args.method in ("lp", "maxent") and any(match[x] == "no" for x in goals):
        print(
            "At the goal a state-only reward cannot prefer NoOp to a move into the wall: "
            "both stay put (assignment 4.1 i)."
        )
    print()
    print("Policy under the recovered reward (↑ N  ↓ S  → E  ← W  ○ NoOp):")
    print(policy_text(mdp, recovered))
