"""Reader and writer for Cassandra's ``.POMDP`` / ``.MDP`` text format (``CASSANDRA.md``).

The reader follows the reference parser (pomdp-solve's ``scanner.l`` / ``parser.y``):
names or 0-based indices, ``*`` wildcards, ``uniform`` / ``identity`` / ``reset``,
every matrix form, every ``start`` form, and "the last entry wins", entry by entry.
Choices where the reference is silent or where mdpkit differs:

- **Errors** are :class:`~mdpkit.errors.ParseError` raised at the first problem, worded
  ``{path}:{line}:{column}: expected X, got 'Y'`` with the path exactly as passed by the
  caller (``<string>`` for :func:`parse_pomdp` / :func:`parse_mdp`), 1-based line and
  column of the offending token (a tab is one column). Problems found once the whole file
  is read name the entry instead, with the line of the last entry that touched it:
  ``tiger.POMDP:14: T[listen, tiger-left, :] sums to 0.9, expected 1 (tolerance 1e-05)``.
- **Rows** of ``T`` and ``O`` and the ``start`` vector must sum to 1 within
  :data:`ROW_TOL` = 1e-5 (the reference's ``EPSILON``); they are then divided by their sum,
  so the model meets :data:`mdpkit.model.ROW_SUM_TOL`.
- **Rewards** become the expected immediate reward the reference solver uses,
  ``r[s, a] = sum_s' T(s'|s,a) sum_o O(o|s',a) R(a,s,s',o)`` for a POMDP and
  ``r[s, a] = sum_s' T(s'|s,a) R(a,s,s')`` for an MDP, computed from the normalised ``T``
  and ``O``. ``R`` entries form an ordered list; for each ``(a, s, s', o)`` the newest
  entry covering it wins, and every number written counts, zeros of matrix forms included
  (the list scan of pomdp-solve's ``imm-reward.c``; its faster decision-tree lookup skips
  the zeros of the ``R`` matrix forms, ``R: a : s <matrix>`` and the MDP's ``R: a
  <matrix>``, so the two differ only where such a zero follows an earlier non-zero entry
  for the same cell).
  ``values: cost`` negates the rewards, so a model always maximises reward.
- **Start.** :func:`read_pomdp` keeps the start belief (uniform when absent).
  :class:`~mdpkit.MDP` has no start field, so :func:`read_mdp` uses an MDP file's
  ``start: <state>`` only for ``reset`` rows and then drops it.
- Not in the reference (which reports these later, differently, or not at all): ``O:``
  entries in an MDP file and the 4-field ``R:`` form there are rejected at their token;
  ``*`` is rejected in ``start include/exclude`` lists; a second ``states:``,
  ``actions:`` or ``observations:`` line is an error (repeated ``discount:`` and
  ``values:`` lines: the last wins); a number too large for a float is an error.
- **Size limits** guard against files that describe enormous models: at most
  :data:`MAX_ROWS` rows ``(s, a)`` and at most :data:`MAX_ENTRIES` stored transition
  probabilities, observation probabilities (``S * A * Z``, dense) or reward cells.

The expected reward is evaluated only on the cells that carry weight: the
``(a, s, s', o)`` with ``T(s'|s,a) > 0`` and ``O(o|s',a) > 0`` (only ``(a, s, s')`` when no
entry depends on ``o``). Cells are sorted by ``(a, s)`` so that each entry visits only the
cells it covers (entries with a fixed ``s'`` and ``s = *`` use a second index sorted by
``(a, s')``); the cost is the number of covered cells summed over the entries, and the
memory is one float per cell, never a dense ``A x S x S x Z`` array.

A file is read in blocks of lines (:class:`_FileSource`), never held whole; the entries of
runs of simple ``T`` lines go to arrays sized by the runs' lines, and the model's CSR is
written in place from them and handed to ``MDP._adopt`` without a
copy. Reading the 153 MiB file ``write_mdp`` makes of a 505 x 505 grid peaks at about 2.7
times the model's arrays (``benchmarks/bench_loaders.py --cases big``). Blocks of ``T`` lines
without comments are cut at blanks and colons (:func:`mdpkit.io._lexer.t_fields`), which
makes no tuple per line, so the garbage collector does not run during the conversion.
"""

from __future__ import annotations

import contextlib
import os
import re
import stat
from array import array
from bisect import bisect_right
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO, cast

import numpy as np
import scipy.sparse as sp

from mdpkit._util import atomic_write_text, open_input
from mdpkit._validate import text as check_text
from mdpkit.errors import ParseError, ValidationError
from mdpkit.io import _lexer
from mdpkit.io._lexer import RESERVED, show
from mdpkit.model import MDP, POMDP

__all__ = [
    "MAX_ENTRIES",
    "MAX_ROWS",
    "ROW_TOL",
    "format_mdp",
    "format_pomdp",
    "parse_mdp",
    "parse_pomdp",
    "read_mdp",
    "read_model",
    "read_pomdp",
    "write_mdp",
    "write_pomdp",
]

#: Tolerance on every row sum of ``T`` and ``O`` and on ``start`` (pomdp-solve's ``EPSILON``).
ROW_TOL = 1e-5
#: Largest number of rows ``S * A`` a file may describe.
MAX_ROWS = 2**23
#: Largest number of stored probabilities (``T`` non-zeros, ``S * A * Z``) or reward cells.
MAX_ENTRIES = 2**24

_PREAMBLE = ("discount", "values", "states", "actions", "observations")
_NUMBER = ("int", "float")
_IDENT = re.compile(r"[A-Za-z][A-Za-z0-9_\-]*\Z")


#: Fewest lines that make a run converted in bulk (see :mod:`mdpkit.io._lexer`); a count
#: above every run's reads each line token by token.
_MIN_RUN = _lexer.MIN_RUN
#: Characters of a file read (and of a run converted) at a time: the fields of a block's
#: lines become Python objects for a moment (several bytes per character), so blocks are
#: kept small.
_RUN_CHUNK = 1 << 19
#: Cells of ``T`` weighted at a time when the rewards are summed: a few MB of temporaries.
_REWARD_SLICE = 1 << 18
#: Largest text (outside runs), in characters, whose entries' lines are worked out before
#: the model is built so that the file's text can be freed first.
_TEXT_LINES = 1 << 24


@dataclass(slots=True)
class _Piece:
    """A stretch of the file, from token ``local`` and line ``line``.

    Kinds: ``"text"`` (tokenised), a run (``"T"``, ``"R3"``, ``"R4"``, ``"O4"``, ``"OZ"``:
    one placeholder token) or ``"eof"``.
    """

    local: int
    kind: str
    start: int
    end: int
    line: int


class _Source:
    """The text of a file, read a range at a time (``str``, or ``bytes`` decoded piece by piece).

    This class holds the whole text in memory (a string given to :func:`parse_mdp`, or the
    bytes of a file that cannot be read by ranges); :class:`_FileSource` reads a file's
    ranges as they are needed. The parser only asks for ranges: blocks of about
    :data:`_RUN_CHUNK` characters that end at a line break (:meth:`blocks`), the text of a
    piece, or the line around an offset, so a big file's bytes are never all in memory.
    """

    def __init__(self, data: str | bytes) -> None:
        self.data = data
        self.size = len(data)
        self.nl: Any = b"\n" if isinstance(data, bytes) else "\n"

    def read(self, start: int, end: int) -> Any:
        """``data[start:end]`` (``str`` or ``bytes``)."""
        return self.data[start:end]

    def text(self, start: int, end: int) -> str:
        part = self.read(start, end)
        return part.decode("utf-8", "replace") if isinstance(part, bytes) else part

    def blocks(self, start: int, end: int, size: int = 0) -> Iterator[tuple[int, Any]]:
        """``(offset, data[offset:stop])`` for consecutive blocks of ``start..end``.

        Each block holds about ``size`` characters (:data:`_RUN_CHUNK` by default) and ends
        just after a line break (the last one at ``end``); a longer line is one block.
        """
        size = size or _RUN_CHUNK
        pos = start
        while pos < end:
            stop = min(pos + size, end)
            buf = self.read(pos, stop)
            if stop < end:
                cut = buf.rfind(self.nl) + 1
                if cut:
                    buf = buf[:cut]
                else:  # a line longer than a block: take all of it
                    buf = self.read(pos, min(self.line_end(stop), end))
            yield pos, buf
            pos += len(buf)

    def stretches(self, min_run: int) -> Iterator[tuple[str, int, int, int]]:
        """``(kind, start, end, lines)`` of every run of at least ``min_run`` lines, in order.

        The text is scanned block by block; a run split by the end of a block is joined up.
        """
        held: list[Any] = []
        for base, buf in self.blocks(0, self.size):
            for kind, start, end, lines in _lexer.stretches(buf):
                if held and held[0] == kind and held[2] == base + start:
                    held[2], held[3] = base + end, held[3] + lines
                    continue
                if held and held[3] >= min_run:
                    yield held[0], held[1], held[2], held[3]
                held = [kind, base + start, base + end, lines]
        if held and held[3] >= min_run:
            yield held[0], held[1], held[2], held[3]

    def line_end(self, start: int) -> int:
        """Offset just past the end of the line that starts at (or runs through) ``start``."""
        pos = start
        while pos < self.size:
            k = self.read(pos, pos + 65536).find(self.nl)
            if k >= 0:
                return pos + int(k) + 1
            pos += 65536
        return self.size

    def last_line_start(self) -> int:
        end = self.size
        while end > 0:
            lo = max(0, end - 65536)
            k = self.read(lo, end).rfind(self.nl)
            if k >= 0:
                return lo + int(k) + 1
            end = lo
        return 0


