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
"""

from __future__ import annotations

import os
import re
from array import array
from collections.abc import Sequence
from pathlib import Path
from typing import Any, cast

import numpy as np
import scipy.sparse as sp

from mdpkit._util import atomic_write_text
from mdpkit._validate import path as check_path
from mdpkit._validate import text as check_text
from mdpkit.errors import ParseError, ValidationError
from mdpkit.io._lexer import RESERVED, position, show, tokenize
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


def _int(text: str) -> int:
    """An ``INT`` token's value; very long ones (beyond any valid size) saturate."""
    return int(text) if len(text) < 19 else 10**18


# --------------------------------------------------------------------------- transitions
class _Transitions:
    """``T`` while it is read: whole-row templates per row ``a*S + s``, then single entries.

    A row form, a matrix form, ``uniform``, ``identity`` or ``reset`` replaces whole rows
    (stored once as a template shared by those rows); ``T: a : s : s' p`` overrides one
    entry. Each write carries a sequence number, so the newest write wins at :meth:`resolve`.
    """

    def __init__(self, n_actions: int, n_states: int) -> None:
        n = n_actions * n_states
        self.S = n_states
        self.template = np.full(n, -1, dtype=np.int64)
        self.template_seq = np.full(n, -1, dtype=np.int64)
        self.row_size = np.zeros(n, dtype=np.int64)
        self.templates: list[tuple[str, Any]] = []
        self.tag = np.zeros(n, dtype=np.int64)  # token index + 1 of the last entry, 0 if none
        self.cells: list[tuple[Any, Any, Any, int]] = []
        self.single_rows = array("q")
        self.single_cols = array("q")
        self.single_vals = array("d")
        self.single_seqs = array("q")
        self.n_cells = 0
        self.size = 0
        self.seq = 0

    def set_rows(self, rows: np.ndarray, kind: str, payload: Any, tag: int) -> int:
        """Give ``rows`` a new template; return the number of entries now stored."""
        S = self.S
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

    def resolve(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Non-zero entries ``(row, column, value)`` sorted by row, then column."""
        S = self.S
        parts: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        live = np.flatnonzero(self.template >= 0)
        if live.size:
            order = live[np.argsort(self.template[live], kind="stable")]
            tids = self.template[order]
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
        if not parts:
            empty = np.zeros(0, dtype=np.int64)
            return empty, empty, np.zeros(0)
        rows = np.concatenate([p[0] for p in parts]).astype(np.int64)
        cols = np.concatenate([p[1] for p in parts]).astype(np.int64)
        vals = np.concatenate([p[2] for p in parts]).astype(np.float64)
        seqs = np.concatenate([p[3] for p in parts]).astype(np.int64)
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

    def __init__(self, text: str, filename: str, want: str | None) -> None:
        self.text = text
        self.f = filename
        self.want = want
        self.kinds, self.texts = tokenize(text, filename)
        self.i = 0

    # ---------------------------------------------------------------- token helpers
    def take(self) -> int:
        j = self.i
        if self.kinds[j] != "eof":
            self.i += 1
        return j

    def line(self, j: int) -> int:
        return position(self.text, j)[0]

    def fail(self, j: int, expected: str, got: str | None = None) -> ParseError:
        line, col = position(self.text, j)
        if got is None:
            got = "end of file" if self.kinds[j] == "eof" else show(self.texts[j])
        return ParseError(f"{self.f}:{line}:{col}: expected {expected}, got {got}")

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
            if word == "T":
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
        self.T = _Transitions(A, S)
        if self.pomdp:
            self.O = np.zeros((A, S, Z))
            self.O_token = np.zeros((A, S), dtype=np.int64)
        self.rewards: list[tuple[str, int | None, int | None, int | None, int | None, Any]] = []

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
        where = f"{self.f}:{self.line(tag - 1)}" if tag else self.f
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
        vals = vals / sums[rows]
        obs = None
        if self.pomdp:
            osum = self.O.sum(axis=2)
            self._check_rows(osum, self.O_token, "O")
            obs = self.O / osum[:, :, None]
        r = _expected_reward(self.rewards, A, S, rows, cols, vals, obs, self.f)
        if self.cost:
            r = np.negative(r) + 0.0
        model_rows = (rows % S) * A + rows // S
        P = sp.csr_array((vals, (model_rows, cols)), shape=(S * A, S))
        try:
            mdp = MDP(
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


def _expected_reward(
    entries: list[tuple[str, int | None, int | None, int | None, int | None, Any]],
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
    row; ``obs`` is ``O`` as ``(A, S, Z)``, or ``None`` for an MDP.
    """
    ca, cs, cn, w = t_rows // S, t_rows % S, t_cols, t_vals
    co: Any = None
    if obs is not None:
        if any(e[0] in ("obs", "next_obs") or e[4] is not None for e in entries):
            flat = sp.csr_array(obs.reshape(A * S, obs.shape[2]))
            orow = ca * S + cn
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
            ca, cs, cn = ca[rep], cs[rep], cn[rep]
            co = flat.indices[pos]
            w = w[rep] * flat.data[pos]
        else:
            w = w * obs.sum(axis=2)[ca, cn]
    slab = ca * S + cs
    ptr = np.searchsorted(slab, np.arange(A * S + 1))
    by_next: tuple[np.ndarray, np.ndarray] | None = None
    val = np.zeros(w.size)
    seq = np.full(w.size, -1, dtype=np.int64)
    slabs_of = _SlabValues(A, S)
    all_actions = np.arange(A, dtype=np.int64)
    for k, (kind, a, s, s2, o, value) in enumerate(entries):
        if kind == "value" and s2 is None and o is None:
            slabs_of.set(k, a, s, value)
            continue
        acts = all_actions if a is None else np.array([a], dtype=np.int64)
        n_filter = s2
        if s is not None:
            slabs = acts * S + s
            idx = _ranges(ptr[slabs], ptr[slabs + 1])
        elif s2 is not None:
            if by_next is None:
                key = ca * S + cn
                perm = np.argsort(key, kind="stable")
                by_next = perm, np.searchsorted(key[perm], np.arange(A * S + 1))
            perm, ptr2 = by_next
            slabs = acts * S + s2
            idx = perm[_ranges(ptr2[slabs], ptr2[slabs + 1])]
            n_filter = None
        elif a is None:
            idx = np.arange(w.size)
        else:
            idx = np.arange(ptr[a * S], ptr[(a + 1) * S])
        if n_filter is not None:
            idx = idx[cn[idx] == n_filter]
        if o is not None:
            idx = idx[co[idx] == o]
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
            val[idx] = value[cs[idx], cn[idx]]
    slab_seq, slab_val = slabs_of.resolve()
    own = seq > slab_seq[slab]
    val = np.where(own, val, slab_val[slab])
    r = np.bincount(slab, weights=w * val, minlength=A * S)
    return r.reshape(A, S).T.copy()


class _SlabValues:
    """``R`` entries that give one number to whole slabs ``(a, s)`` (``s'`` and ``o`` are ``*``).

    Such an entry costs ``O(1)`` however many actions or states its wildcards cover: it is
    recorded under its pattern (``a`` and ``s`` given, only ``s``, only ``a``, neither) with its
    sequence number, and :meth:`resolve` picks the newest pattern per slab in ``O(A * S)``.
    """

    def __init__(self, A: int, S: int) -> None:
        self.A, self.S = A, S
        self.pair: dict[tuple[int, int], tuple[int, float]] = {}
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
            self.pair[(a, s)] = (k, value)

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
        for (a, s), (k, value) in self.pair.items():
            if k > seq[a * S + s]:
                seq[a * S + s], val[a * S + s] = k, value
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
def _read_text(path: str | os.PathLike[str]) -> str:
    check_path(path, "path")
    try:
        return Path(path).read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise ParseError(f"{os.fspath(path)}: cannot read the file ({exc.strerror})") from None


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
    return cast(POMDP, _Parser(_read_text(path), os.fspath(path), "pomdp").parse())


def read_mdp(path: str | os.PathLike[str]) -> MDP:
    """Read an MDP from a Cassandra ``.MDP`` file (the grammar without ``observations:``).

    The file's ``start: <state>`` serves only ``reset`` rows and is then dropped, since an
    :class:`~mdpkit.MDP` has no start state. Errors as in :func:`read_pomdp`.
    """
    return cast(MDP, _Parser(_read_text(path), os.fspath(path), "mdp").parse())


def read_model(path: str | os.PathLike[str]) -> MDP | POMDP:
    """Read a Cassandra file as a POMDP if it has an ``observations:`` line, else as an MDP."""
    return _Parser(_read_text(path), os.fspath(path), None).parse()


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
