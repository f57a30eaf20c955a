"""A small ``.npz`` whose members inflate far beyond it is refused before anything inflates.

The archive is built from a raw deflate stream (one steady 1 MiB block repeated), so making a
1 MiB file that inflates to 1 GiB takes about a second and no gigabyte of memory. The load
runs in a child process, which reports its peak memory (``ru_maxrss``) before and after.
"""

from __future__ import annotations

import io
import json
import os
import re
import struct
import subprocess
import sys
import zipfile
import zlib
from pathlib import Path

import numpy as np

import mdpkit
from mdpkit.io import load, save
from mdpkit.io.npz import EXPANSION_ALLOWANCE, MAX_EXPANSION

MIB = 1 << 20


def _npy_header(shape: tuple[int, ...], descr: str = "<f8") -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        buf, {"descr": descr, "fortran_order": False, "shape": shape}
    )
    return buf.getvalue()


def _deflate(raw: bytes) -> tuple[bytes, int, int]:
    c = zlib.compressobj(9, zlib.DEFLATED, -15)
    return c.compress(raw) + c.flush(), zlib.crc32(raw), len(raw)


def _zeros_member(shape: tuple[int, ...]) -> tuple[bytes, int, int]:
    """A raw deflate stream of an ``.npy`` of float64 zeros, its CRC and its size.

    The zeros (a whole number of MiB) are deflated only twice, whatever their size.
    """
    header = _npy_header(shape)
    n_mib = int(np.prod(shape)) * 8 // MIB
    zeros = bytes(MIB)
    c = zlib.compressobj(9, zlib.DEFLATED, -15)
    first = c.compress(header + zeros) + c.flush(zlib.Z_SYNC_FLUSH)
    steady = c.compress(zeros) + c.flush(zlib.Z_SYNC_FLUSH)  # decodes to 1 MiB after zeros
    stream = first + steady * (n_mib - 1) + c.flush(zlib.Z_FINISH)
    crc = zlib.crc32(header)
    for _ in range(n_mib):
        crc = zlib.crc32(zeros, crc)
    return stream, crc, len(header) + n_mib * MIB


def write_zip(path: Path, members: dict[str, tuple[bytes, int, int]]) -> None:
    """A zip of deflated members given as ``name -> (raw deflate stream, crc32, size)``."""
    out, central = bytearray(), bytearray()
    for name, (data, crc, size) in members.items():
        key = name.encode()
        fields = struct.pack("<HHHHHIII", 20, 0, 8, 0, 0x21, crc, len(data), size)
        central += struct.pack("<IH", 0x02014B50, 20) + fields
        central += struct.pack("<HHHHHII", len(key), 0, 0, 0, 0, 0, len(out)) + key
        out += struct.pack("<I", 0x04034B50) + fields + struct.pack("<HH", len(key), 0) + key
        out += data
    n = len(members)
    end = struct.pack("<IHHHHIIH", 0x06054B50, 0, 0, n, n, len(central), len(out), 0)
    path.write_bytes(bytes(out + central + end))


def bomb(path: Path) -> None:
    """A valid-looking model file of about 1 MiB whose ``P_data`` inflates to 1 GiB."""
    save(mdpkit.worlds.lab("stochastic"), path)
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    members = {}
    for key, arr in arrays.items():
        buf = io.BytesIO()
        np.lib.format.write_array(buf, arr)
        members[f"{key}.npy"] = _deflate(buf.getvalue())
    members["P_data.npy"] = _zeros_member((2**27,))  # 1 GiB of float64
    write_zip(path, members)


_CHILD = """
import json, resource, sys
import mdpkit
from mdpkit.errors import MDPKitError

def peak():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024

before = peak()
try:
    mdpkit.io.load(sys.argv[1])
    message = None
except MDPKitError as exc:
    message = str(exc)
print(json.dumps({"message": message, "grew": peak() - before}))
"""


def test_a_1_mib_file_inflating_to_1_gib_is_refused_with_small_peak_memory(tmp_path):  # type: ignore[no-untyped-def]
    """Refused from the declared sizes alone: the child's peak memory grows by under 16 MiB."""
    path = tmp_path / "bomb.npz"
    bomb(path)
    size = path.stat().st_size
    assert size < 1.1 * MIB
    with zipfile.ZipFile(path) as zf:  # it would inflate to 1 GiB
        assert zf.getinfo("P_data.npy").file_size > 1024 * MIB
    env = dict(os.environ, PYTHONWARNINGS="ignore")
    done = subprocess.run(
        [sys.executable, "-c", _CHILD, str(path)], capture_output=True, text=True, env=env
    )
    assert done.returncode == 0, done.stderr[-2000:]
    got = json.loads(done.stdout)
    assert got["message"] is not None
    assert re.search(r"its compressed members expand to 10737\d{5} bytes", got["message"])
    assert f"more than {MAX_EXPANSION} times the file's {size} bytes" in got["message"]
    assert got["grew"] < 16 * MIB, got


def test_a_compressed_model_within_the_budget_loads(tmp_path):  # type: ignore[no-untyped-def]
    """numpy.savez_compressed of a 10,000-state grid world (about 18x smaller) still loads."""
    world = mdpkit.worlds.grid(["." * 100] * 99 + ["." * 99 + "G"], gamma=0.9)
    save(world, tmp_path / "plain.npz")
    with np.load(tmp_path / "plain.npz") as z:
        np.savez_compressed(tmp_path / "small.npz", **{k: z[k] for k in z.files})
    size = (tmp_path / "small.npz").stat().st_size
    assert size * 3 < (tmp_path / "plain.npz").stat().st_size < MAX_EXPANSION * size
    back = load(tmp_path / "small.npz")
    assert back.n_states == world.n_states and abs(back.P - world.P).max() == 0
    assert EXPANSION_ALLOWANCE >= 64 * MIB
