"""The cost of the per-shard SHA-256: hashing speed and its share of ``load_sharded``.

Saves a random sparse model (``S`` states, 4 actions, 3 successors per pair) as 8 shards,
then times, best of ``--repeats``: SHA-256 over every shard file (the one hash pass a read
makes), ``load_sharded`` of the whole folder (hash included), and the hash as a fraction of
that load. The files are read once first, so both timings read from the page cache.

    python benchmarks/shard_hash.py [--states 1000000] [--repeats 3]
"""

from __future__ import annotations

import argparse
import hashlib
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp

import mdpkit
from mdpkit.io import load_sharded, save_sharded


def model(S: int, A: int = 4, k: int = 3, seed: int = 0) -> mdpkit.MDP:
    """A random model with ``k`` successors per state-action pair."""
    rng = np.random.default_rng(seed)
    cols = rng.integers(0, S, size=(S * A, k))
    data = rng.random((S * A, k)) + 0.1
    data /= data.sum(axis=1, keepdims=True)
    P = sp.csr_array((data.ravel(), cols.ravel(), np.arange(0, S * A * k + 1, k)), (S * A, S))
    return mdpkit.MDP(P, rng.normal(size=(S, A)), 0.95)


def best(fn, repeats: int) -> float:  # type: ignore[no-untyped-def]
    """Smallest wall time of ``repeats`` calls."""
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def main() -> None:
    """Print hash speed (MB/s), load time and the hash's share of it."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--states", type=int, default=10**6)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as d:
        folder = save_sharded(model(args.states), Path(d) / "m", 8)
        files = sorted(folder.glob("shard-*.npz"))
        size = sum(f.stat().st_size for f in files)

        def hash_all() -> None:
            for f in files:
                with open(f, "rb") as fh:
                    hashlib.file_digest(fh, "sha256")

        hash_all()
        t_hash = best(hash_all, args.repeats)
        t_load = best(lambda: load_sharded(folder), args.repeats)
    print(f"S = {args.states}, {size / 1e6:.1f} MB of shards")
    print(f"SHA-256: {t_hash:.3f} s, {size / 1e6 / t_hash:.0f} MB/s")
    print(f"load_sharded (hash included): {t_load:.3f} s; the hash is {t_hash / t_load:.1%}")


if __name__ == "__main__":
    main()
