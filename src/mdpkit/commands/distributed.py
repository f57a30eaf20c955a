"""``mpiexec -n N mdpkit solve MODEL --distributed [--method M] [--out DIR] [--json]``.

``M`` is ``auto`` or a method of :data:`mdpkit.planning.METHODS` that runs distributed.

``--tol`` and ``--max-iter`` work as without ``--distributed``.

``MODEL`` is a shard folder (:func:`mdpkit.io.save_sharded`) or a grid description (a
``.json`` file, :func:`mdpkit.distributed.read_grid_description`). Every rank builds or reads
only its own rows; rank 0 alone prints progress (on a terminal), the summary or the JSON
object, and the one-line error of a failed run (exit status 2 on every rank). With
``--out DIR`` each rank writes its block of the solution there instead of gathering it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from mdpkit._progress import is_terminal
from mdpkit._result import Progress
from mdpkit.commands._common import emit_json
from mdpkit.errors import MDPKitError, ValidationError

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--distributed`` and ``--out`` to the ``solve`` parser."""
    parser.add_argument(
        "--distributed",
        action="store_true",
        help="solve over MPI (run under mpiexec -n N); MODEL is a shard folder or a grid "
        "description (.json)",
    )
    parser.add_argument(
        "--out",
        metavar="DIR",
        help="with --distributed: each rank writes its block of the solution into DIR",
    )


def _grid(path: Path) -> dict[str, Any] | None:
    """Read the grid description at ``path``; ``None`` for a shard folder, else an error."""
    from mdpkit.distributed import read_grid_description

    if path.is_dir():
        return None
    if path.suffix.lower() == ".json":
        return read_grid_description(path)
    raise ValidationError(
        f"--distributed needs a shard folder (mdpkit.io.save_sharded) or a grid description "
        f"(.json), got {str(path)!r}"
    )


def _block(model: str, comm: Any) -> Any:
    from mdpkit import distributed

    path = Path(model)
    desc = distributed.collective(comm, lambda: _grid(path))
    if desc is None:
        return distributed.from_shards(path, comm=comm)
    return distributed.from_grid(**desc, comm=comm)


def _printer(comm: Any) -> Any:
    if comm.rank != 0 or not is_terminal():
        return None

    def show(info: Progress) -> None:
        sys.stderr.write(
            f"\rsweep {info.iteration}: error bound {info.error_bound:.3g} "
            f"({info.seconds:.1f} s)   "
        )
        sys.stderr.flush()

    return show


def _check(args: argparse.Namespace) -> str:
    if getattr(args, "goals", None) is not None or getattr(args, "plot", None) is not None:
        raise ValidationError("--goals and --plot are not available with --distributed")
    from mdpkit.planning.methods import METHODS, resolve

    method = getattr(args, "method", "auto")
    key = resolve(method)
    if key != "auto" and METHODS[key].distributed is None:
        ok = " or ".join(k for k, m in METHODS.items() if m.distributed is not None)
        raise ValidationError(f"--method {method} is not available with --distributed; use {ok}")
    if args.out is not None and Path(args.out).exists() and not Path(args.out).is_dir():
        raise ValidationError(f"--out {args.out!r} exists and is not a folder")
    return key


def run(args: argparse.Namespace) -> int:
    """Run one distributed solve; called by ``mdpkit solve`` on every rank."""
    if not args.distributed:
        raise ValidationError("--out DIR needs --distributed (it writes one file per MPI rank)")
    from mdpkit.distributed import _mpi

    try:
        MPI = _mpi.mpi()
    except ImportError as exc:
        raise ValidationError(str(exc)) from None
    comm = MPI.COMM_WORLD
    from mdpkit.distributed import guard

    try:
        with guard.abort_on_error(comm, "mdpkit solve"):
            return _solve(args, comm)
    except MDPKitError:
        if comm.rank == 0:
            raise
        return 2


def _solve(args: argparse.Namespace, comm: Any) -> int:
    from mdpkit import distributed

    method = distributed.collective(comm, lambda: _check(args))
    if args.out is not None:
        out = Path(args.out)
        distributed.collective(comm, lambda: out.mkdir(parents=True, exist_ok=True))
    block = _block(args.world, comm)
    options = {} if getattr(args, "max_iter", None) is None else {"max_iter": args.max_iter}
    part = distributed.solve(block, method, tol=args.tol, callback=_printer(comm), **options)
    if comm.rank == 0 and _printer(comm) is not None:
        sys.stderr.write("\n")
    sol = None
    if args.out is not None:
        distributed.write_solution(part, args.out, comm)
    else:
        sol = distributed.gather_solution(part, comm)
    if comm.rank != 0:
        return 0
    summary = {
        "model": args.world,
        "method": part.method,
        "n_states": block.n_states,
        "n_actions": block.n_actions,
        "gamma": block.gamma,
        "n_ranks": comm.size,
        "exchange": part.exchange,
        "bytes_per_sweep": part.bytes_per_sweep,
        "iterations": part.iterations,
        "sweeps": part.sweeps,
        "seconds": part.seconds,
        "seconds_per_iteration": part.seconds / max(part.iterations, 1),
        "residual": part.residual,
        "error_bound": part.error_bound,
        "converged": part.converged,
        "message": part.message,
        "out": args.out,
    }
    if args.json:
        if sol is not None:
            summary.update({"V": sol.V, "Q": sol.Q, "policy": sol.policy})
        emit_json(summary)
        return 0
    print(
        f"Model: {args.world} ({block.n_states} states, {block.n_actions} actions, "
        f"gamma = {block.gamma:g}) on {comm.size} MPI rank{'s' if comm.size > 1 else ''}, "
        f"{part.exchange} exchange ({part.bytes_per_sweep} bytes per sweep)"
    )
    name = part.method.replace("_", " ")
    print(
        f"Running {name}... Done.\n"
        f"Total running time: {part.seconds:.4f} seconds.\n"
        f"Total iterations: {part.iterations} ({part.sweeps} sweeps).\n"
        f"Average iteration time: {part.seconds / max(part.iterations, 1):.6f} seconds."
    )
    print(
        f"Error bound: max |V - V*| <= {part.error_bound:.3g} (tolerance {args.tol:g}); "
        f"Bellman residual {part.residual:.3g}"
    )
    if args.out is not None:
        print(f"Solution written to {args.out} (one part per rank, summary in solution.json)")
    else:
        print("Policy and values: use --json, or --out DIR for one file per rank")
    return 0
