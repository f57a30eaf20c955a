"""Contiguous blocks of states, one per rank.

:func:`block_offsets` lives in :mod:`mdpkit._util`, below both :mod:`mdpkit.io` (whose shard
folders split states the same way) and :mod:`mdpkit.distributed`.
"""

from __future__ import annotations

from mdpkit._util import block_offsets

__all__ = ["block_offsets"]