class _FileSource(_Source):
    """A regular file read by ranges (``seek`` and ``read``), its size fixed when it is opened.

    A file that shrinks while it is read is an error, not a short read.
    """

    def __init__(self, file: BinaryIO, size: int, filename: str) -> None:
        self.file, self.size, self.filename = file, size, filename
        self.nl = b"\n"

    def read(self, start: int, end: int) -> bytes:
        end = min(end, self.size)
        if end <= start:
            return b""
        try:
            self.file.seek(start)
            buf = self.file.read(end - start)
        except OSError as exc:
            raise ParseError(f"{self.filename}: cannot read the file ({exc.strerror})") from None
        if len(buf) != end - start:
            raise ParseError(
                f"{self.filename}: the file changed while it was read (it had {self.size} bytes)"
            )
        return buf


@contextlib.contextmanager
def _open(path: str | os.PathLike[str]) -> Iterator[_Source]:
    """The file at ``path`` as a source, read by ranges while the ``with`` block runs.

    A file that is not a regular one (a pipe, a device) is read whole first.
    """
    file, name = open_input(path)
    with file:
        try:
            info = os.fstat(file.fileno())
            if stat.S_ISREG(info.st_mode) and file.seekable():
                source: _Source = _FileSource(file, info.st_size, name)
            else:
                source = _Source(file.read())
        except OSError as exc:
            raise ParseError(f"{name}: cannot read the file ({exc.strerror})") from None
        yield source


def _line_col(text: str, offset: int, line: int) -> tuple[int, int]:
    """``(line, column)`` of ``offset`` in ``text``, a piece that starts ``line``."""
    return line + text.count("\n", 0, offset), offset - text.rfind("\n", 0, offset)


def _after_lines(block: Any, k: int, nl: Any) -> int:
    """Offset in ``block`` just past its ``k``-th line break (0 for ``k = 0``)."""
    pos = 0
    for _ in range(k):
        pos = block.find(nl, pos) + 1
    return pos


class _Refs(dict):  # type: ignore[type-arg]
    """Word of a run (``str`` or ``bytes``) -> index, -1 for ``*`` (if allowed), -2 if invalid."""

    def __init__(self, names: dict[str, int], n: int, wildcard: bool) -> None:
        super().__init__()
        self.names, self.n, self.wildcard = names, n, wildcard

    def __missing__(self, word: str | bytes) -> int:
        text = word.decode("ascii") if isinstance(word, bytes) else word
        if text == "*":
            index = -1 if self.wildcard else -2
        elif text[0].isdigit():
            index = _int(text)
            index = index if index < self.n else -2
        else:
            index = self.names.get(text, -2)
        self[word] = index
        return index


def _last_of_each(keys: np.ndarray) -> np.ndarray:
    """Indices of the last occurrence of each distinct value of ``keys``."""
    if keys.size == 0:
        return np.zeros(0, dtype=np.int64)
    if keys.size < 2 or bool((keys[1:] >= keys[:-1]).all()):
        return np.flatnonzero(np.r_[keys[1:] != keys[:-1], True])
    order = np.argsort(keys, kind="stable")
    k = keys[order]
    out: np.ndarray = order[np.r_[k[1:] != k[:-1], True]]
    return out


def _int(text: str) -> int:
    """An ``INT`` token's value; very long ones (beyond any valid size) saturate."""
    return int(text) if len(text) < 19 else 10**18


# --------------------------------------------------------------------------- transitions
class _Transitions:
    """``T`` while it is read: whole-row templates per row ``a*S + s``, then single entries.

    A row form, a matrix form, ``uniform``, ``identity`` or ``reset`` replaces whole rows
    (stored once as a template shared by those rows); ``T: a : s : s' p`` overrides one
    entry (runs of such lines arrive as blocks of arrays). Each write carries a sequence
    number, so the newest write wins at :meth:`resolve`.
    """

    def __init__(self, n_actions: int, n_states: int, reserve: int = 0) -> None:
        n = n_actions * n_states
        self.S = n_states
        self.n = n
        # Allocated with the first whole-row write (many files have none).
        self.template: np.ndarray | None = None
        self.template_seq = np.zeros(0, dtype=np.int64)
        self.row_size = np.zeros(0, dtype=np.int64)
        self.templates: list[tuple[str, Any]] = []
        # Token index + 1 of the last entry of each row, minus its line for entries of a run,
        # 0 if none.
        self.tag = np.zeros(n, dtype=np.int64)
        self.cells: list[tuple[Any, Any, Any, int]] = []
        self.single_rows = array("q")
        self.single_cols = array("q")
        self.single_vals = array("d")
        self.single_seqs = array("q")
        # Entries of runs, block after block, in arrays of ``reserve`` entries (the lines of the
        # file's runs: pages never written take no memory), grown if needed; a block is
        # ``(offset, size, sequence number of its first entry)``.
        self.run_rows = np.empty(reserve, dtype=np.int32)
        self.run_cols = np.empty(reserve, dtype=np.int32)
        self.run_vals = np.empty(reserve, dtype=np.float64)
        self.n_run = 0
        self.blocks: list[tuple[int, int, int]] = []
        self.n_cells = 0
        self.size = 0
        self.seq = 0

    def set_rows(self, rows: np.ndarray, kind: str, payload: Any, tag: int) -> int:
        """Give ``rows`` a new template; return the number of entries now stored."""
        S = self.S
        if self.template is None:
            self.template = np.full(self.n, -1, dtype=np.int64)
            self.template_seq = np.full(self.n, -1, dtype=np.int64)
            self.row_size = np.zeros(self.n, dtype=np.int64)
        if kind == "uniform":
            per_row = np.full(rows.size, S, dtype=np.int64)
        elif kind == "identity":
            per_row = np.ones(rows.size, dtype=np.int64)
        elif kind == "row":
            per_row = np.full(rows.size, np.count_nonzero(payload), dtype=np.int64)
        else:
            per_row = np.count_nonzero(payload, axis=1)[rows % S]
        self.size += int(per_row.sum()) - int(self.row_size[rows].sum())
        self.row_size[rows] = per_row
        self.templates.append((kind, payload))
        self.template[rows] = len(self.templates) - 1
        self.template_seq[rows] = self.seq
        self.tag[rows] = tag
        self.seq += 1
        return self.size + self.n_cells

    def set_cells(self, rows: Any, cols: Any, value: float, tag: int) -> int:
        """Set ``T`` at every (row, column) pair of ``rows x cols`` (ints or index arrays)."""
        if isinstance(rows, int) and isinstance(cols, int):
            self.single_rows.append(rows)
            self.single_cols.append(cols)
            self.single_vals.append(value)
            self.single_seqs.append(self.seq)
            self.n_cells += 1
        else:
            r = np.repeat(np.atleast_1d(rows), np.size(cols))
            c = np.tile(np.atleast_1d(cols), np.size(rows))
            self.cells.append((r, c, value, self.seq))
            self.n_cells += r.size
        self.tag[rows] = tag
        self.seq += 1
        return self.size + self.n_cells

    def set_block(self, rows: np.ndarray, cols: np.ndarray, vals: np.ndarray, tags: Any) -> None:
        """``set_cells(rows[k], cols[k], vals[k], tags[k])`` for each ``k`` in turn."""
        lo, n = self.n_run, rows.size
        if lo + n > self.run_vals.size:
            size = max(lo + n, 2 * self.run_vals.size)
            for name in ("run_rows", "run_cols", "run_vals"):
                old = getattr(self, name)
                new = np.empty(size, dtype=old.dtype)
                new[:lo] = old[:lo]
                setattr(self, name, new)
        self.run_rows[lo : lo + n] = rows
        self.run_cols[lo : lo + n] = cols
        self.run_vals[lo : lo + n] = vals
        self.blocks.append((lo, n, self.seq))
        self.n_run += n
        last = _last_of_each(rows)
        self.tag[rows[last]] = tags[last]
        self.seq += n
        self.n_cells += n

    def _runs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The entries of runs (rows, columns, values), handed over: ``self`` lets go of them."""
        n = self.n_run
        out = self.run_rows[:n], self.run_cols[:n], self.run_vals[:n]
        self.run_rows = self.run_cols = np.empty(0, dtype=np.int32)
        self.run_vals = np.empty(0)
        return out

    def _increasing(self, rows: np.ndarray, cols: np.ndarray) -> bool:
        """Whether the keys ``rows * S + cols`` strictly increase (so no entry repeats)."""
        step = 1 << 20
        for lo in range(0, rows.size, step):
            key = rows[lo : lo + step + 1].astype(np.int64) * self.S + cols[lo : lo + step + 1]
            if bool((key[1:] <= key[:-1]).any()):
                return False
        return True

    def resolve(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Non-zero entries ``(row, column, value)`` sorted by row, then column (called once).

        The arrays may be the store's own (they are handed over, the caller may change them).
        """
        S = self.S
        if self.blocks and self.template is None and not self.single_rows and not self.cells:
            # Only runs of single entries (the form write_mdp emits): no template to compare
            # with, and when each entry sets a new cell in order, nothing to sort.
            rows, cols, vals = self._runs()
            if not self._increasing(rows, cols):
                last = _last_of_each(rows.astype(np.int64) * S + cols)
                rows, cols, vals = rows[last], cols[last], vals[last]
            nz = vals != 0.0
            if not nz.all():
                rows, cols, vals = rows[nz], cols[nz], vals[nz]
            return rows, cols, vals
        parts: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        template = self.template
        live = np.zeros(0, dtype=np.int64) if template is None else np.flatnonzero(template >= 0)
        if template is not None and live.size:
            order = live[np.argsort(template[live], kind="stable")]
            tids = template[order]
            cuts = np.flatnonzero(np.diff(tids)) + 1
            for group, tid in zip(np.split(order, cuts), tids[np.r_[0, cuts]], strict=True):
                kind, payload = self.templates[int(tid)]
                if kind == "uniform":
                    r = np.repeat(group, S)
                    c = np.tile(np.arange(S), group.size)
                    v = np.full(r.size, 1.0 / S)
                elif kind == "identity":
                    r, c, v = group, group % S, np.ones(group.size)
                elif kind == "row":
                    nz = np.flatnonzero(payload)
                    r = np.repeat(group, nz.size)
                    c = np.tile(nz, group.size)
                    v = np.tile(payload[nz], group.size)
                else:
                    sub = payload[group % S]
                    ri, c = np.nonzero(sub)
                    r, v = group[ri], sub[ri, c]
                parts.append((r, c, v, np.full(r.size, -1, dtype=np.int64)))
        if self.single_rows:
            parts.append(
                tuple(  # type: ignore[arg-type]
                    np.frombuffer(buf, dtype=dt)
                    for buf, dt in (
                        (self.single_rows, np.int64),
                        (self.single_cols, np.int64),
                        (self.single_vals, np.float64),
                        (self.single_seqs, np.int64),
                    )
                )
            )
        for cell_rows, cell_cols, value, seq in self.cells:
            n = cell_rows.size
            parts.append((cell_rows, cell_cols, np.full(n, value), np.full(n, seq)))
        run_rows, run_cols, run_vals = self._runs()
        for lo, n, seq in self.blocks:
            hi = lo + n
            seqs = seq + np.arange(n, dtype=np.int64)
            parts.append((run_rows[lo:hi], run_cols[lo:hi], run_vals[lo:hi], seqs))
        if not parts:
            empty = np.zeros(0, dtype=np.int64)
            return empty, empty, np.zeros(0)
        rows = np.concatenate([p[0] for p in parts]).astype(np.int64)
        cols = np.concatenate([p[1] for p in parts]).astype(np.int64)
        vals = np.concatenate([p[2] for p in parts]).astype(np.float64)
        seqs = np.concatenate([p[3] for p in parts]).astype(np.int64)
        if template is not None:
            keep = (seqs < 0) | (seqs > self.template_seq[rows])
            rows, cols, vals, seqs = rows[keep], cols[keep], vals[keep], seqs[keep]
        key = rows * S + cols
        order = np.lexsort((seqs, key))
        k = key[order]
        last = order[np.r_[k[1:] != k[:-1], True]] if k.size else order
        rows, cols, vals = rows[last], cols[last], vals[last]
        nz = vals != 0.0
        return rows[nz], cols[nz], vals[nz]


