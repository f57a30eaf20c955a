"""Exchange of the value entries a block's sweep reads: a halo, or an all-gather fallback.

Built once from the column pattern of the block's rows. In ``"halo"`` mode the column
indices are renumbered so that the sweep reads one buffer ``[V_local | V_halo]`` of length
``n + h``: a local column ``y`` becomes ``y - start`` and the ``h`` remote columns, sorted
(hence grouped by owner), follow. Each sweep sends every neighbour exactly the entries it
reads (point-to-point ``Isend``/``Irecv`` with the ranks that share columns only, so a grid
world split by columns exchanges its boundary columns). In ``"allgather"`` mode the buffer is
the whole ``(S,)`` vector (own block first, the others after it in rank order), refreshed
by one ``Allgatherv``: cheaper when the block reads
most of the other states, as rows of an unstructured random model do.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mdpkit._typing import FloatArray, IntArray
from mdpkit._validate import choice
from mdpkit.distributed._mpi import mpi

__all__ = ["HALO_FRACTION", "Exchange", "build_exchange"]

#: ``"auto"`` picks the halo while the halos total at most this fraction of an all-gather.
HALO_FRACTION = 0.5
_TAG = 14


class Exchange:
    """The communication plan of one rank (built by :func:`build_exchange`).

    Attributes
    ----------
    mode : str
        ``"halo"`` or ``"allgather"``.
    indices : int array
        The block's CSR column indices renumbered into ``buffer``.
    buffer : (n + h,) or (S,) float array
        What a sweep reads; ``buffer[:n]`` is this rank's block of ``V``.
    n : int
        States of this rank.
    bytes_sent : int
        Bytes this rank sends per exchange (8 per value).
    neighbours : int
        Ranks this rank sends to.
    """

    def __init__(
        self,
        comm: Any,
        mode: str,
        indices: IntArray,
        buffer: FloatArray,
        n: int,
        layout: tuple[IntArray, IntArray] | None,
        sends: list[tuple[int, IntArray, FloatArray]],
        recvs: list[tuple[int, FloatArray]],
    ) -> None:
        self.comm = comm
        self.mode = mode
        self.indices = indices
        self.buffer = buffer
        self.n = n
        self._layout = layout
        self._sends = sends
        self._recvs = recvs
        if mode == "allgather":
            self.bytes_sent = 8 * n * (comm.size - 1)
            self.neighbours = comm.size - 1
        else:
            self.bytes_sent = 8 * sum(int(idx.size) for _, idx, _ in sends)
            self.neighbours = len(sends)

    @property
    def values(self) -> FloatArray:
        """View of the first ``n`` entries of ``buffer``: this rank's block of ``V``."""
        return self.buffer[: self.n]

    def update(self) -> None:
        """Refresh the remote entries of ``buffer`` from their owners' blocks (collective)."""
        MPI = mpi()
        if self.mode == "allgather":
            assert self._layout is not None
            counts, displs = self._layout
            self.comm.Allgatherv(MPI.IN_PLACE, [self.buffer, counts, displs, MPI.DOUBLE])
            return
        requests = [self.comm.Irecv(buf, source=p, tag=_TAG) for p, buf in self._recvs]
        mine = self.values
        for p, idx, buf in self._sends:
            np.take(mine, idx, out=buf)
            requests.append(self.comm.Isend(buf, dest=p, tag=_TAG))
        MPI.Request.Waitall(requests)


def build_exchange(comm: Any, offsets: IntArray, indices: IntArray, mode: str = "auto") -> Exchange:
    """Build the exchange of one rank from its block's column indices (collective).

    Parameters
    ----------
    comm : mpi4py communicator
    offsets : (size + 1,) int array
        Block boundaries (:func:`~mdpkit.distributed.partition.block_offsets`).
    indices : int array
        Global column indices of the block's CSR rows.
    mode : {"auto", "halo", "allgather"}
        ``"auto"`` takes the halo unless the halos of all ranks total more than
        :data:`HALO_FRACTION` of the values an all-gather moves, ``(size - 1) * S``.

    Returns
    -------
    Exchange

    Notes
    -----
    Cost: ``O(nnz log nnz)`` for the column pattern, one ``Alltoall`` of counts and one
    ``Alltoallv`` of the requested indices.
    """
    MPI = mpi()
    mode = choice(mode, "exchange", ("auto", "halo", "allgather"))
    rank, size = comm.rank, comm.size
    start, stop = int(offsets[rank]), int(offsets[rank + 1])
    S, n = int(offsets[-1]), stop - start
    cols = np.unique(indices)
    remote = cols[(cols < start) | (cols >= stop)].astype(np.int64)
    owners = np.searchsorted(offsets, remote, side="right") - 1
    recv_counts = np.bincount(owners, minlength=size).astype(np.int64)
    send_counts = np.empty(size, dtype=np.int64)
    comm.Alltoall(recv_counts, send_counts)
    halo_total = comm.allreduce(int(remote.size))
    if mode == "auto":
        mode = "halo" if halo_total <= HALO_FRACTION * (size - 1) * S else "allgather"
    if mode == "allgather":
        # Own block first, then the others: column y < start sits at n + y, y >= stop at y.
        counts = np.diff(offsets).astype(np.int64)
        displs = np.where(np.arange(size) < rank, n + offsets[:-1], offsets[:-1])
        displs[rank] = 0
        moved = np.where(indices < start, indices + n, indices)
        moved = np.where((indices >= start) & (indices < stop), indices - start, moved)
        dtype = indices.dtype if S < 2**31 else np.int64
        return Exchange(
            comm,
            mode,
            moved.astype(dtype),
            np.zeros(S),
            n,
            (counts, displs.astype(np.int64)),
            [],
            [],
        )
    wanted = np.empty(int(send_counts.sum()), dtype=np.int64)
    recv_displs = np.concatenate(([0], np.cumsum(recv_counts)[:-1]))
    send_displs = np.concatenate(([0], np.cumsum(send_counts)[:-1]))
    comm.Alltoallv(
        [remote, recv_counts, recv_displs, MPI.INT64_T],
        [wanted, send_counts, send_displs, MPI.INT64_T],
    )
    is_local = (indices >= start) & (indices < stop)
    renumbered = np.where(is_local, indices - start, n + np.searchsorted(remote, indices))
    buffer = np.zeros(n + remote.size)
    sends = [
        (
            p,
            wanted[send_displs[p] : send_displs[p] + send_counts[p]] - start,
            np.empty(int(send_counts[p])),
        )
        for p in range(size)
        if send_counts[p] > 0
    ]
    recvs = [
        (p, buffer[n + recv_displs[p] : n + recv_displs[p] + recv_counts[p]])
        for p in range(size)
        if recv_counts[p] > 0
    ]
    idx = renumbered.astype(indices.dtype if S < 2**31 else np.int64)
    return Exchange(comm, mode, idx, buffer, n, None, sends, recvs)
