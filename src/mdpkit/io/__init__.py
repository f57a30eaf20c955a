"""Model files: Cassandra's ``.POMDP`` / ``.MDP`` text format and ``.npz`` archives.

``read_pomdp`` / ``write_pomdp`` and ``read_mdp`` / ``write_mdp`` read and write the
text format of pomdp-solve (see :mod:`mdpkit.io.cassandra` for the rules and choices);
``save`` / ``load`` keep a model exactly, grid geometry included (:mod:`mdpkit.io.npz`);
``save_sharded`` / ``load_sharded`` split a model into per-block files for MPI
(:mod:`mdpkit.io.shard`); ``from_gymnasium`` imports a Gymnasium toy-text environment
(:mod:`mdpkit.io.gym`) and ``from_mdptoolbox`` a pymdptoolbox model (:mod:`mdpkit.io.mdptoolbox`).
``read_pomdpx`` / ``write_pomdpx`` read and write APPL's factored POMDPX XML
(:mod:`mdpkit.io.pomdpx`), and ``read_policy`` / ``write_policy`` SARSOP's alpha-vector
``.policy`` files (:mod:`mdpkit.io.policy`).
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
from mdpkit.io.policy import read_policy, write_policy
from mdpkit.io.pomdpx import (
    format_pomdpx,
    parse_pomdpx,
    read_pomdpx,
    terminal_states,
    write_pomdpx,
)
from mdpkit.io.shard import load_sharded, save_sharded

__all__ = [
    "format_mdp",
    "format_pomdp",
    "format_pomdpx",
    "from_gymnasium",
    "from_mdptoolbox",
    "load",
    "load_sharded",
    "parse_mdp",
    "parse_pomdp",
    "parse_pomdpx",
    "read_mdp",
    "read_model",
    "read_policy",
    "read_pomdp",
    "read_pomdpx",
    "save",
    "save_sharded",
    "terminal_states",
    "write_mdp",
    "write_policy",
    "write_pomdp",
    "write_pomdpx",
]
