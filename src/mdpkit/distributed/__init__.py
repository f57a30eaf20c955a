"""Distributed planning over MPI (optional: ``pip install 'mdpkit[mpi]'``).

States are split into contiguous blocks, one per rank; each rank builds or reads only its
own rows of ``P`` and ``r`` (a :class:`Block`) from a generator callback (:func:`from_rows`),
a grid description (:func:`from_grid`), a folder written by :func:`mdpkit.io.save_sharded`
(:func:`from_shards`) or an in-memory model (:func:`from_mdp`). The solvers
(:func:`value_iteration`, :func:`modified_policy_iteration`, :func:`solve`) run the
single-process kernels and stopping rule on each block, exchanging only the values a sweep
reads, and return each rank's part (:class:`BlockSolution`); :func:`gather_solution`
assembles the :class:`~mdpkit.Solution` on rank 0 and :func:`write_solution` writes one file
per rank instead.

mpi4py is imported on first use, with an install hint when it is missing. Run a script
under ``mpiexec -n N python script.py``, or the command line
``mpiexec -n N mdpkit solve MODEL --distributed``.

Examples
--------
>>> from mdpkit import worlds
>>> from mdpkit.distributed import from_grid, gather_solution, value_iteration
>>> block = from_grid(worlds.LAYOUTS["stochastic"])
>>> sol = gather_solution(value_iteration(block), block.comm)
>>> sol is None or int(sol.policy[15]) == 4
True
"""

from __future__ import annotations

from mdpkit.distributed._mpi import INSTALL_HINT, mpi, world
from mdpkit.distributed.block import Block, from_mdp, from_rows, from_shards
from mdpkit.distributed.grid import from_grid, read_grid_description
from mdpkit.distributed.guard import abort_on_error, collective
from mdpkit.distributed.partition import block_offsets
from mdpkit.distributed.result import (
    BlockSolution,
    gather_solution,
    read_solution,
    write_solution,
)
from mdpkit.distributed.solvers import modified_policy_iteration, solve, value_iteration

__all__ = [
    "INSTALL_HINT",
    "Block",
    "BlockSolution",
    "abort_on_error",
    "block_offsets",
    "collective",
    "from_grid",
    "from_mdp",
    "from_rows",
    "from_shards",
    "gather_solution",
    "modified_policy_iteration",
    "mpi",
    "read_grid_description",
    "read_solution",
    "solve",
    "value_iteration",
    "world",
    "write_solution",
]
