"""Model builders.

ASCII grid worlds, the lab's worlds, task augmentation, the lab POMDP, Tag and RockSample.
"""

from __future__ import annotations

from mdpkit.worlds.grid import ACTIONS, grid
from mdpkit.worlds.lab import LAB_WORLDS, LAYOUTS, lab
from mdpkit.worlds.lab_pomdp import goal_sensor_pomdp, lab_pomdp
from mdpkit.worlds.rocksample import rocksample
from mdpkit.worlds.sequential import sequential
from mdpkit.worlds.tag import tag

__all__ = [
    "ACTIONS",
    "LAB_WORLDS",
    "LAYOUTS",
    "goal_sensor_pomdp",
    "grid",
    "lab",
    "lab_pomdp",
    "rocksample",
    "sequential",
    "tag",
]
