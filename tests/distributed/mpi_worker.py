"""Cases run under ``mpiexec -n N python mpi_worker.py CASE OUT`` by the distributed tests.

Importing this module (as the tests do, for the model builders) needs no MPI.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import scipy.sparse as sp

import mdpkit
from mdpkit import worlds

LAYOUT = (
    "......#...",
    ".~..#.....",
    "..........",
    "...#...~..",
    ".....#...G",
)


def random_mdp(S: int, A: int, k: int, seed: int, gamma: float = 0.95) -> mdpkit.MDP:
    """``S`` states, ``A`` actions, ``k`` distinct random successors per pair."""
    rng = np.random.default_rng(seed)
    cols = np.stack([np.sort(rng.choice(S, k, replace=False)) for _ in range(S * A)])
    data = rng.random((S * A, k))
    data /= data.sum(axis=1, keepdims=True)
    P = sp.csr_array((data.ravel(), cols.ravel(), np.arange(0, S * A * k + 1, k)), (S * A, S))
    return mdpkit.MDP(P, rng.normal(size=(S, A)), gamma)


def banded_mdp(S: int, seed: int) -> mdpkit.MDP:
    """Successors within 2 states of each other (a local pattern: the halo is tiny)."""
    rng = np.random.default_rng(seed)
    A = 3
    rows, cols, vals = [], [], []
    for k in range(S * A):
        x = k // A
        ys = np.unique(np.clip(x + rng.integers(-2, 3, size=3), 0, S - 1))
        p = rng.random(ys.size)
        rows += [k] * ys.size
        cols += ys.tolist()
        vals += (p / p.sum()).tolist()
    return mdpkit.MDP(sp.csr_array((vals, (rows, cols)), (S * A, S)), rng.random((S, A)), 0.9)


def models() -> dict[str, mdpkit.MDP]:
    """Build the models every rank count is compared on."""
    return {
        "random": random_mdp(40, 3, 4, 1),
        "random_dense": random_mdp(30, 2, 12, 2, gamma=0.99),
        "banded": banded_mdp(25, 3),
        "lab": worlds.lab("soft_obstacle"),
        "grid": worlds.grid(LAYOUT, gamma=0.97),
    }


def uneven_counts(S: int, size: int) -> list[int]:
    """Block sizes with rank ``size - 1`` holding a single state and the others uneven."""
    if size == 1:
        return [S]
    rest = S - 1
    first = [rest - (size - 2) * (rest // (size - 1))] + [rest // (size - 1)] * (size - 2)
    first[0] += 1
    first[-1] -= 1
    return first + [1] if size > 2 else [rest, 1]


def _save(out: Path, name: str, sol: mdpkit.Solution, part: object) -> None:
    np.savez(
        out / f"{name}.npz",
        V=sol.V,
        Q=sol.Q,
        policy=sol.policy,
        scalars=np.array(
            [sol.iterations, sol.sweeps, sol.residual, sol.error_bound, float(sol.converged)]
        ),
        method=np.array(sol.method),
        exchange=np.array(part.exchange),  # type: ignore[attr-defined]
        bytes_per_sweep=np.array(part.bytes_per_sweep),  # type: ignore[attr-defined]
    )


def agree(out: Path) -> None:
    """Solve every model on every exchange mode and block split; rank 0 saves the answers."""
    from mdpkit import distributed as dist

    comm = dist.world()
    for name, m in models().items():
        for counts_name, counts in (
            ("even", None),
            ("uneven", uneven_counts(m.n_states, comm.size)),
        ):
            block = dist.from_mdp(m, counts=counts)
            for ex in ("auto", "halo", "allgather"):
                part = dist.value_iteration(block, exchange=ex)
                sol = dist.gather_solution(part, comm)
                if sol is not None:
                    _save(out, f"vi-{name}-{counts_name}-{ex}", sol, part)
            part = dist.modified_policy_iteration(block, n_eval=7, tol=1e-10)
            sol = dist.gather_solution(part, comm)
            if sol is not None:
                _save(out, f"mpi-{name}-{counts_name}", sol, part)
    grid_block = dist.from_grid(
        LAYOUT, gamma=0.97, counts=uneven_counts(models()["grid"].n_states, comm.size)
    )
    own = models()["grid"].P[grid_block.start * 5 : grid_block.stop * 5]
    same = abs(grid_block.P - own).max() == 0 and grid_block.P.nnz == own.nnz
    rewards = np.array_equal(grid_block.r, models()["grid"].r[grid_block.start : grid_block.stop])
    if not comm.allreduce(bool(same and rewards), op=dist.mpi().LAND):
        raise AssertionError("from_grid rows differ from worlds.grid rows")
    part = dist.value_iteration(grid_block)
    sol = dist.gather_solution(part, comm)
    if sol is not None:
        _save(out, "vi-from_grid", sol, part)
    shards = dist.from_shards(out / "shards")
    part = dist.value_iteration(shards)
    sol = dist.gather_solution(part, comm)
    if sol is not None:
        _save(out, "vi-shards", sol, part)
    dist.write_solution(part, out / "parts", comm)


def failures(out: Path) -> None:
    """Errors agreed on every rank: each rank records the message it raised."""
    from mdpkit import distributed as dist
    from mdpkit.errors import MDPKitError

    comm = dist.world()
    m = worlds.lab("stochastic")
    A = m.n_actions

    def raising(start: int, stop: int) -> tuple[object, object]:
        if start > 0 and comm.rank == comm.size - 1:
            raise RuntimeError("disk on fire")
        return sp.csr_array(m.P[start * A : stop * A]), m.r[start:stop]

    def leaking(start: int, stop: int) -> tuple[object, object]:
        P = sp.lil_array(m.P[start * A : stop * A])
        if comm.rank == comm.size - 1:
            P[A, :] = P[A, :] * 0.9
        return sp.csr_array(P), m.r[start:stop]

    cases = {
        "raising": lambda: dist.from_rows(raising, m.n_states, A, m.gamma),
        "leaking": lambda: dist.from_rows(leaking, m.n_states, A, m.gamma),
        "too_many_ranks": lambda: dist.from_mdp(worlds.grid([".G"][:1])),
        "bad_tol": lambda: dist.value_iteration(dist.from_mdp(m), tol=0.0),
        "gamma_one": lambda: dist.value_iteration(dist.from_mdp(m.with_gamma(1.0))),
        "foreign": lambda: dist.from_shards(out / "shards"),
    }
    seen = {}
    for name, case in cases.items():
        try:
            case()
            seen[name] = None
        except MDPKitError as exc:
            seen[name] = [type(exc).__name__, str(exc)]
    (out / f"failures-{comm.rank}.json").write_text(json.dumps(seen))


def abort(out: Path) -> None:
    """Fail on one rank in the middle of a solve: every rank must stop (Abort)."""
    from mdpkit import distributed as dist

    block = dist.from_mdp(worlds.grid(LAYOUT, gamma=0.999))

    def boom(info: mdpkit.Progress) -> None:
        if info.iteration == 3:
            raise RuntimeError("callback failed at sweep 3")

    dist.value_iteration(block, callback=boom)
    (out / "not-reached").write_text("the solve went on")


if __name__ == "__main__":
    case, folder = sys.argv[1], Path(sys.argv[2])
    {"agree": agree, "failures": failures, "abort": abort}[case](folder)