# --------------------------------------------------------------------------------- parser
class _Parser:
    """Recursive descent over the token list, one token of look-ahead (the grammar is LL(1)).

    Tokens are referred to by their index ``j`` in ``kinds`` / ``texts``; a position is
    only worked out (from the text) for an error message.
    """

    def __init__(self, data: str | bytes | _Source, filename: str, want: str | None) -> None:
        self.f = filename
        self.want = want
        src = data if isinstance(data, _Source) else _Source(data)
        self.src: _Source | None = src
        self.kind_of = _lexer.new_kinds()
        self.kinds: list[str] = []
        self.texts: list[str] = []
        self.pieces: list[_Piece] = []
        line = 1
        pos = 0
        self.t_run_lines = 0  # lines of 'T' runs: room reserved for their entries
        for kind, start, end, lines in src.stretches(_MIN_RUN):
            if start > pos:
                line = self._add_text(pos, start, line)
            self.pieces.append(_Piece(len(self.kinds), kind, start, end, line))
            self.kinds.append("kw")  # stands for the run's first token, 'T' or 'R'
            self.texts.append(kind[0])
            line += lines
            pos = end
            if kind == "T":
                self.t_run_lines += lines
        if pos < src.size or not self.pieces:
            line = self._add_text(pos, src.size, line)
        last = src.last_line_start()
        self.pieces.append(_Piece(len(self.kinds), "eof", last, src.size, line))
        self.kinds.append("eof")
        self.texts.append("end of file")
        self._index_pieces()
        self.i = 0

    def _add_text(self, start: int, end: int, line: int) -> int:
        """Tokenise ``data[start:end]`` as a text piece; return the line after it."""
        src = cast(_Source, self.src)
        text = src.text(start, end)
        kinds, words = _lexer.split(text, self.kind_of)
        if "bad" in kinds:
            k = kinds.index("bad")
            offset = _lexer.locate(text, k)
            hint = ""
            if words[k] == "." and text[offset + 1 : offset + 2].isdigit():
                hint = " (a number needs a digit before its point: write 0.5, not .5)"
            line_, col = _line_col(text, offset, line)
            raise ParseError(
                f"{self.f}:{line_}:{col}: expected a number, a name, ':', '*', '+', '-' or "
                f"a '#' comment{hint}, got {show(words[k])}"
            )
        self.pieces.append(_Piece(len(self.kinds), "text", start, end, line))
        self.kinds += kinds
        self.texts += words
        return line + text.count("\n")

    def _index_pieces(self) -> None:
        self.starts = [p.local for p in self.pieces]
        self.runs = {p.local: p for p in self.pieces if p.kind in _lexer.LINES}

    # ---------------------------------------------------------------- token helpers
    def take(self) -> int:
        j = self.i
        if self.kinds[j] != "eof":
            self.i += 1
        return j

    def position(self, j: int) -> tuple[int, int]:
        """1-based ``(line, column)`` of token ``j`` (a tab counts as one column)."""
        piece = self.pieces[bisect_right(self.starts, j) - 1]
        src = cast(_Source, self.src)
        if piece.kind in _lexer.LINES:  # a run's placeholder: its first token
            text = src.text(piece.start, src.line_end(piece.start))
            return _line_col(text, _lexer.locate(text, 0), piece.line)
        text = src.text(piece.start, piece.end)
        offset = _lexer.locate(text, j - piece.local) if piece.kind == "text" else len(text)
        return _line_col(text, offset, piece.line)

    def line(self, j: int) -> int:
        return self.position(j)[0]

    def tag_line(self, tag: int) -> int:
        """Line of an entry's tag: its first token + 1, or minus its line (entries of a run)."""
        return self.line(tag - 1) if tag > 0 else -tag

    def fail(self, j: int, expected: str, got: str | None = None) -> ParseError:
        line, col = self.position(j)
        if got is None:
            got = "end of file" if self.kinds[j] == "eof" else show(self.texts[j])
        return ParseError(f"{self.f}:{line}:{col}: expected {expected}, got {got}")

    # ------------------------------------------------------------------------- runs
    def run(self, j: int, piece: _Piece) -> None:
        """Apply the run whose placeholder is token ``j``, exactly as token by token.

        A chunk's lines are converted at once; the first line the bulk path cannot take as
        it is (an unknown name, an index out of range, a probability above 1, a number too
        large, the entry limit reached, or an ``R`` form of the other kind of file) and all
        after it are handed back as text, so the token-by-token parser reads them (and
        reports the error there, with its line and column).
        """
        if piece.kind == "T":
            rest = self._t_run(piece)
        elif piece.kind in ("O4", "OZ"):
            rest = self._o_run(piece) if self.pomdp else (piece.start, piece.line)
        elif (piece.kind == "R4") == self.pomdp:
            rest = self._r_run(piece)
        else:
            rest = piece.start, piece.line
        if rest is not None:
            self._unfold(j, piece, *rest)
        elif piece.kind in ("R3", "OZ") and self.kinds[self.i] in (*_NUMBER, "+", "-"):
            what = "R entry (1" if piece.kind == "R3" else f"O row ({self.sizes['observation']}"
            raise self.fail(self.i, f"the end of this {what} entries)")

    def _indices(self, words: Sequence[Any], kind: str, wildcard: bool) -> np.ndarray:
        """Index of each word (a name, an index or ``*``): -1 for ``*``, -2 if invalid."""
        n = len(words)
        try:
            out = np.fromiter(map(int, words), np.int64, n)
        except (ValueError, OverflowError):  # names, '*' or a huge index
            key = (kind, wildcard)
            if key not in self.refs:
                self.refs[key] = _Refs(self.names[kind], self.sizes[kind], wildcard)
            return np.fromiter(map(self.refs[key].__getitem__, words), np.int64, n)
        out[out >= self.sizes[kind]] = -2
        return out

    def _t_run(self, piece: _Piece) -> tuple[int, int] | None:
        src = cast(_Source, self.src)
        S, T = self.sizes["state"], self.T
        line = piece.line
        for start, block in src.blocks(piece.start, piece.end):
            fields = _lexer.t_fields(block)
            if fields is None:  # not expected: read the lines as text
                return start, line
            a, s, s2, p = fields
            n = len(p)
            ai = self._indices(a, "action", False)
            si = self._indices(s, "state", False)
            ni = self._indices(s2, "state", False)
            pv = np.fromiter(map(float, p), np.float64, n)
            ok = (ai >= 0) & (si >= 0) & (ni >= 0) & (pv <= 1.0)
            good = n if ok.all() else int(np.argmin(ok))
            good = min(good, MAX_ENTRIES - T.size - T.n_cells)
            if good:
                rows = ai[:good] * S + si[:good]
                T.set_block(rows, ni[:good], pv[:good], -(line + np.arange(good)))
            if good < n:
                return start + _after_lines(block, good, src.nl), line + good
            line += n
        return None

    def _o_run(self, piece: _Piece) -> tuple[int, int] | None:
        """``O: a : s' : o p`` (``"O4"``) or ``O: a : s' p_1 .. p_Z`` (``"OZ"``) lines in bulk.

        A row of another length than ``Z`` is handed back as text, like any line the bulk
        path cannot take (the token-by-token parser then reports it).
        """
        src = cast(_Source, self.src)
        Z = self.sizes["observation"]
        line = piece.line
        for start, block in src.blocks(piece.start, piece.end):
            found = _lexer.line_pattern(piece.kind, block).findall(block)
            n = len(found)
            if n != block.count(src.nl):
                return start, line
            fields = list(zip(*found, strict=True))
            ai = self._indices(fields[0], "action", False)
            si = self._indices(fields[1], "state", False)
            ok = (ai >= 0) & (si >= 0)
            if piece.kind == "O4":
                oi = self._indices(fields[2], "observation", False)
                pv = np.fromiter(map(float, fields[3]), np.float64, n)
                ok &= (oi >= 0) & (pv <= 1.0)
            else:
                ok &= np.fromiter((len(row.split()) for row in fields[2]), np.int64, n) == Z
                whole = n if ok.all() else int(np.argmin(ok))
                words = block[:0].join(fields[2][:whole]).split()
                pv = np.fromiter(map(float, words), np.float64, whole * Z).reshape(whole, Z)
                ok[:whole] &= (pv <= 1.0).all(axis=1)
            good = n if ok.all() else int(np.argmin(ok))
            if good:
                a, s = ai[:good], si[:good]
                if piece.kind == "O4":
                    self.O[a, s, oi[:good]] = pv[:good]  # repeated cells: the last line wins
                else:
                    self.O[a, s] = pv[:good]
                self.O_token[a, s] = -(line + np.arange(good))
            if good < n:
                return start + _after_lines(block, good, src.nl), line + good
            line += n
        return None

    def _r_run(self, piece: _Piece) -> tuple[int, int] | None:
        src = cast(_Source, self.src)
        four = piece.kind == "R4"
        line = piece.line
        for start, block in src.blocks(piece.start, piece.end):
            found = _lexer.line_pattern(piece.kind, block).findall(block)
            n = len(found)
            if n != block.count(src.nl):
                return start, line
            minus: Any = b"-" if isinstance(block, bytes) else "-"
            fields = list(zip(*found, strict=True))
            ai = self._indices(fields[0], "action", False)
            si = self._indices(fields[1], "state", False)
            ni = self._indices(fields[2], "state", True)
            oi = self._indices(fields[3], "observation", True) if four else None
            v = np.fromiter(map(float, fields[-1]), np.float64, n)
            neg = np.array(fields[-2]) == minus
            ok = (ai >= 0) & (si >= 0) & (ni >= -1) & np.isfinite(v)
            if oi is not None:
                ok &= oi >= -1
            good = n if ok.all() else int(np.argmin(ok))
            if good:
                o = None if oi is None or not (oi[:good] >= 0).any() else oi[:good]
                value = np.where(neg[:good], -1.0, 1.0) * v[:good] + 0.0
                self.rewards.append(("block", ai[:good], si[:good], ni[:good], o, value))
            if good < n:
                return start + _after_lines(block, good, src.nl), line + good
            line += n
        return None

    def _unfold(self, j: int, piece: _Piece, start: int, line: int) -> None:
        """Replace the placeholder ``j`` of ``piece`` by the tokens of its text from ``start``."""
        src = cast(_Source, self.src)
        kinds, words = _lexer.split(src.text(start, piece.end), self.kind_of)
        self.kinds[j : j + 1] = kinds
        self.texts[j : j + 1] = words
        k = self.pieces.index(piece)
        for later in self.pieces[k + 1 :]:
            later.local += len(kinds) - 1
        self.pieces[k] = _Piece(j, "text", start, piece.end, line)
        self._index_pieces()
        self.i = j

    def _tags_to_lines(self) -> bool:
        """Turn every tag that names a token into minus its line, if the text is small.

        Then nothing needs the file's text any more, and it can be freed before the model
        is built. Returns whether that was done.
        """
        text_size = sum(p.end - p.start for p in self.pieces if p.kind == "text")
        if text_size > _TEXT_LINES:
            return False
        tag_arrays = [self.T.tag] + ([self.O_token.reshape(-1)] if self.pomdp else [])
        src = cast(_Source, self.src)
        for tags in tag_arrays:
            where = np.flatnonzero(tags > 0)
            if not where.size:
                continue
            tokens = tags[where] - 1
            lines = np.zeros(tokens.size, dtype=np.int64)
            piece_of = np.searchsorted(np.asarray(self.starts), tokens, side="right") - 1
            for k in np.unique(piece_of).tolist():
                piece = self.pieces[k]
                mine = piece_of == k
                text = src.text(piece.start, piece.end)
                offsets = np.array(
                    [m.start() for m in _lexer.token_matches(text)] + [len(text)], dtype=np.int64
                )
                breaks = np.array([m.start() for m in re.finditer("\n", text)], dtype=np.int64)
                at = offsets[np.minimum(tokens[mine] - piece.local, offsets.size - 1)]
                lines[mine] = piece.line + np.searchsorted(breaks, at)
            tags[where] = -lines
        return True

    def is_kw(self, j: int, *words: str) -> bool:
        return self.kinds[j] == "kw" and self.texts[j] in words

    def colon(self) -> None:
        j = self.take()
        if self.kinds[j] != ":":
            raise self.fail(j, "':'")

    def at_colon(self) -> bool:
        if self.kinds[self.i] == ":":
            self.i += 1
            return True
        return False

    def signed_text(self, j: int) -> str:
        """Token ``j`` quoted, joined to the number after it if it is a sign (``'-0.5'``)."""
        if self.kinds[j] in ("+", "-") and self.kinds[j + 1] in _NUMBER:
            return show(self.texts[j] + self.texts[j + 1])
        return show(self.texts[j])

    def number(self) -> float:
        j = self.take()
        sign = 1.0
        if self.kinds[j] in ("+", "-"):
            sign = -1.0 if self.kinds[j] == "-" else 1.0
            first, j = j, self.take()
            if self.kinds[j] not in _NUMBER:
                raise self.fail(j, f"a number after '{self.texts[first]}'")
        elif self.kinds[j] not in _NUMBER:
            raise self.fail(j, "a number")
        value = float(self.texts[j])
        if not np.isfinite(value):
            raise self.fail(j, "a finite number")
        return sign * value + 0.0

    def prob(self) -> float:
        j = self.i
        if self.kinds[j] in _NUMBER:
            value = float(self.texts[j])
            if not value <= 1.0:
                raise self.fail(j, "a probability (a number from 0 to 1)")
            self.i += 1
            return value
        if self.kinds[j] in ("+", "-"):
            raise self.fail(j, "a probability", self.signed_text(j))
        raise self.fail(j, "a probability")

    def values(self, n: int, what: str, *, probs: bool) -> np.ndarray:
        """Read exactly ``n`` probabilities (or signed numbers) forming ``what``."""
        kinds = self.kinds
        j = self.i
        left = len(kinds) - 1 - j  # tokens before end of file: a bound on what can be read
        if probs and all(k in _NUMBER for k in kinds[j : j + n]) and len(kinds) > j + n:
            out = np.array(self.texts[j : j + n], dtype=np.float64)
            bad = np.flatnonzero(~(out <= 1.0))
            if bad.size:
                raise self.fail(j + int(bad[0]), "a probability (a number from 0 to 1)")
            self.i = j + n
        else:
            out = np.empty(min(n, left + 1))  # a file that declares more fails before the end
            for k in range(n):
                j = self.i
                kind = kinds[j]
                if probs and kind in _NUMBER:
                    out[k] = self.prob()
                elif kind in _NUMBER or (not probs and kind in ("+", "-")):
                    out[k] = self.number()
                elif probs and kind in ("+", "-"):
                    raise self.fail(j, "a probability", self.signed_text(j))
                else:
                    noun = "probability" if probs else "number"
                    raise self.fail(j, f"a {noun} (entry {k + 1} of the {n} of {what})")
        j = self.i
        if kinds[j] in _NUMBER or kinds[j] in ("+", "-"):
            raise self.fail(j, f"the end of {what} ({n} entries)")
        return out

    def ref(self, kind: str, *, wildcard: bool = True) -> int | None:
        """An action, state or observation: a name, a 0-based index or (if allowed) ``*``."""
        j = self.take()
        tk, text = self.kinds[j], self.texts[j]
        n = self.sizes[kind]
        if tk == "name":
            index = self.names[kind].get(text)
            if index is not None:
                return index
        elif tk == "int":
            index = _int(text)
            if index < n:
                return index
        elif tk == "*" and wildcard:
            return None
        an = "an" if kind[0] in "ao" else "a"
        if tk == "int":
            raise self.fail(j, f"{an} {kind} index from 0 to {n - 1}")
        if tk == "name":
            if not self.names[kind]:
                raise self.fail(
                    j, f"{an} {kind} index from 0 to {n - 1} (the {kind}s have no names)"
                )
            raise self.fail(j, f"{an} {kind} name or index")
        star = ", an index or '*'" if wildcard else " or index"
        raise self.fail(j, f"{an} {kind} name{star}")

    def state(self) -> int:
        """A state name or index (no wildcard)."""
        return cast(int, self.ref("state", wildcard=False))

    # ---------------------------------------------------------------------- grammar
    def parse(self) -> MDP | POMDP:
        self.preamble()
        self.start_state()
        kinds, texts = self.kinds, self.texts
        while kinds[self.i] != "eof":
            j = self.take()
            word = texts[j] if kinds[j] == "kw" else ""
            run = self.runs.get(j) if word in ("T", "R", "O") else None
            if run is not None:
                self.run(j, run)
            elif word == "T":
                self.transition(j)
            elif word == "O":
                if not self.pomdp:
                    raise self.fail(
                        j,
                        "a 'T:' or 'R:' entry (O: entries need an 'observations:' line; "
                        "this is an MDP file)",
                    )
                self.observation(j)
            elif word == "R":
                self.reward(j)
            else:
                hint = ""
                if word in _PREAMBLE:
                    hint = " (the preamble must come before 'start' and every entry)"
                elif word == "start":
                    hint = " ('start' must come right after the preamble)"
                raise self.fail(j, f"a 'T:', 'O:' or 'R:' entry{hint}")
        self.kinds, self.texts = [], []  # positions are recomputed from the text if needed
        if self._tags_to_lines():
            self.src = None  # the text is not needed any more: free it before building
        return self.build()

    def preamble(self) -> None:
        self.gamma: float | None = None
        self.cost: bool | None = None
        counts: dict[str, tuple[int, dict[str, int], Sequence[Any]]] = {}
        while self.is_kw(self.i, *_PREAMBLE):
            key = self.take()
            word = self.texts[key]
            self.colon()
            if word == "discount":
                j = self.i
                value = self.number()
                if not 0.0 <= value <= 1.0:
                    raise self.fail(j, "a discount from 0 to 1", self.signed_text(j))
                self.gamma = value
            elif word == "values":
                j = self.take()
                if not self.is_kw(j, "reward", "cost"):
                    raise self.fail(j, "'reward' or 'cost'")
                self.cost = self.texts[j] == "cost"
            else:
                kind = word[:-1]
                if kind in counts:
                    raise self.fail(key, f"a single '{word}:' line", f"a second {word!r}")
                if kind == "observation" and self.want == "mdp":
                    raise self.fail(
                        key,
                        "no 'observations:' line in an MDP file (read it with read_pomdp)",
                        f"{word!r}",
                    )
                counts[kind] = self.element_list(kind)
        j = self.i
        given = (self.gamma, self.cost, counts.get("state"), counts.get("action"))
        for word, found in zip(("discount", "values", "states", "actions"), given, strict=True):
            if found is None:
                raise self.fail(j, f"a '{word}:' line in the preamble")
        self.pomdp = "observation" in counts
        if self.want == "pomdp" and not self.pomdp:
            raise self.fail(
                j, "an 'observations:' line (without it this is an MDP file: use read_mdp)"
            )
        self.sizes = {kind: v[0] for kind, v in counts.items()}
        self.names = {kind: v[1] for kind, v in counts.items()}
        self.labels = {kind: v[2] for kind, v in counts.items()}
        S, A = self.sizes["state"], self.sizes["action"]
        Z = self.sizes.get("observation", 1)
        if S * A > MAX_ROWS:
            raise self.fail(
                j, f"at most {MAX_ROWS} pairs (s, a) (limit MAX_ROWS)", f"{S} states x {A} actions"
            )
        if self.pomdp and S * A * Z > MAX_ENTRIES:
            raise self.fail(
                j,
                f"at most {MAX_ENTRIES} observation probabilities (limit MAX_ENTRIES)",
                f"{S} x {A} x {Z}",
            )
        self.T = _Transitions(A, S, min(self.t_run_lines, MAX_ENTRIES))
        self.refs: dict[tuple[str, bool], _Refs] = {}
        if self.pomdp:
            self.O = np.zeros((A, S, Z))
            self.O_token = np.zeros((A, S), dtype=np.int64)
        # ("kind", a, s, s', o, value), None for '*'; or ("block", arrays of a run, -1 for '*').
        self.rewards: list[tuple[Any, ...]] = []

    def element_list(self, kind: str) -> tuple[int, dict[str, int], Sequence[Any]]:
        j = self.take()
        if self.kinds[j] == "int":
            n = _int(self.texts[j])
            if n < 1:
                raise self.fail(j, f"a positive number of {kind}s")
            if n > MAX_ROWS:
                raise self.fail(j, f"at most {MAX_ROWS} {kind}s (limit MAX_ROWS)")
            return n, {}, range(n)  # labels "0", "1", ... made only with the model
        if self.kinds[j] != "name":
            raise self.fail(j, f"a number of {kind}s or a list of {kind} names")
        names = {self.texts[j]: 0}
        while self.kinds[self.i] == "name":
            j = self.take()
            if self.texts[j] in names:
                raise self.fail(j, f"distinct {kind} names", f"{show(self.texts[j])} twice")
            names[self.texts[j]] = len(names)
        return len(names), names, tuple(names)

    def start_state(self) -> None:
        S = self.sizes["state"]
        self.start: np.ndarray | None = np.full(S, 1.0 / S) if self.pomdp else None
        self.start_index: int | None = None
        if not self.is_kw(self.i, "start"):
            return
        key = self.take()
        form = self.i
        if self.is_kw(form, "include", "exclude"):
            if not self.pomdp:
                raise self.fail(form, "':' (an MDP file starts in one state: 'start: <state>')")
            self.take()
            self.colon()
            listed = [self.state()]
            while self.kinds[self.i] in ("int", "name"):
                listed.append(self.state())
            include = self.texts[form] == "include"
            b = np.zeros(S) if include else np.ones(S)
            b[listed] = 1.0 if include else 0.0
            if not b.any():
                raise ParseError(
                    f"{self.f}:{self.line(key)}: 'start exclude:' excludes every state, "
                    "expected at least one state left"
                )
            self.start = b / b.sum()
            return
        self.colon()
        j = self.i
        kind = self.kinds[j]
        if not self.pomdp:
            if kind not in ("int", "name"):
                raise self.fail(j, "a state name or index (an MDP file starts in one state)")
            self.start_index = self.state()
            return
        if kind == "name":
            self.start = np.zeros(S)
            self.start[self.ref("state")] = 1.0
        elif self.is_kw(j, "uniform"):
            self.take()
        elif self.is_kw(j, "reset", "identity"):
            raise self.fail(j, "start probabilities, 'uniform' or a state name")
        else:
            if kind == "int" and self.kinds[j + 1] not in _NUMBER and S > 1:
                raise self.fail(
                    j + 1,
                    f"{S} start probabilities (a single state index is only valid in MDP "
                    "files; write 'start: <name>' or 'start include: <index>')",
                )
            b = self.values(S, "the start vector", probs=True)
            total = b.sum()
            if abs(total - 1.0) > ROW_TOL:
                raise ParseError(
                    f"{self.f}:{self.line(key)}: start sums to {total:.10g}, expected 1 "
                    f"(tolerance {ROW_TOL:g})"
                )
            self.start = b / total

    def _rows(self, a: int | None, s: int | None) -> np.ndarray:
        A, S = self.sizes["action"], self.sizes["state"]
        acts = np.arange(A) if a is None else np.array([a])
        states = np.arange(S) if s is None else np.array([s])
        return (acts[:, None] * S + states[None, :]).reshape(-1)

    def _budget(self, size: int, key: int) -> None:
        if size > MAX_ENTRIES:
            raise self.fail(
                key,
                f"at most {MAX_ENTRIES} stored probabilities (limit MAX_ENTRIES)",
                f"{size} after this entry",
            )

    def transition(self, key: int) -> None:
        S = self.sizes["state"]
        self.colon()
        a = self.ref("action")
        tag = key + 1
        if self.at_colon():
            s = self.ref("state")
            if self.at_colon():
                s2 = self.ref("state")
                p = self.prob()
                rows: Any = a * S + s if a is not None and s is not None else self._rows(a, s)
                cols: Any = s2 if s2 is not None else np.arange(S)
                self._budget(self.T.size + self.T.n_cells + np.size(rows) * np.size(cols), key)
                self.T.set_cells(rows, cols, p, tag)
                return
            j = self.i
            rows = self._rows(a, s)
            if self.is_kw(j, "uniform"):
                self.take()
                self._budget(self.T.set_rows(rows, "uniform", None, tag), key)
            elif self.is_kw(j, "reset"):
                self.take()
                if self.pomdp:
                    row = self.start
                elif self.start_index is None:
                    raise self.fail(
                        j,
                        f"{S} probabilities or 'uniform' ('reset' needs a "
                        "'start: <state>' line in an MDP file)",
                    )
                else:
                    row = np.zeros(S)
                    row[self.start_index] = 1.0
                self._budget(self.T.set_rows(rows, "row", row, tag), key)
            elif self.is_kw(j, "identity"):
                raise self.fail(
                    j,
                    f"{S} probabilities, 'uniform' or 'reset' ('identity' "
                    "is only valid for a whole matrix: 'T: <action> identity')",
                )
            else:
                row = self.values(S, "this T row", probs=True)
                self._budget(self.T.set_rows(rows, "row", row, tag), key)
            return
        j = self.i
        rows = self._rows(a, None)
        if self.is_kw(j, "uniform"):
            self.take()
            self._budget(self.T.set_rows(rows, "uniform", None, tag), key)
        elif self.is_kw(j, "identity"):
            self.take()
            self._budget(self.T.set_rows(rows, "identity", None, tag), key)
        elif self.is_kw(j, "reset"):
            raise self.fail(
                j,
                f"{S}x{S} probabilities, 'uniform' or 'identity' ('reset' "
                "is only valid for one row: 'T: <action> : <state> reset')",
            )
        else:
            matrix = self.values(S * S, f"this {S}x{S} T matrix", probs=True).reshape(S, S)
            self._budget(self.T.set_rows(rows, "matrix", matrix, tag), key)

    def observation(self, key: int) -> None:
        S, Z = self.sizes["state"], self.sizes["observation"]
        self.colon()
        a = self.ref("action")
        sa = slice(None) if a is None else a
        if self.at_colon():
            s2 = self.ref("state")
            ss = slice(None) if s2 is None else s2
            if self.at_colon():
                o = self.ref("observation")
                self.O[sa, ss, slice(None) if o is None else o] = self.prob()
            elif self.is_kw(self.i, "uniform"):
                self.take()
                self.O[sa, ss, :] = 1.0 / Z
            else:
                self._no_o_keyword(f"{Z} probabilities or 'uniform'")
                self.O[sa, ss, :] = self.values(Z, "this O row", probs=True)
            self.O_token[sa, ss] = key + 1
            return
        if self.is_kw(self.i, "uniform"):
            self.take()
            self.O[sa] = 1.0 / Z
        else:
            self._no_o_keyword(f"{S}x{Z} probabilities or 'uniform'")
            self.O[sa] = self.values(S * Z, f"this {S}x{Z} O matrix", probs=True).reshape(S, Z)
        self.O_token[sa] = key + 1

    def _no_o_keyword(self, expected: str) -> None:
        if self.is_kw(self.i, "identity", "reset"):
            raise self.fail(self.i, f"{expected} ('{self.texts[self.i]}' is not allowed for O)")

    def reward(self, key: int) -> None:
        S = self.sizes["state"]
        self.colon()
        a = self.ref("action")
        if self.pomdp:
            Z = self.sizes["observation"]
            if not self.at_colon():
                raise self.fail(
                    self.i, "':' (the 'R: <action> <matrix>' form is only valid in MDP files)"
                )
            s = self.ref("state")
            if not self.at_colon():
                matrix = self.values(S * Z, f"this {S}x{Z} R matrix", probs=False)
                self.rewards.append(("next_obs", a, s, None, None, matrix.reshape(S, Z)))
                return
            s2 = self.ref("state")
            if self.at_colon():
                o = self.ref("observation")
                self.rewards.append(("value", a, s, s2, o, self.number()))
            else:
                row = self.values(Z, "this R row (one value per observation)", probs=False)
                self.rewards.append(("obs", a, s, s2, None, row))
            return
        if not self.at_colon():
            matrix = self.values(S * S, f"this {S}x{S} R matrix", probs=False)
            self.rewards.append(("state_next", a, None, None, None, matrix.reshape(S, S)))
            return
        s = self.ref("state")
        if not self.at_colon():
            row = self.values(S, "this R row (one value per next state)", probs=False)
            self.rewards.append(("next", a, s, None, None, row))
            return
        s2 = self.ref("state")
        if self.kinds[self.i] == ":":
            raise self.fail(
                self.i,
                "a number (an MDP file has no observations: "
                "write 'R: <action> : <state> : <next-state> <value>')",
            )
        value = self.values(1, "this R entry", probs=False)[0]
        self.rewards.append(("value", a, s, s2, None, value))

    # ----------------------------------------------------------------- model building
    def _check_rows(self, sums: np.ndarray, tags: np.ndarray, name: str) -> None:
        """``sums`` and ``tags`` (last entry's token + 1, or 0) have shape (A, S)."""
        bad = np.abs(sums - 1.0) > ROW_TOL
        if not bad.any():
            return
        a, s = (int(v) for v in np.argwhere(bad)[0])
        tag = int(tags[a, s])
        where = f"{self.f}:{self.tag_line(tag)}" if tag else self.f
        unset = "" if tag else f" (no entry sets this row of {name})"
        raise ParseError(
            f"{where}: {name}[{self.labels['action'][a]}, {self.labels['state'][s]}, :] "
            f"sums to {sums[a, s]:.10g}, expected 1 (tolerance {ROW_TOL:g}){unset}"
        )

    def build(self) -> MDP | POMDP:
        A, S = self.sizes["action"], self.sizes["state"]
        rows, cols, vals = self.T.resolve()
        sums = np.bincount(rows, weights=vals, minlength=A * S)
        self._check_rows(sums.reshape(A, S), self.T.tag.reshape(A, S), "T")
        del self.T  # its tags are not needed any more
        obs = None
        if self.pomdp:
            osum = self.O.sum(axis=2)
            self._check_rows(osum, self.O_token, "O")
            obs = self.O
            obs /= osum[:, :, None]  # in place: no second (A, S, Z) array
        self.src = None  # no message needs a position any more
        step = 1 << 20
        for lo in range(0, vals.size, step):
            vals[lo : lo + step] /= sums[rows[lo : lo + step]]
        del sums
        r = _expected_reward(self.rewards, A, S, rows, cols, vals, obs, self.f)
        self.rewards = []
        if self.cost:
            r = np.negative(r) + 0.0
        counts = np.bincount(rows, minlength=A * S)
        del rows  # the rows of T's entries follow from the counts (they are sorted)
        P = _csr(cols, vals, counts, A, S)
        del cols, vals
        try:
            mdp = MDP._adopt(
                P,
                r,
                cast(float, self.gamma),
                state_labels=self.labels["state"],
                action_labels=self.labels["action"],
            )
            if obs is None:
                return mdp
            return POMDP(
                mdp,
                obs.transpose(1, 0, 2),
                start=self.start,
                observation_labels=self.labels["observation"],
            )
        except ValidationError as exc:
            raise ParseError(f"{self.f}: {exc}") from None


