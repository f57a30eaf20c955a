"""Model files: Cassandra's ``.POMDP`` / ``.MDP`` text format and ``.npz`` archives.

``read_pomdp`` / ``write_pomdp`` and ``read_mdp`` / ``write_mdp`` read and write the
text format of pomdp-solve (see :mod:`mdpkit.io.cassandra` for the rules and choices);
``save`` / ``load`` keep a model exactly, grid geometry included (:mod:`mdpkit.io.npz`);
``save_sharded`` / ``load_sharded`` split a model into per-block files for MPI
(:mod:`mdpkit.io.shard`); ``from_gymnasium`` imports a Gymnasium toy-text environment
(:mod:`mdpkit.io.gym`) and ``from_mdptoolbox`` a pymdptoolbox model (:mod:`mdpkit.io.mdptoolbox`).
"""

from __future__ import annotations

from mdpkit.io.cassandra import (
    format_mdp,
    format_pomdp,
    parse_mdp,
    parse_pomdp,
    read_mdp,
    read_model,
    read_pomdp,
    write_mdp,
    write_pomdp,
)
from mdpkit.io.gym import from_gymnasium
from mdpkit.io.mdptoolbox import from_mdptoolbox
from mdpkit.io.npz import load, save
from mdpkit.io.shard import load_sharded, save_sharded

__all__ = [
    "format_mdp",
    "format_pomdp",
    "from_gymnasium",
    "from_mdptoolbox",
    "load",
    "load_sharded",
    "parse_mdp",
    "parse_pomdp",
    "read_mdp",
    "read_model",
    "read_pomdp",
    "save",
    "save_sharded",
    "write_mdp",
    "write_pomdp",
]