def _csr(cols: np.ndarray, vals: np.ndarray, counts: np.ndarray, A: int, S: int) -> sp.csr_array:
    """``T``'s entries as the model's CSR, ``(S*A, S)`` with int32 indices, built in place.

    ``cols`` and ``vals`` are the entries sorted by row ``a*S + s``, ``counts`` the number of
    entries of each such row. Model rows are ``s*A + a``; each entry is written straight to
    its place (the entries of a row keep their order, as a stable sort would), a million at a
    time, so the extra memory is the new arrays (12 bytes per entry) and a few arrays of
    ``S * A`` integers, never a permutation of the entries.
    """
    indptr = np.zeros(S * A + 1, dtype=np.int32 if cols.size < 2**31 else np.int64)
    np.cumsum(counts.reshape(A, S).T.reshape(-1), out=indptr[1:])  # rows s*A + a
    starts = np.zeros(A * S + 1, dtype=np.int64)  # of row a*S + s among the sorted entries
    np.cumsum(counts, out=starts[1:])
    # Entry k of row a*S + s goes to k + shift[a*S + s].
    shift: np.ndarray = indptr[:-1].reshape(S, A).T.reshape(-1).astype(np.int64)
    shift -= starts[:-1]
    data = np.empty(vals.size, dtype=np.float64)
    indices = np.empty(vals.size, dtype=indptr.dtype)
    step = 1 << 20
    row = 0
    while row < A * S:
        stop = min(int(np.searchsorted(starts, starts[row] + step, side="right")), A * S)
        stop = max(stop, row + 1)
        lo, hi = int(starts[row]), int(starts[stop])
        if hi > lo:
            dest = np.arange(lo, hi, dtype=np.int64)
            dest += np.repeat(shift[row:stop], counts[row:stop])
            data[dest] = vals[lo:hi]
            indices[dest] = cols[lo:hi]
        row = stop
    return sp.csr_array((data, indices, indptr), shape=(S * A, S), copy=False)


def _expected_reward(
    entries: list[tuple[Any, ...]],
    A: int,
    S: int,
    t_rows: np.ndarray,
    t_cols: np.ndarray,
    t_vals: np.ndarray,
    obs: np.ndarray | None,
    filename: str,
) -> np.ndarray:
    """``r[s, a]``: the newest ``R`` entry per cell, weighted by ``T`` (and ``obs``), summed.

    ``t_rows`` (``a*S + s``), ``t_cols`` and ``t_vals`` are the non-zeros of ``T`` sorted by
    row; ``obs`` is ``O`` as ``(A, S, Z)``, or ``None`` for an MDP. Entries are numbered in
    file order; a ``"block"`` (a run of ``R: a : s : s' [: o] v`` lines, as arrays) takes one
    number per line.
    """
    slab: np.ndarray = t_rows
    w = t_vals
    cn: np.ndarray = t_cols
    co: Any = None
    o_weight = None
    if obs is not None:
        if any(e[0] in ("obs", "next_obs") or e[4] is not None for e in entries):
            flat = sp.csr_array(obs.reshape(A * S, obs.shape[2]))
            orow = (t_rows // S) * S + t_cols
            starts = flat.indptr[orow]
            lens = flat.indptr[orow + 1] - starts
            total = int(lens.sum())
            if total > MAX_ENTRIES:
                raise ParseError(
                    f"{filename}: the rewards need {total} cells (s, a, s', o) with "
                    f"T > 0 and O > 0, expected at most {MAX_ENTRIES} (MAX_ENTRIES)"
                )
            rep = np.repeat(np.arange(orow.size), lens)
            pos = np.arange(total) - np.repeat(np.cumsum(lens) - lens - starts, lens)
            slab, cn = t_rows[rep], t_cols[rep]
            co = flat.indices[pos]
            w = w[rep] * flat.data[pos]
        else:  # T(s'|s,a) sum_o O(o|s',a), the O factor taken slice by slice below
            o_weight = obs.sum(axis=2).reshape(-1)
    slabs_of = _SlabValues(A, S)
    cells = _Cells(slab, cn, co, A, S)
    k = 0
    for entry in entries:
        if entry[0] == "block":
            _, a, s, s2, o, value = entry
            whole = s2 < 0 if o is None else (s2 < 0) & (o < 0)
            seqs = k + np.arange(a.size, dtype=np.int64)
            slabs_of.set_block(seqs[whole], a[whole] * S + s[whole], value[whole])
            if not whole.all():
                part = ~whole
                cells.set_block(
                    seqs[part],
                    a[part],
                    s[part],
                    s2[part],
                    None if o is None else o[part],
                    value[part],
                )
            k += a.size
            continue
        kind, a, s, s2, o, value = entry
        if kind == "value" and s2 is None and o is None:
            slabs_of.set(k, a, s, value)
        else:
            cells.set(k, kind, a, s, s2, o, value)
        k += 1
    slab_seq, slab_val = slabs_of.resolve()
    r = np.zeros(A * S)
    # In slices of about _REWARD_SLICE cells that end at slab boundaries (so each sum is the
    # one a single pass over all cells makes).
    cuts = np.searchsorted(slab, slab[::_REWARD_SLICE]).tolist() + [slab.size]
    for lo, hi in zip(cuts[:-1], cuts[1:], strict=True):
        if hi <= lo:
            continue
        sl = slab[lo:hi]
        val = slab_val[sl]
        if cells.seq is not None:
            own = cells.seq[lo:hi] > slab_seq[sl]
            val = np.where(own, cells.val[lo:hi], val)
        first = int(sl[0])
        weight = w[lo:hi]
        if o_weight is not None:  # slab is t_rows (a*S + s) and cn is t_cols (s') here
            weight = weight * o_weight[(sl // S) * S + cn[lo:hi]]
        r[first : int(sl[-1]) + 1] += np.bincount(sl - first, weights=weight * val)
    return r.reshape(A, S).T.copy()


class _Cells:
    """``R`` entries that single out cells ``(a, s, s', o)``: the newest per cell of ``T > 0``.

    Cells are sorted by ``(a, s)`` (and then ``s'``, ``o``) so that each entry visits only
    the cells it covers (entries with a fixed ``s'`` and ``s = *`` use a second index sorted
    by ``(a, s')``). ``seq`` and ``val`` are allocated with the first such entry.
    """

    def __init__(self, slab: np.ndarray, cn: np.ndarray, co: Any, A: int, S: int) -> None:
        self.slab, self.cn, self.co, self.A, self.S = slab, cn, co, A, S
        self.ptr = np.searchsorted(slab, np.arange(A * S + 1))
        self.by_next: tuple[np.ndarray, np.ndarray] | None = None
        self.seq: np.ndarray | None = None
        self.val = np.zeros(0)
        self.all_actions = np.arange(A, dtype=np.int64)

    def _arrays(self) -> tuple[np.ndarray, np.ndarray]:
        if self.seq is None:
            self.seq = np.full(self.slab.size, -1, dtype=np.int64)
            self.val = np.zeros(self.slab.size)
        return self.seq, self.val

    def set(
        self,
        k: int,
        kind: str,
        a: int | None,
        s: int | None,
        s2: int | None,
        o: int | None,
        value: Any,
    ) -> None:
        S, cn, co, ptr = self.S, self.cn, self.co, self.ptr
        acts = self.all_actions if a is None else np.array([a], dtype=np.int64)
        n_filter = s2
        if s is not None:
            slabs = acts * S + s
            idx = _ranges(ptr[slabs], ptr[slabs + 1])
        elif s2 is not None:
            if self.by_next is None:
                key = (self.slab // S) * S + cn
                perm = np.argsort(key, kind="stable")
                self.by_next = perm, np.searchsorted(key[perm], np.arange(self.A * S + 1))
            perm, ptr2 = self.by_next
            slabs = acts * S + s2
            idx = perm[_ranges(ptr2[slabs], ptr2[slabs + 1])]
            n_filter = None
        elif a is None:
            idx = np.arange(self.slab.size)
        else:
            idx = np.arange(ptr[a * S], ptr[(a + 1) * S])
        if n_filter is not None:
            idx = idx[cn[idx] == n_filter]
        if o is not None:
            idx = idx[co[idx] == o]
        seq, val = self._arrays()
        seq[idx] = k
        if kind == "value":
            val[idx] = value
        elif kind == "obs":
            val[idx] = value[co[idx]]
        elif kind == "next_obs":
            val[idx] = value[cn[idx], co[idx]]
        elif kind == "next":
            val[idx] = value[cn[idx]]
        else:
            val[idx] = value[self.slab[idx] % S, cn[idx]]

    def set_block(
        self,
        seqs: np.ndarray,
        a: np.ndarray,
        s: np.ndarray,
        s2: np.ndarray,
        o: np.ndarray | None,
        value: np.ndarray,
    ) -> None:
        """Entries ``(a, s, s', o)`` with ``a`` and ``s`` given and ``s'`` or ``o`` given."""
        S, ptr = self.S, self.ptr
        slabs = a.astype(np.int64) * S + s
        lo, hi = ptr[slabs], ptr[slabs + 1]
        idx = _ranges(lo, hi)
        which = np.repeat(np.arange(slabs.size), hi - lo)
        keep = (s2[which] < 0) | (self.cn[idx] == s2[which])
        if o is not None:
            keep &= (o[which] < 0) | (self.co[idx] == o[which])
        idx, which = idx[keep], which[keep]
        last = _last_of_each(idx) if bool((np.diff(idx) >= 0).all()) else None
        if last is None:  # newest entry per cell: sort by cell, then by entry
            order = np.lexsort((which, idx))
            i = idx[order]
            last = order[np.r_[i[1:] != i[:-1], True]] if i.size else order
        seq, val = self._arrays()
        seq[idx[last]] = seqs[which[last]]
        val[idx[last]] = value[which[last]]


class _SlabValues:
    """``R`` entries that give one number to whole slabs ``(a, s)`` (``s'`` and ``o`` are ``*``).

    Such an entry costs ``O(1)`` however many actions or states its wildcards cover: it is
    recorded under its pattern (``a`` and ``s`` given, only ``s``, only ``a``, neither) with its
    sequence number, and :meth:`resolve` picks the newest pattern per slab in ``O(A * S)``.
    """

    def __init__(self, A: int, S: int) -> None:
        self.A, self.S = A, S
        self.pair_slab = array("q")
        self.pair_seq = array("q")
        self.pair_val = array("d")
        self.pair_blocks: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self.state_seq = np.full(S, -1, dtype=np.int64)
        self.state_val = np.zeros(S)
        self.action_seq = np.full(A, -1, dtype=np.int64)
        self.action_val = np.zeros(A)
        self.every: tuple[int, float] = (-1, 0.0)

    def set(self, k: int, a: int | None, s: int | None, value: float) -> None:
        if a is None and s is None:
            self.every = (k, value)
        elif a is None:
            self.state_seq[s], self.state_val[s] = k, value
        elif s is None:
            self.action_seq[a], self.action_val[a] = k, value
        else:
            self.pair_slab.append(a * self.S + s)
            self.pair_seq.append(k)
            self.pair_val.append(value)

    def set_block(self, seqs: np.ndarray, slabs: np.ndarray, values: np.ndarray) -> None:
        """``set(seqs[i], a, s, values[i])`` for the slabs ``a*S + s`` in turn."""
        if seqs.size:
            self.pair_blocks.append((slabs.astype(np.int64), seqs, values))

    def resolve(self) -> tuple[np.ndarray, np.ndarray]:
        """Per slab ``a*S + s``: sequence number and value of its newest entry (-1 and 0: none)."""
        A, S = self.A, self.S
        seq = np.full(A * S, self.every[0], dtype=np.int64)
        val = np.full(A * S, self.every[1])
        for cand_seq, cand_val in (
            (np.tile(self.state_seq, A), np.tile(self.state_val, A)),
            (np.repeat(self.action_seq, S), np.repeat(self.action_val, S)),
        ):
            newer = cand_seq > seq
            seq[newer], val[newer] = cand_seq[newer], cand_val[newer]
        blocks = [
            *self.pair_blocks,
            (
                np.frombuffer(self.pair_slab, dtype=np.int64),
                np.frombuffer(self.pair_seq, dtype=np.int64),
                np.frombuffer(self.pair_val, dtype=np.float64),
            ),
        ]
        slabs = np.concatenate([b[0] for b in blocks])
        seqs = np.concatenate([b[1] for b in blocks])
        vals = np.concatenate([b[2] for b in blocks])
        order = np.lexsort((seqs, slabs))
        k = slabs[order]
        last = order[np.r_[k[1:] != k[:-1], True]] if k.size else order
        slabs, seqs, vals = slabs[last], seqs[last], vals[last]
        newer = seqs > seq[slabs]
        seq[slabs[newer]], val[slabs[newer]] = seqs[newer], vals[newer]
        return seq, val


def _ranges(starts: np.ndarray, stops: np.ndarray) -> np.ndarray:
    """``concatenate([arange(b, e) for b, e in zip(starts, stops)])`` without a Python loop."""
    lens = stops - starts
    total = int(lens.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    offsets = np.repeat(np.cumsum(lens) - lens - starts, lens)
    out: np.ndarray = np.arange(total, dtype=np.int64) - offsets
    return out


# ------------------------------------------------------------------------------ public API
def parse_pomdp(text: str, *, filename: str = "<string>") -> POMDP:
    """Parse the text of a ``.POMDP`` file (see :func:`read_pomdp`)."""
    return cast(POMDP, _Parser(check_text(text), filename, "pomdp").parse())


def parse_mdp(text: str, *, filename: str = "<string>") -> MDP:
    """Parse the text of a ``.MDP`` file (see :func:`read_mdp`)."""
    return cast(MDP, _Parser(check_text(text), filename, "mdp").parse())


def read_pomdp(path: str | os.PathLike[str]) -> POMDP:
    """Read a POMDP from a Cassandra ``.POMDP`` file.

    Parameters
    ----------
    path : str or path-like
        The file; messages quote it as given.

    Returns
    -------
    POMDP
        ``P``, ``O`` (as ``O[s', a, o]``) and ``start`` from the file with rows renormalised,
        the expected reward ``r[s, a]`` (negated for ``values: cost``), the discount, and the
        names of the file as labels (``"0"``, ``"1"``, ... for counts).

    Raises
    ------
    ParseError
        With ``path:line:column:`` and what was expected, or the entry at fault.

    Examples
    --------
    >>> m = parse_pomdp('''discount: 0.9 values: reward states: 2 actions: 1
    ... observations: 1  T: 0 identity  O: 0 uniform  R: 0 : 1 : * : * 1''')
    >>> m.n_states, m.n_observations, m.mdp.r[:, 0].tolist()
    (2, 1, [0.0, 1.0])
    """
    with _open(path) as source:
        return cast(POMDP, _Parser(source, os.fspath(path), "pomdp").parse())


def read_mdp(path: str | os.PathLike[str]) -> MDP:
    """Read an MDP from a Cassandra ``.MDP`` file (the grammar without ``observations:``).

    The file's ``start: <state>`` serves only ``reset`` rows and is then dropped, since an
    :class:`~mdpkit.MDP` has no start state. Errors as in :func:`read_pomdp`.
    """
    with _open(path) as source:
        return cast(MDP, _Parser(source, os.fspath(path), "mdp").parse())


def read_model(path: str | os.PathLike[str]) -> MDP | POMDP:
    """Read a Cassandra file as a POMDP if it has an ``observations:`` line, else as an MDP."""
    with _open(path) as source:
        return _Parser(source, os.fspath(path), None).parse()


def _names(labels: Sequence[str]) -> tuple[str, list[str]]:
    """The preamble list and the names used in entries: labels if usable, else indices."""
    usable = len(set(labels)) == len(labels) and all(
        _IDENT.match(x) and x not in RESERVED for x in labels
    )
    if usable:
        return " ".join(labels), list(labels)
    return str(len(labels)), [str(k) for k in range(len(labels))]


def _num(values: Any) -> list[str]:
    return [repr(float(v)) for v in np.asarray(values, dtype=np.float64).reshape(-1).tolist()]


def _matrix_lines(
    prefix: str, data: np.ndarray, indices: np.ndarray, n: int, names: list[str]
) -> list[str]:
    """One row as ``prefix : name p`` lines (sparse) or as ``prefix p_0 ... p_{n-1}``."""
    if 4 * indices.size <= n:
        return [
            f"{prefix} : {names[j]} {v}" for j, v in zip(indices.tolist(), _num(data), strict=True)
        ]
    row = np.zeros(n)
    row[indices] = data
    return [f"{prefix} " + " ".join(_num(row))]


def _format(mdp: MDP, pomdp: POMDP | None) -> str:
    S, A = mdp.n_states, mdp.n_actions
    state_list, states = _names(mdp.state_labels)
    action_list, actions = _names(mdp.action_labels)
    lines = [
        "# Written by mdpkit: rewards are the expected rewards r(s, a).",
        f"discount: {mdp.gamma!r}",
        "values: reward",
        f"states: {state_list}",
        f"actions: {action_list}",
    ]
    if pomdp is not None:
        obs_list, obs = _names(pomdp.observation_labels)
        lines += [f"observations: {obs_list}", "", "start: " + " ".join(_num(pomdp.start))]
    lines.append("")
    P = mdp.P
    for a in range(A):
        for s in range(S):
            k = s * A + a
            lo, hi = P.indptr[k], P.indptr[k + 1]
            lines += _matrix_lines(
                f"T: {actions[a]} : {states[s]}", P.data[lo:hi], P.indices[lo:hi], S, states
            )
    if pomdp is not None:
        lines.append("")
        Z = pomdp.n_observations
        for a in range(A):
            for s in range(S):
                row = pomdp.O[s, a]
                nz = np.flatnonzero(row)
                lines += _matrix_lines(f"O: {actions[a]} : {states[s]}", row[nz], nz, Z, obs)
    lines.append("")
    tail = " : * : *" if pomdp is not None else " : *"
    for a in range(A):
        for s in np.flatnonzero(mdp.r[:, a]).tolist():
            lines.append(f"R: {actions[a]} : {states[s]}{tail} {float(mdp.r[s, a])!r}")
    return "\n".join(lines) + "\n"


def format_pomdp(pomdp: POMDP) -> str:
    """The text :func:`write_pomdp` writes."""
    if not isinstance(pomdp, POMDP):
        raise ValidationError(f"pomdp must be an mdpkit.POMDP, got {type(pomdp).__name__}")
    return _format(pomdp.mdp, pomdp)


def format_mdp(mdp: MDP) -> str:
    """The text :func:`write_mdp` writes."""
    if not isinstance(mdp, MDP):
        raise ValidationError(f"mdp must be an mdpkit.MDP, got {type(mdp).__name__}")
    return _format(mdp, None)


def write_pomdp(pomdp: POMDP, path: str | os.PathLike[str]) -> Path:
    """Write ``pomdp`` as a Cassandra ``.POMDP`` file (atomically) that reads back the same.

    Labels are written as names when all of a kind are distinct identifiers that are not
    reserved words, else as a count (entries then use indices). Numbers are written with
    ``repr`` (full precision). ``T`` and ``O`` rows are written as their non-zero entries
    (``T: a : s : s' p``) when at most a quarter of the row is non-zero, else as full rows
    (``T: a : s p_0 ... p_{S-1}``); rewards as ``R: a : s : * : * r`` per non-zero
    ``r[s, a]``, so that reading computes back the same expected reward.

    Returns
    -------
    Path
        The file written.
    """
    return atomic_write_text(path, format_pomdp(pomdp))


def write_mdp(mdp: MDP, path: str | os.PathLike[str]) -> Path:
    """Write ``mdp`` as a Cassandra ``.MDP`` file (no ``observations:`` line, no start).

    As :func:`write_pomdp`, with rewards written as ``R: a : s : * r``. The grid geometry
    is not part of the format (use :func:`mdpkit.io.save` to keep it).
    """
    return atomic_write_text(path, format_mdp(mdp))
