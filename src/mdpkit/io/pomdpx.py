"""Reader and writer for APPL's POMDPX format: factored POMDPs and MOMDPs in XML.

The format (APPL's *PomdpX File Format 1.0* and its schema ``pomdpx.xsd``) declares state,
action, observation and reward *variables*; the model is the product of one conditional
table per state variable (``StateTransitionFunction``) and per observation variable
(``ObsFunction``), the initial belief the product of the ``InitialStateBelief`` tables, and
the reward the sum of the ``RewardFunction`` tables.

What the reader covers, and its choices:

- **Variables.** ``StateVar`` (``vnamePrev``, ``vnameCurr``, ``fullyObs``), ``ActionVar``,
  ``ObsVar`` and ``RewardVar``, with ``ValueEnum`` names or ``NumValues`` counts (values
  ``s0, s1, ...``, ``a0, ...``, ``o0, ...``). Several variables of a kind form the joint
  value in mixed radix, the last declared varying fastest.
- **State order.** The fully observed state variables come first (in declaration order),
  then the others: flat state ``s = x * Y + y`` with ``x`` the joint value of the observed
  variables and ``y`` that of the hidden ones (SARSOP's order). With at least one
  ``fullyObs`` variable, the model's :attr:`~mdpkit.POMDP.observed` factor is ``x``, so the
  factor rank of ``s`` is ``y``; without one it is ``None``. State labels are the values of
  the variables in that order, joined by commas.
- **Tables.** ``CondProb`` and ``Func`` with ``Parameter type="TBL"``: each ``Entry`` is an
  ``Instance`` (one token per ``Parent`` then, for ``CondProb``, the ``Var``) and a
  ``ProbTable`` or ``ValueTable``. ``*`` covers every value with the same number, ``-``
  every value with one number each (row-major over the ``-`` positions), ``identity``
  (one parent ``-`` and the ``Var`` ``-`` of equal size) and ``uniform`` (``1/n`` over the
  ``Var``'s ``n`` values). Cells not written are 0 and a later entry overwrites an earlier
  one, cell by cell. Decision diagrams (``type="DD"``) are refused, as APPL's parser does.
- **Sums.** Every conditional distribution that a table defines or that the model reaches
  must sum to 1 within :data:`~mdpkit.io.cassandra.ROW_TOL`; it is then divided by its sum.
- **Rewards** are summed over the ``Func`` tables; a table that depends on the next state
  or on the observation becomes its expectation under ``T`` and ``O``, so
  ``r[s, a] = sum_{s', z} T(s'|s,a) O(z|s',a) R(a, s, s', z)``.
- **Terminal states.** A state whose every action returns to it with probability 1 and
  zero reward (the file's exit value ``st`` of RockSample, for instance) is what SARSOP
  calls terminal; it is kept as such an absorbing state, whose value is 0 in mdpkit as in
  SARSOP. :func:`terminal_states` lists them.
- **Missing pieces.** Without ``ObsVar`` the model has one observation, ``none``. Without
  ``InitialStateBelief`` the start belief is uniform.

The factored tables are multiplied out without a dense joint table: the rows ``(s, a)``
are extended one variable at a time by the non-zero entries of that variable's table
(found by binary search on the table's sorted cells), so the work is
``O(nnz(P) log c)`` per variable for tables of ``c`` non-zero cells and the memory a few
arrays of ``nnz(P)``. A table is painted into a dense array of its own cells when it has
at most ``2**24`` of them (the product of its variables' sizes; never more than the
model's dense ``O`` for an observation table), else kept as sorted cell lists. The file
is read with ``xml.etree.ElementTree``'s incremental parser, through ``defusedxml`` with
document type declarations refused: entity expansion ("billion laughs"), external
entities and other DTD tricks stop at the ``<!DOCTYPE`` with a :class:`ParseError`.
Errors name the element and its line: ``Tiger.pomdpx:48: <ProbTable> has 3 numbers,
expected 4 ...``. The same size limits as the Cassandra reader apply
(:data:`~mdpkit.io.cassandra.MAX_ROWS` rows ``(s, a)``,
:data:`~mdpkit.io.cassandra.MAX_ENTRIES` stored probabilities or cells of ``O``).
"""

from __future__ import annotations

import io
import math
import os
import xml.etree.ElementTree as ET
from array import array
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass, field
from itertools import product
from pathlib import Path
from typing import IO, Any
from xml.sax.saxutils import escape

import numpy as np
import scipy.sparse as sp

from mdpkit._util import atomic_write_text, open_input
from mdpkit._validate import path as check_path
from mdpkit._validate import text as check_text
from mdpkit.errors import ParseError, ValidationError
from mdpkit.io.cassandra import MAX_ENTRIES, MAX_ROWS, ROW_TOL
from mdpkit.model import MDP, POMDP

__all__ = [
    "format_pomdpx",
    "parse_pomdpx",
    "read_pomdpx",
    "terminal_states",
    "write_pomdpx",
]

#: Tables with at most this many cells are painted into a dense array; larger ones are kept
#: as lists of cells.
_DENSE_CELLS = 1 << 24
#: Rows ``(s, a)`` whose expected reward is looked up at a time (bounds the temporaries).
_CHUNK = 1 << 20
_SECTIONS = ("InitialStateBelief", "StateTransitionFunction", "ObsFunction", "RewardFunction")
_PREFIX = {"StateVar": "s", "ActionVar": "a", "ObsVar": "o"}
_TOP = ("Variable", *_SECTIONS)
#: The elements each element may contain below the top level.
_CHILDREN: dict[str, tuple[str, ...]] = {
    "Variable": ("StateVar", "ActionVar", "ObsVar", "RewardVar"),
    "StateVar": ("ValueEnum", "NumValues"),
    "ActionVar": ("ValueEnum", "NumValues"),
    "ObsVar": ("ValueEnum", "NumValues"),
    "InitialStateBelief": ("CondProb",),
    "StateTransitionFunction": ("CondProb",),
    "ObsFunction": ("CondProb",),
    "RewardFunction": ("Func",),
    "CondProb": ("Var", "Parent", "Parameter"),
    "Func": ("Var", "Parent", "Parameter"),
    "Parameter": ("Entry",),
    "Entry": ("Instance", "ProbTable", "ValueTable"),
}


@dataclass(eq=False)
class _Var:
    """A declared variable: ``kind`` is ``"state"``, ``"action"`` or ``"obs"``."""

    kind: str
    name: str
    curr: str
    values: tuple[str, ...]
    observed: bool
    index: dict[str, int] = field(init=False)

    def __post_init__(self) -> None:
        self.index = {v: i for i, v in enumerate(self.values)}

    @property
    def size(self) -> int:
        return len(self.values)


#: A slot of a table's scope: a variable and ``"prev"`` / ``"curr"`` (state variables) or
#: ``""`` (actions and observations).
_Slot = tuple[_Var, str]


def _slot_name(slot: _Slot) -> str:
    var, time = slot
    return var.curr if time == "curr" else var.name


class _Fail:
    """Makes the :class:`ParseError` of a file: ``path:line: message``."""

    def __init__(self, path: str) -> None:
        self.path = path

    def __call__(self, line: int | None, message: str) -> ParseError:
        where = f"{self.path}:{line}" if line is not None else self.path
        return ParseError(f"{where}: {message}")


def _shown(text: str, n: int = 40) -> str:
    text = " ".join(text.split())
    return repr(text if len(text) <= n else text[: n - 3] + "...")


@dataclass(eq=False)
class _Table:
    """One ``CondProb`` or ``Func`` being read: its scope, then its cells entry by entry.

    Cells are numbered in mixed radix over the scope (parents in ``Parent`` order, then the
    ``Var`` of a ``CondProb``), the last slot fastest. :meth:`finish` leaves ``keys`` (the
    sorted non-zero cells) and ``vals``.
    """

    element: str
    var: str
    scope: list[_Slot]
    prob: bool
    line: int
    fail: _Fail
    keys: np.ndarray = field(init=False)
    vals: np.ndarray = field(init=False)
    var_values: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        sizes = [v.size for v, _ in self.scope]
        self.cells = math.prod(sizes)
        if self.cells >= 1 << 62:
            raise self.fail(
                self.line, f"<{self.element}> for {self.var} spans {self.cells} cells (too many)"
            )
        strides = [1] * len(sizes)
        for i in range(len(sizes) - 2, -1, -1):
            strides[i] = strides[i + 1] * sizes[i + 1]
        self.strides = strides
        self.dense: np.ndarray | None = None
        if self.cells <= _DENSE_CELLS:
            self.dense = np.zeros(self.cells)
        self.chunks: list[tuple[np.ndarray, np.ndarray]] = []
        self.count = 0
        self.one_keys, self.one_vals = array("q"), array("d")
        self.index: np.ndarray | None = None
        self.counts: np.ndarray = np.zeros(0, dtype=np.int64)

    def what(self) -> str:
        names = " ".join(_slot_name(s) for s in self.scope)
        return f"<{self.element}> for {self.var} (line {self.line}; cells over {names})"

    def add(self, instance: str, inst_line: int, table: str, table_tag: str, line: int) -> None:
        """Paint one ``Entry``: ``Instance`` text and the ``ProbTable`` / ``ValueTable`` text."""
        tokens = instance.split()
        scope = self.scope
        if len(tokens) != len(scope):
            order = " ".join(_slot_name(s) for s in scope)
            raise self.fail(
                inst_line,
                f"<Instance> {_shown(instance)} has {len(tokens)} values, expected "
                f"{len(scope)} (one for each of: {order})",
            )
        base = 0
        free: list[tuple[int, int, bool]] = []  # (size, stride, is_dash) of '*' and '-' slots
        for tok, (var, time), stride in zip(tokens, scope, self.strides, strict=True):
            if tok in ("*", "-"):
                if tok == "*" and free and not free[-1][2] and free[-1][1] == stride * var.size:
                    free[-1] = (free[-1][0] * var.size, stride, False)  # '*' runs: one range
                else:
                    free.append((var.size, stride, tok == "-"))
                continue
            k = var.index.get(tok)
            if k is None and tok.isdigit() and int(tok) < var.size:
                k = int(tok)
            if k is None:
                shown = ", ".join(var.values[:6]) + (", ..." if var.size > 6 else "")
                raise self.fail(
                    inst_line,
                    f"<Instance>: {tok!r} is not a value of {_slot_name((var, time))} "
                    f"(values: {shown})",
                )
            base += k * stride
        if not free:
            self._one(base, table, table_tag, line)
            return
        n_cells = math.prod(s for s, _, _ in free)
        if n_cells > MAX_ENTRIES:
            raise self.fail(
                inst_line,
                f"<Instance> {_shown(instance)} covers {n_cells} cells, more than "
                f"MAX_ENTRIES = {MAX_ENTRIES}",
            )
        idx = np.array(base, dtype=np.int64)
        for size, stride, _ in free:
            idx = np.add.outer(idx, np.arange(size, dtype=np.int64) * stride)
        vals = self._values(table, table_tag, line, free, tokens)
        self._paint(idx.reshape(-1), np.broadcast_to(vals, idx.shape).reshape(-1), line)

    def _values(
        self, table: str, tag: str, line: int, free: list[tuple[int, int, bool]], tokens: list[str]
    ) -> np.ndarray:
        """The entry's numbers shaped to broadcast over its free slots."""
        words = table.split()
        dash_shape = [s if dash else 1 for s, _, dash in free]
        n_dash = math.prod(s for s, _, dash in free if dash)
        if words in (["identity"], ["uniform"]):
            if not self.prob:
                raise self.fail(line, f"<{tag}> {words[0]!r} is only for probabilities")
            last_free = tokens[-1] in ("*", "-")
            if words[0] == "uniform":
                if not last_free:
                    raise self.fail(
                        line, f"<{tag}> 'uniform' needs '*' or '-' for {self.var} in <Instance>"
                    )
                return np.full([1] * len(free), 1.0 / self.scope[-1][0].size)
            dashes = [i for i, (_, _, d) in enumerate(free) if d]
            if len(dashes) != 2 or tokens[-1] != "-" or free[dashes[0]][0] != free[dashes[1]][0]:
                raise self.fail(
                    line,
                    f"<{tag}> 'identity' needs exactly two '-' in <Instance>: one parent and "
                    f"{self.var}, of the same number of values",
                )
            n = free[dashes[1]][0]
            return np.eye(n).reshape(dash_shape)
        try:
            nums = np.array(words, dtype=np.float64)
        except ValueError:
            word = next(w for w in words if not _is_number(w))
            raise self.fail(line, f"<{tag}>: expected a number, got {word!r}") from None
        if nums.size != n_dash:
            raise self.fail(
                line,
                f"<{tag}> has {nums.size} numbers, expected {n_dash} (one per combination of "
                "the '-' values of <Instance>)",
            )
        bad = ~np.isfinite(nums)
        if self.prob:
            bad |= (nums < 0) | (nums > 1 + ROW_TOL)
        if bad.any():
            want = "a probability in [0, 1]" if self.prob else "a finite number"
            raise self.fail(line, f"<{tag}>: expected {want}, got {words[int(np.argmax(bad))]!r}")
        return nums.reshape(dash_shape)

    def _one(self, cell: int, table: str, tag: str, line: int) -> None:
        """An entry of one cell and one number, without arrays (most entries of big files)."""
        try:
            v = float(table)
        except ValueError:
            v = math.nan
        if not math.isfinite(v) or (self.prob and not 0.0 <= v <= 1.0 + ROW_TOL):
            self._values(table, tag, line, [], [""])  # raises the error for this table
        if self.dense is not None:
            self.dense[cell] = v
            return
        self.one_keys.append(cell)
        self.one_vals.append(v)
        self.count += 1
        if self.count > MAX_ENTRIES:
            raise self.fail(
                line, f"{self.what()} has more than MAX_ENTRIES = {MAX_ENTRIES} cells written"
            )

    def _flush(self) -> None:
        """Move the one-cell entries noted so far into the list of chunks (keeping order)."""
        if self.one_keys:
            self.chunks.append((np.array(self.one_keys, dtype=np.int64), np.array(self.one_vals)))
            self.one_keys, self.one_vals = array("q"), array("d")

    def _paint(self, idx: np.ndarray, vals: np.ndarray, line: int) -> None:
        if self.dense is not None:
            self.dense[idx] = vals
            return
        self._flush()
        self.count += idx.size
        if self.count > MAX_ENTRIES:
            raise self.fail(
                line,
                f"{self.what()} has more than MAX_ENTRIES = {MAX_ENTRIES} cells written",
            )
        self.chunks.append((idx, vals.copy()))

    def finish(self) -> None:
        """Resolve the entries (the last write of each cell wins) to sorted non-zero cells.

        A ``CondProb``'s distributions (one per parent cell that has an entry) are checked to
        sum to 1 and divided by their sums.
        """
        n = self.scope[-1][0].size if self.prob else 1
        self._flush()
        if self.dense is not None:
            dense, self.dense = self.dense, None
            if self.prob:
                grid = dense.reshape(-1, n)
                sums = grid.sum(axis=1)
                present = np.flatnonzero(sums)
                self._check_sums(present, sums[present])
                grid[present] /= sums[present, None]
                del grid, sums, present
            keys = np.flatnonzero(dense)
            vals = dense[keys]
            del dense
        elif self.chunks:
            all_keys = np.concatenate([k for k, _ in self.chunks])
            all_vals = np.concatenate([v for _, v in self.chunks])
            self.chunks = []
            order = np.argsort(all_keys, kind="stable")
            sk = all_keys[order]
            last = np.ones(sk.size, dtype=bool)
            last[:-1] = sk[1:] != sk[:-1]
            keys, vals = sk[last], all_vals[order[last]]
            del all_keys, all_vals, order, sk, last
            nz = vals != 0
            keys, vals = keys[nz], vals[nz]
            if self.prob and keys.size:
                pk = keys // n
                starts = np.flatnonzero(np.concatenate(([True], pk[1:] != pk[:-1])))
                sums = np.add.reduceat(vals, starts)
                self._check_sums(pk[starts], sums)
                vals = vals / np.repeat(sums, np.diff(np.append(starts, pk.size)))
        else:
            keys, vals = np.zeros(0, dtype=np.int64), np.zeros(0)
        self.keys = keys.astype(np.int32 if self.cells < 1 << 31 else np.int64, copy=False)
        del keys
        self.vals = vals
        self.var_values = (self.keys % np.int32(n)).astype(np.int32, copy=False)

    def _check_sums(self, parents: np.ndarray, sums: np.ndarray) -> None:
        bad = np.abs(sums - 1.0) > ROW_TOL
        if bad.any():
            i = int(np.argmax(bad))
            raise self.fail(
                self.line,
                f"<{self.element}>: {self.given(int(parents[i]))} sums to {sums[i]:.10g}, "
                f"expected 1 (tolerance {ROW_TOL:g})",
            )

    def given(self, parent_key: int) -> str:
        """``P(var | parent=value, ...)`` for a parent cell, for messages."""
        parts = []
        n = self.scope[-1][0].size
        for (var, time), stride in zip(self.scope[:-1], self.strides[:-1], strict=True):
            k = (parent_key * n // stride) % var.size
            parts.append(f"{_slot_name((var, time))}={var.values[k]}")
        return f"P({self.var} | {', '.join(parts)})" if parts else f"P({self.var})"


def _is_number(word: str) -> bool:
    try:
        float(word)
    except ValueError:
        return False
    return True


class _LineBuilder(ET.TreeBuilder):
    """A tree builder that notes the line of every start tag, in document order."""

    def __init__(self) -> None:
        super().__init__()
        self.lines: deque[int] = deque()
        self.expat: Any = None

    def start(self, tag: Any, attrs: Any) -> ET.Element:
        self.lines.append(int(self.expat.CurrentLineNumber))
        return super().start(tag, attrs)


def xml_events(source: IO[bytes], fail: _Fail) -> Iterator[tuple[str, ET.Element, int]]:
    """``(event, element, line)`` of an untrusted XML file, read incrementally.

    ``event`` is ``"start"`` (attributes known) or ``"end"`` (text and children known);
    ``line`` is that of the element's start tag. The parser is ``defusedxml``'s with
    document type declarations forbidden, so no entity is ever expanded and nothing outside
    the file is fetched. Malformed XML and refused declarations become :class:`ParseError`.
    """
    from defusedxml import DefusedXmlException
    from defusedxml.ElementTree import DefusedXMLParser
    from defusedxml.ElementTree import iterparse as _iterparse

    builder = _LineBuilder()
    parser = DefusedXMLParser(target=builder, forbid_dtd=True)
    builder.expat = parser.parser
    lines: list[int] = []
    try:
        for event, elem in _iterparse(source, events=("start", "end"), parser=parser):
            if event == "start":
                lines.append(builder.lines.popleft())
                yield event, elem, lines[-1]
            else:
                yield event, elem, lines.pop()
    except ET.ParseError as exc:
        row, col = exc.position
        msg = str(exc).split(":")[0]
        raise fail(row, f"column {col + 1}: malformed XML ({msg})") from None
    except DefusedXmlException as exc:
        raise fail(
            int(parser.parser.CurrentLineNumber),
            f"refused: {type(exc).__name__} ({exc}); the file needs no <!DOCTYPE>, and "
            "document type declarations allow entity-expansion and external-entity attacks",
        ) from None


@dataclass(eq=False)
class _Function:
    """A ``CondProb`` / ``Func`` element being read."""

    element: str
    line: int
    var: str | None = None
    var_line: int = 0
    parent: str | None = None
    table: _Table | None = None


class _Reader:
    """Reads the elements of a POMDPX file as the incremental parser delivers them."""

    def __init__(self, name: str) -> None:
        self.fail = _Fail(name)
        self.gamma: float | None = None
        self.vars: list[_Var] = []
        self.rewards: set[str] = set()
        self.names: dict[str, _Slot] = {}
        self.variable_done = False
        self.seen: set[str] = set()
        self.tables: dict[str, list[_Table]] = {s: [] for s in _SECTIONS}
        self.function: _Function | None = None
        self.entry: dict[str, tuple[str, int]] = {}
        self.section = ""
        self.cache: dict[int, np.ndarray] = {}
        self.section_line: dict[str, int] = {}

    # ---------------------------------------------------------------- streaming
    def read(self, source: IO[bytes]) -> POMDP:
        stack: list[ET.Element] = []
        for event, elem, line in xml_events(source, self.fail):
            if event == "start":
                self.start(elem, line, len(stack), stack[-1].tag if stack else None)
                stack.append(elem)
            else:
                stack.pop()
                self.end(elem, line, stack)
        return self.build()

    def start(self, elem: ET.Element, line: int, depth: int, parent: str | None) -> None:
        tag = elem.tag
        if depth == 0:
            if tag != "pomdpx":
                raise self.fail(line, f"expected the root element <pomdpx>, got <{tag}>")
            return
        if depth == 1:
            if tag in _SECTIONS:
                if not self.variable_done:
                    raise self.fail(line, f"<{tag}> before <Variable>: declare the variables first")
                if tag in self.seen:
                    raise self.fail(line, f"a second <{tag}>")
                self.seen.add(tag)
                self.section = tag
                self.section_line[tag] = line
            elif tag in ("Discount", "Variable"):
                if tag in self.seen:
                    raise self.fail(line, f"a second <{tag}>")
                self.seen.add(tag)
            elif tag != "Description":
                raise self.fail(line, f"unknown element <{tag}> in <pomdpx>")
            return
        if tag not in _CHILDREN.get(parent or "", ()) or (depth == 2) != (parent in _TOP):
            raise self.fail(line, f"unexpected element <{tag}> in <{parent}>")
        if tag in ("CondProb", "Func"):
            self.function = _Function(tag, line)
        elif tag == "Parameter":
            kind = elem.get("type", "TBL").strip()
            if kind != "TBL":
                raise self.fail(
                    line,
                    f'<Parameter type="{kind}"> is not supported: only tables (type="TBL"); '
                    "APPL's own parser reads no decision diagrams either",
                )
            self.begin_table(line)
        elif tag == "Entry":
            self.entry = {}

    def end(self, elem: ET.Element, line: int, stack: list[ET.Element]) -> None:
        tag, text = elem.tag, elem.text or ""
        depth = len(stack)
        if depth == 1:
            if tag == "Discount":
                self.discount(text, line)
            elif tag == "Variable":
                self.end_variables(line)
            del stack[0][:]
        elif tag in ("StateVar", "ActionVar", "ObsVar", "RewardVar"):
            self.declare(elem, line)
        elif tag in ("Var", "Parent") and self.function is not None:
            if getattr(self.function, tag.lower()) is not None:
                raise self.fail(line, f"a second <{tag}> in <{self.function.element}>")
            setattr(self.function, tag.lower(), text)
            if tag == "Var":
                self.function.var_line = line
        elif tag in ("Instance", "ProbTable", "ValueTable"):
            if tag != "Instance" and any(k != "Instance" for k in self.entry):
                raise self.fail(line, f"a second table in <Entry>: <{tag}>")
            if tag in self.entry:
                raise self.fail(line, f"a second <{tag}> in <Entry>")
            self.entry[tag] = (text, line)
        elif tag == "Entry":
            self.end_entry(line)
            del stack[-1][:]
        elif tag in ("CondProb", "Func"):
            self.end_function(line)
            del stack[-1][:]

    # ---------------------------------------------------------------- elements
    def discount(self, text: str, line: int) -> None:
        try:
            g = float(text)
        except ValueError:
            raise self.fail(line, f"<Discount>: expected a number, got {_shown(text)}") from None
        if not 0.0 <= g <= 1.0:
            raise self.fail(line, f"<Discount> is {g!r}, expected 0 <= discount <= 1")
        self.gamma = g

    def declare(self, elem: ET.Element, line: int) -> None:
        tag = elem.tag
        if tag == "RewardVar":
            name = (elem.get("vname") or "").strip()
            if not name:
                raise self.fail(line, "<RewardVar> needs a vname attribute")
            self.register(name, None, line)
            self.rewards.add(name)
            return
        attrs = ("vnamePrev", "vnameCurr") if tag == "StateVar" else ("vname",)
        names = [(elem.get(a) or "").strip() for a in attrs]
        for a, n in zip(attrs, names, strict=True):
            if not n:
                raise self.fail(line, f"<{tag}> needs a {a} attribute")
        obs_attr = (elem.get("fullyObs") or "false").strip().lower()
        if obs_attr not in ("true", "false", "1", "0"):
            raise self.fail(line, f"<{tag}> fullyObs={obs_attr!r}, expected true or false")
        children = list(elem)
        if len(children) != 1:
            raise self.fail(line, f"<{tag}> {names[0]} needs one <ValueEnum> or <NumValues>")
        child, ctext = children[0], children[0].text or ""
        if child.tag == "NumValues":
            try:
                count = int(ctext)
            except ValueError:
                count = 0
            if not 1 <= count <= MAX_ROWS:
                raise self.fail(
                    line,
                    f"<NumValues> of {names[0]}: expected a count in 1 .. {MAX_ROWS}, "
                    f"got {_shown(ctext)}",
                )
            values = tuple(f"{_PREFIX[tag]}{i}" for i in range(count))
        else:
            values = tuple(ctext.split())
            if not values:
                raise self.fail(line, f"<ValueEnum> of {names[0]} is empty")
            if len(set(values)) != len(values):
                dup = next(v for v in values if values.count(v) > 1)
                raise self.fail(line, f"<ValueEnum> of {names[0]} repeats {dup!r}")
        kind = {"StateVar": "state", "ActionVar": "action", "ObsVar": "obs"}[tag]
        var = _Var(kind, names[0], names[-1], values, obs_attr in ("true", "1"))
        if kind == "state" and names[0] == names[1]:
            raise self.fail(line, f"<StateVar> vnamePrev and vnameCurr are both {names[0]!r}")
        self.register(names[0], (var, "prev" if kind == "state" else ""), line)
        if kind == "state":
            self.register(names[1], (var, "curr"), line)
        self.vars.append(var)

    def register(self, name: str, slot: _Slot | None, line: int) -> None:
        if name in self.names or name in self.rewards or name == "null":
            raise self.fail(
                line, f"<Variable>: the name {name!r} is declared twice (or is reserved)"
            )
        if slot is not None:
            self.names[name] = slot

    def end_variables(self, line: int) -> None:
        kinds = {v.kind for v in self.vars}
        for kind, tag in (("state", "StateVar"), ("action", "ActionVar")):
            if kind not in kinds:
                raise self.fail(line, f"<Variable> declares no <{tag}>")
        if not self.rewards:
            raise self.fail(line, "<Variable> declares no <RewardVar>")
        self.variable_done = True
        states = [v for v in self.vars if v.kind == "state"]
        self.states = [v for v in states if v.observed] + [v for v in states if not v.observed]
        self.actions = [v for v in self.vars if v.kind == "action"]
        self.observations = [v for v in self.vars if v.kind == "obs"]
        self.S = math.prod(v.size for v in self.states)
        self.A = math.prod(v.size for v in self.actions)
        self.Z = math.prod(v.size for v in self.observations)
        if self.S * self.A > MAX_ROWS:
            raise self.fail(
                line,
                f"<Variable>: the variables make {self.S} states and {self.A} actions: "
                f"{self.S * self.A} rows (s, a), more than MAX_ROWS = {MAX_ROWS}",
            )
        if self.S * self.A * self.Z > MAX_ENTRIES:
            raise self.fail(
                line,
                f"<Variable>: the variables make a dense O of {self.S}*{self.A}*{self.Z} "
                f"cells, more than MAX_ENTRIES = {MAX_ENTRIES}",
            )
        self.stride = _strides(self.states) | _strides(self.actions) | _strides(self.observations)

    def begin_table(self, line: int) -> None:
        f = self.function
        assert f is not None
        if f.var is None or f.parent is None:
            raise self.fail(line, f"<Parameter> before <Var> and <Parent> in <{f.element}>")
        var_names = f.var.split()
        if len(var_names) != 1:
            raise self.fail(
                f.var_line, f"<Var> must name one variable, got {_shown(f.var)} in a table"
            )
        name = var_names[0]
        rules = {
            "InitialStateBelief": (("prev",), ("prev",)),
            "StateTransitionFunction": (("curr",), ("action", "prev", "curr")),
            "ObsFunction": (("obs",), ("action", "curr")),
            "RewardFunction": (("reward",), ("action", "prev", "curr", "obs")),
        }
        var_kinds, parent_kinds = rules[self.section]
        if self.section == "RewardFunction":
            if name not in self.rewards:
                raise self.fail(f.var_line, f"<Var> {name!r} is not a declared <RewardVar>")
            scope: list[_Slot] = []
        else:
            slot = self.names.get(name)
            if slot is None or self._kind(slot) not in var_kinds:
                want = {"prev": "a vnamePrev", "curr": "a vnameCurr", "obs": "an ObsVar vname"}
                raise self.fail(
                    f.var_line,
                    f"<Var> {name!r} in <{self.section}> must be {want[var_kinds[0]]} of a "
                    "declared variable",
                )
            scope = [slot]
        parents = f.parent.split()
        if parents == ["null"]:
            parents = []
        slots = []
        for p in parents:
            ps = self.names.get(p)
            if ps is None or self._kind(ps) not in parent_kinds:
                raise self.fail(
                    line,
                    f"<Parent> {p!r} of {name}: expected one of the declared "
                    f"{'/'.join(parent_kinds)} variables (or null) in <{self.section}>",
                )
            if ps in slots or ps in scope:
                raise self.fail(line, f"<Parent> names {p!r} twice (or names the Var)")
            slots.append(ps)
        self.function = f
        f.table = _Table(f.element, name, slots + scope, f.element == "CondProb", f.line, self.fail)

    @staticmethod
    def _kind(slot: _Slot) -> str:
        var, time = slot
        return time if var.kind == "state" else var.kind

    def end_entry(self, line: int) -> None:
        f = self.function
        assert f is not None and f.table is not None
        if "Instance" not in self.entry:
            raise self.fail(line, "<Entry> has no <Instance>")
        tables = [k for k in self.entry if k != "Instance"]
        if not tables:
            raise self.fail(line, "<Entry> has no <ProbTable> or <ValueTable>")
        tag = tables[0]
        if f.element == "CondProb" and tag != "ProbTable":
            raise self.fail(self.entry[tag][1], "<CondProb> entries take a <ProbTable>")
        inst, inst_line = self.entry["Instance"]
        table, table_line = self.entry[tag]
        f.table.add(inst, inst_line, table, tag, table_line)
        self.entry = {}

    def end_function(self, line: int) -> None:
        f = self.function
        assert f is not None
        if f.table is None:
            raise self.fail(line, f"<{f.element}> has no <Parameter>")
        f.table.finish()
        self.tables[self.section].append(f.table)
        self.function = None

    # ---------------------------------------------------------------- the model
    def build(self) -> POMDP:
        if self.gamma is None:
            raise self.fail(None, "no <Discount>")
        if not self.variable_done:
            raise self.fail(None, "no <Variable>")
        for sec in ("StateTransitionFunction", "RewardFunction"):
            if sec not in self.seen:
                raise self.fail(None, f"no <{sec}>")
        if self.observations and "ObsFunction" not in self.seen:
            raise self.fail(None, "no <ObsFunction>, but the file declares an <ObsVar>")
        if not self.observations and self.tables["ObsFunction"]:
            raise self.fail(None, "an <ObsFunction>, but the file declares no <ObsVar>")
        S, A, Z = self.S, self.A, self.Z
        rows, cols, p = self.join("StateTransitionFunction", self.states, S * A)
        indptr = np.concatenate(([0], np.cumsum(np.bincount(rows, minlength=S * A))))
        P = sp.csr_array((p, cols, indptr), shape=(S * A, S))
        del rows, cols, p
        if self.observations:
            rows, z, q = self.join("ObsFunction", self.observations, S * A)
            flat = np.zeros(S * A * Z)
            rows *= np.int32(Z)  # S * A * Z <= MAX_ENTRIES < 2**31
            rows += z
            flat[rows] = q
            O = flat.reshape(S, A, Z)
            del rows, z, q, flat
        else:
            O = np.ones((S, A, 1))
        start = None
        if "InitialStateBelief" in self.seen:
            _, s0, b = self.join("InitialStateBelief", self.states, 1)
            start = np.zeros(S)
            start[s0] = b
        r = self.reward(P, O)
        mdp = MDP._adopt(
            P,
            r,
            self.gamma,
            state_labels=_labels(self.states),
            action_labels=_labels(self.actions),
        )
        observed = None
        if any(v.observed for v in self.states):
            n_y = math.prod(v.size for v in self.states if not v.observed)
            observed = np.arange(S) // n_y
        return POMDP(
            mdp,
            O,
            start=start,
            observation_labels=_labels(self.observations) if self.observations else ("none",),
            observed=observed,
        )

    def join(
        self,
        section: str,
        new_vars: list[_Var],
        n_rows: int,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Multiply the tables of ``section`` out: ``(row, joint value of new_vars, prob)``.

        Starts from one tuple per row and extends every tuple by the non-zero cells of each
        variable's table given the tuple's parent values; parents among ``new_vars`` must
        have been assigned by an earlier table (the tables are taken in such an order).
        """
        tables = self.tables[section]
        by_var: dict[int, _Table] = {}
        for t in tables:
            v = t.scope[-1][0]
            if id(v) in by_var:
                raise self.fail(t.line, f"a second <CondProb> for {t.var} in <{section}>")
            by_var[id(v)] = t
        for v in new_vars:
            if id(v) not in by_var:
                name = v.curr if section == "StateTransitionFunction" else v.name
                raise self.fail(
                    self.section_line.get(section), f"<{section}> has no <CondProb> for {name}"
                )
        time = {"StateTransitionFunction": "curr", "InitialStateBelief": "prev"}.get(section, "")
        new_ids = {id(v) for v in new_vars}
        order: list[_Table] = []
        done: set[int] = set()
        pending = [by_var[id(v)] for v in new_vars]
        while pending:
            ready = [
                t
                for t in pending
                if all(id(v) in done for v, tm in t.scope[:-1] if id(v) in new_ids and tm == time)
            ]
            if not ready:
                raise self.fail(
                    pending[0].line, f"the <CondProb> tables of <{section}> form a cycle"
                )
            for t in ready:
                order.append(t)
                done.add(id(t.scope[-1][0]))
                pending.remove(t)
        st = self.stride
        rows = np.arange(n_rows, dtype=np.int32)  # S * A <= MAX_ROWS < 2**31
        s_idx, a_idx = rows // np.int32(self.A), rows % np.int32(self.A)
        grid = n_rows == self.S * self.A  # rows are still every (s, a) in order
        new = np.zeros(n_rows, dtype=np.int32)
        p = np.ones(n_rows)
        for i_table, t in enumerate(order):
            var = t.scope[-1][0]
            n = var.size
            on_s, on_a = np.zeros(self.S, dtype=np.int64), np.zeros(self.A, dtype=np.int64)
            extra = []
            for slot, stride in zip(t.scope[:-1], t.strides[:-1], strict=True):
                v, tm = slot
                if id(v) in new_ids and tm == time:
                    extra.append((new // st[id(v)]) % v.size * (stride // n))
                elif v.kind == "action":
                    on_a += self.values(v) * (stride // n)
                else:
                    on_s += self.values(v) * (stride // n)
            pk = np.add.outer(on_s, on_a).ravel() if grid else on_s[s_idx] + on_a[a_idx]
            for e in extra:
                pk += e
            lo, counts = _parent_ranges(t, pk)
            if rows.size and counts.min() == 0:
                i = int(np.argmin(counts))
                raise self.fail(
                    t.line,
                    f"<{t.element}>: {t.given(int(pk[i]))} sums to 0, expected 1 "
                    "(no entry gives it)",
                )
            total = int(counts.sum())
            if total > MAX_ENTRIES:
                raise self.fail(
                    t.line,
                    f"{t.what()}: the model has more than MAX_ENTRIES = {MAX_ENTRIES} "
                    "probabilities",
                )
            del pk
            if total == rows.size:  # one value per tuple: no tuple is copied
                pos = lo
            else:
                rep = np.repeat(np.arange(rows.size), counts)
                pos = np.arange(total) + np.repeat(lo - (np.cumsum(counts) - counts), counts)
                rows, p, new = rows[rep], p[rep], new[rep]
                if i_table + 1 < len(order):
                    s_idx, a_idx = s_idx[rep], a_idx[rep]
                grid = False
                del rep
            del lo, counts
            p *= t.vals[pos]
            new += t.var_values[pos] * np.int32(st[id(var)])
        self.tables[section] = []
        return rows, new, p

    def values(self, var: _Var) -> np.ndarray:
        """The value of ``var`` in each state (or, for an action variable, each action)."""
        table = self.cache.get(id(var))
        if table is None:
            n = self.A if var.kind == "action" else self.S
            table = (np.arange(n, dtype=np.int64) // self.stride[id(var)]) % var.size
            self.cache[id(var)] = table
        return table

    def known(self, slot: _Slot, s_idx: np.ndarray, a_idx: np.ndarray) -> np.ndarray:
        """The value of a state or action slot at tuples of state ``s_idx``, action ``a_idx``."""
        var = slot[0]
        out: np.ndarray = self.values(var)[a_idx if var.kind == "action" else s_idx]
        return out

    def reward(self, P: sp.csr_array, O: np.ndarray) -> np.ndarray:
        """``r[s, a]``: the sum of the ``Func`` tables (expected over ``P`` and ``O``).

        Tables on the next state or the observation count in expectation.
        """
        S, A, Z = self.S, self.A, self.Z
        r = np.zeros(S * A)
        P_rows = np.zeros(0, dtype=np.int64)
        for t in self.tables["RewardFunction"]:
            kinds = {self._kind(s) for s in t.scope}
            if t.keys.size == 0:
                continue
            if not kinds & {"curr", "obs"}:
                for lo in range(0, S * A, _CHUNK):
                    rows = np.arange(lo, min(lo + _CHUNK, S * A))
                    r[rows] += _lookup(t, self._key(t, rows // A, rows % A, None, None))
                continue
            if P_rows.size != P.nnz:
                P_rows = np.repeat(np.arange(S * A), np.diff(P.indptr))
            s_idx, a_idx = P_rows // A, P_rows % A
            for z in range(Z) if "obs" in kinds else [None]:
                w = P.data if z is None else P.data * O[P.indices, a_idx, z]
                key = self._key(t, s_idx, a_idx, P.indices, z)
                r += np.bincount(P_rows, weights=w * _lookup(t, key), minlength=S * A)
        return r.reshape(S, A)

    def _key(
        self,
        t: _Table,
        s_idx: np.ndarray,
        a_idx: np.ndarray,
        cols: np.ndarray | None,
        z: int | None,
    ) -> np.ndarray:
        """The cells of table ``t`` at the given states, actions, next states, observation.

        ``cols`` are the next states (tables on them only), ``z`` the joint observation.
        """
        key = np.zeros(s_idx.size, dtype=np.int64)
        for (v, tm), stride in zip(t.scope, t.strides, strict=True):
            if v.kind == "obs":
                assert z is not None
                key += (z // self.stride[id(v)]) % v.size * stride
            elif tm == "curr":
                assert cols is not None
                key += self.known((v, tm), cols, a_idx) * stride
            else:
                key += self.known((v, tm), s_idx, a_idx) * stride
        return key


def _parent_ranges(t: _Table, pk: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(lo, count)``: the table's cells of parent cell ``pk`` are ``keys[lo:lo + count]``.

    Tables whose parent cells are not many more than the queries get an index of them
    (``O(1)`` a query); others are searched (``O(log c)``).
    """
    n = t.scope[-1][0].size
    n_parents = t.cells // n
    if n_parents <= max(4 * pk.size, 1 << 16):
        if t.index is None:
            bounds = np.arange(n_parents + 1, dtype=np.int64) * n
            t.index = np.searchsorted(t.keys, bounds.astype(t.keys.dtype)).astype(np.int32)
            t.counts = np.diff(t.index)
        return t.index[pk], t.counts[pk]
    keys = t.keys.astype(np.int64, copy=False)
    lo = np.searchsorted(keys, pk * n)
    return lo, np.searchsorted(keys, (pk + 1) * n) - lo


def _lookup(t: _Table, key: np.ndarray) -> np.ndarray:
    """The table's value at each cell ``key`` (0 where no entry gives one)."""
    if t.cells <= _DENSE_CELLS:
        if t.index is None:  # a Func table: its dense values
            t.index = np.zeros(t.cells)
            t.index[t.keys] = t.vals
        dense: np.ndarray = t.index[key]
        return dense
    i = np.minimum(np.searchsorted(t.keys, key), t.keys.size - 1)
    out: np.ndarray = np.where(t.keys[i] == key, t.vals[i], 0.0)
    return out


def _strides(variables: list[_Var]) -> dict[int, int]:
    out, stride = {}, 1
    for v in reversed(variables):
        out[id(v)] = stride
        stride *= v.size
    return out


def _labels(variables: list[_Var]) -> list[str]:
    """The joint values as labels: the variables' values joined by commas, last fastest."""
    if len(variables) == 1:
        return list(variables[0].values)
    return [",".join(t) for t in product(*(v.values for v in variables))]


def _read(source: IO[bytes], name: str) -> POMDP:
    return _Reader(name).read(source)


def parse_pomdpx(text: str, *, filename: str = "<string>") -> POMDP:
    """Parse the text of a POMDPX file (see :func:`read_pomdpx`)."""
    return _read(io.BytesIO(check_text(text).encode("utf-8")), filename)


def read_pomdpx(path: str | os.PathLike[str]) -> POMDP:
    """Read a POMDP (or MOMDP) from an APPL POMDPX file.

    The factored tables are multiplied out into mdpkit's arrays (see
    :mod:`mdpkit.io.pomdpx` for the rules): ``P`` sparse, ``O[s', a, z]`` over the joint
    observation, ``r[s, a]`` the expected reward, ``start`` the product of the
    ``InitialStateBelief`` tables. The fully observed state variables, if any, become the
    model's :attr:`~mdpkit.POMDP.observed` factor, with the states ordered ``x``-major.
    Cost ``O(nnz(P) log c)`` per state variable (``c`` the non-zero cells of its table) plus
    the cells the entries write; memory a few arrays of ``nnz(P)`` and ``S A Z``.

    Parameters
    ----------
    path : str or path-like
        The file; messages quote it as given. It is untrusted input: a file with a
        ``<!DOCTYPE`` (entity definitions, external entities) is refused.

    Returns
    -------
    POMDP

    Raises
    ------
    ParseError
        With ``path:line:`` and the element at fault, e.g.
        ``Tiger.pomdpx:48: <ProbTable> has 3 numbers, expected 4 ...``.

    Examples
    --------
    >>> m = parse_pomdpx('''<pomdpx version="1.0"><Discount>0.9</Discount><Variable>
    ... <StateVar vnamePrev="s0" vnameCurr="s1"><NumValues>2</NumValues></StateVar>
    ... <ActionVar vname="act"><ValueEnum>stay flip</ValueEnum></ActionVar>
    ... <RewardVar vname="rew"/></Variable>
    ... <StateTransitionFunction><CondProb><Var>s1</Var><Parent>act s0</Parent>
    ... <Parameter><Entry><Instance>stay - -</Instance><ProbTable>identity</ProbTable></Entry>
    ... <Entry><Instance>flip - -</Instance><ProbTable>0 1 1 0</ProbTable></Entry>
    ... </Parameter></CondProb></StateTransitionFunction>
    ... <RewardFunction><Func><Var>rew</Var><Parent>s0</Parent><Parameter>
    ... <Entry><Instance>s1</Instance><ValueTable>1</ValueTable></Entry>
    ... </Parameter></Func></RewardFunction></pomdpx>''')
    >>> m.n_states, m.n_actions, m.n_observations, m.mdp.r.tolist()
    (2, 2, 1, [[0.0, 0.0], [1.0, 1.0]])
    """
    file, name = open_input(path)
    with file:
        return _read(file, name)


def terminal_states(model: POMDP | MDP) -> np.ndarray:
    """The states SARSOP treats as terminal: every action stays with probability 1, reward 0.

    Cost ``O(nnz(P))``.

    Parameters
    ----------
    model : POMDP or MDP

    Returns
    -------
    (n,) int array
        The indices of those states, in increasing order.

    Raises
    ------
    ValidationError
        If ``model`` is neither.

    Examples
    --------
    >>> import mdpkit
    >>> terminal_states(mdpkit.worlds.rocksample(4, 4)).tolist()   # the exit state
    [256]
    """
    mdp = model.mdp if isinstance(model, POMDP) else model
    if not isinstance(mdp, MDP):
        raise ValidationError(f"model must be an mdpkit.POMDP or MDP, got {type(model).__name__}")
    S, A, P = mdp.n_states, mdp.n_actions, mdp.P
    single = np.flatnonzero(np.diff(P.indptr) == 1)
    stays = np.zeros(S * A, dtype=bool)
    stays[single] = P.indices[P.indptr[single]] == single // A
    stays &= mdp.r.reshape(-1) == 0
    out: np.ndarray = np.flatnonzero(stays.reshape(S, A).all(axis=1))
    return out


# ---------------------------------------------------------------------- writing
def _enum(labels: tuple[str, ...], prefix: str) -> tuple[str, list[str]]:
    """A ``ValueEnum`` of the labels if they are usable tokens, else of ``prefix0, ...``."""
    usable = len(set(labels)) == len(labels) and all(
        x and x.isprintable() and not any(c.isspace() for c in x) and x not in ("*", "-", "null")
        for x in labels
    )
    names = list(labels) if usable else [f"{prefix}{i}" for i in range(len(labels))]
    return f"<ValueEnum>{escape(' '.join(names))}</ValueEnum>", names


def _num(v: float) -> str:
    return repr(float(v))


def _row_entries(head: str, data: np.ndarray, indices: np.ndarray, names: list[str]) -> list[str]:
    """One distribution as ``head value p`` entries (sparse) or ``head -`` and a full row."""
    n = len(names)
    if 4 * indices.size <= n:
        return [
            f"<Entry><Instance>{head} {escape(names[j])}</Instance>"
            f"<ProbTable>{_num(v)}</ProbTable></Entry>"
            for j, v in zip(indices.tolist(), data.tolist(), strict=True)
        ]
    row = np.zeros(n)
    row[indices] = data
    return [
        f"<Entry><Instance>{head} -</Instance>"
        f"<ProbTable>{' '.join(map(_num, row.tolist()))}</ProbTable></Entry>"
    ]


def _cond(var: str, parents: str, entries: list[str]) -> list[str]:
    return [
        "<CondProb>",
        f"<Var>{var}</Var>",
        f"<Parent>{parents}</Parent>",
        '<Parameter type="TBL">',
        *entries,
        "</Parameter>",
        "</CondProb>",
    ]


def format_pomdpx(model: POMDP | MDP) -> str:
    """The text :func:`write_pomdpx` writes."""
    if isinstance(model, MDP):
        mdp, pomdp = model, None
    elif isinstance(model, POMDP):
        mdp, pomdp = model.mdp, model
    else:
        raise ValidationError(f"model must be an mdpkit.POMDP or MDP, got {type(model).__name__}")
    S, A = mdp.n_states, mdp.n_actions
    f = pomdp.factor if pomdp is not None else None
    act_enum, acts = _enum(mdp.action_labels, "a")
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        '<pomdpx version="1.0" id="mdpkit" '
        'xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" '
        'xsi:noNamespaceSchemaLocation="pomdpx.xsd">',
        "<Description>Written by mdpkit; rewards are the expected rewards r(s, a).</Description>",
        f"<Discount>{_num(mdp.gamma)}</Discount>",
        "<Variable>",
    ]
    if f is None:
        st_enum, snames = _enum(mdp.state_labels, "s")
        observed = "true" if pomdp is None else "false"
        lines.append(
            f'<StateVar vnamePrev="state_0" vnameCurr="state_1" fullyObs="{observed}">'
            f"{st_enum}</StateVar>"
        )
        cell = np.arange(S)
        names = [[escape(x)] for x in snames]
        n_cells, prev, curr = S, "state_0", "state_1"
    else:
        X, Y = f.n_x, f.n_y
        xs, ys = [f"x{i}" for i in range(X)], [f"y{i}" for i in range(Y)]
        lines.append(
            '<StateVar vnamePrev="x_0" vnameCurr="x_1" fullyObs="true">'
            f"<ValueEnum>{' '.join(xs)}</ValueEnum></StateVar>"
        )
        lines.append(
            '<StateVar vnamePrev="y_0" vnameCurr="y_1" fullyObs="false">'
            f"<ValueEnum>{' '.join(ys)}</ValueEnum></StateVar>"
        )
        cell = f.x * Y + f.y
        names = [[x, y] for x in xs for y in ys]
        n_cells, prev, curr = X * Y, "x_0 y_0", "x_1 y_1"
    if pomdp is not None:
        obs_enum, obs = _enum(pomdp.observation_labels, "o")
        lines.append(f'<ObsVar vname="obs">{obs_enum}</ObsVar>')
    lines += [
        f'<ActionVar vname="action">{act_enum}</ActionVar>',
        '<RewardVar vname="reward"/>',
        "</Variable>",
    ]
    used = np.zeros(n_cells, dtype=bool)
    used[cell] = True
    pads = np.flatnonzero(~used).tolist()
    cell_names = [" ".join(n) for n in names]
    if pomdp is not None:
        lines += [
            "<InitialStateBelief>",
            *_start(pomdp.start, cell, cell_names, f),
            "</InitialStateBelief>",
        ]
    lines += ["<StateTransitionFunction>", *_transitions(mdp, cell, cell_names, acts, f, pads)]
    lines.append("</StateTransitionFunction>")
    if pomdp is not None:
        entries = []
        Z = pomdp.n_observations
        for s in range(S):
            for a in range(A):
                row = pomdp.O[s, a]
                nz = np.flatnonzero(row)
                head = f"{escape(acts[a])} {cell_names[cell[s]]}"
                entries += _row_entries(head, row[nz], nz, [escape(o) for o in obs])
        for c in pads:
            entries += _row_entries(f"* {cell_names[c]}", np.ones(1), np.zeros(1, int), ["-"] * Z)
        lines += ["<ObsFunction>", *_cond("obs", f"action {curr}", entries), "</ObsFunction>"]
    lines += [
        "<RewardFunction>",
        "<Func>",
        "<Var>reward</Var>",
        f"<Parent>action {prev}</Parent>",
        '<Parameter type="TBL">',
    ]
    for s, a in zip(*np.nonzero(mdp.r), strict=True):
        lines.append(
            f"<Entry><Instance>{escape(acts[a])} {cell_names[cell[s]]}</Instance>"
            f"<ValueTable>{_num(mdp.r[s, a])}</ValueTable></Entry>"
        )
    lines += ["</Parameter>", "</Func>", "</RewardFunction>", "</pomdpx>"]
    return "\n".join(lines) + "\n"


def _start(b0: np.ndarray, cell: np.ndarray, cell_names: list[str], f: Any) -> list[str]:
    """The ``InitialStateBelief`` tables: one over the states, or ``x`` then ``y`` given ``x``."""
    if f is None:
        return _cond(
            "state_0",
            "null",
            [
                f"<Entry><Instance>-</Instance><ProbTable>{' '.join(map(_num, b0.tolist()))}"
                "</ProbTable></Entry>"
            ],
        )
    X, Y = f.n_x, f.n_y
    grid = np.zeros(X * Y)
    grid[cell] = b0
    grid = grid.reshape(X, Y)
    bx = grid.sum(axis=1)
    out = _cond(
        "x_0",
        "null",
        [
            f"<Entry><Instance>-</Instance><ProbTable>{' '.join(map(_num, bx.tolist()))}"
            "</ProbTable></Entry>"
        ],
    )
    entries = [
        f"<Entry><Instance>x{x} -</Instance>"
        f"<ProbTable>{' '.join(map(_num, (grid[x] / bx[x]).tolist()))}</ProbTable></Entry>"
        for x in np.flatnonzero(bx).tolist()
    ]
    return out + _cond("y_0", "x_0", entries)


def _transitions(
    mdp: MDP, cell: np.ndarray, cell_names: list[str], acts: list[str], f: Any, pads: list[int]
) -> list[str]:
    """The ``StateTransitionFunction`` tables: one over the states, or ``x'`` then ``y'``."""
    S, A, P = mdp.n_states, mdp.n_actions, mdp.P
    if f is None:
        entries = []
        for s in range(S):
            for a in range(A):
                lo, hi = P.indptr[s * A + a], P.indptr[s * A + a + 1]
                entries += _row_entries(
                    f"{escape(acts[a])} {cell_names[s]}",
                    P.data[lo:hi],
                    P.indices[lo:hi],
                    cell_names,
                )
        return _cond("state_1", "action state_0", entries)
    X, Y = f.n_x, f.n_y
    xs, ys = [f"x{i}" for i in range(X)], [f"y{i}" for i in range(Y)]
    x_entries, y_entries = [], []
    for s in range(S):
        for a in range(A):
            lo, hi = P.indptr[s * A + a], P.indptr[s * A + a + 1]
            cols, probs = P.indices[lo:hi], P.data[lo:hi]
            nx = f.x[cols]
            px = np.bincount(nx, weights=probs, minlength=X)
            head = f"{escape(acts[a])} {cell_names[cell[s]]}"
            nz = np.flatnonzero(px)
            x_entries += _row_entries(head, px[nz], nz, xs)
            for x in nz.tolist():
                sel = nx == x
                y_entries += _row_entries(f"{head} x{x}", probs[sel] / px[x], f.y[cols[sel]], ys)
    for c in pads:
        x, y = divmod(c, Y)
        x_entries.append(
            f"<Entry><Instance>* x{x} y{y} x{x}</Instance><ProbTable>1</ProbTable></Entry>"
        )
        y_entries.append(
            f"<Entry><Instance>* x{x} y{y} x{x} y{y}</Instance><ProbTable>1</ProbTable></Entry>"
        )
    return _cond("x_1", "action x_0 y_0", x_entries) + _cond("y_1", "action x_0 y_0 x_1", y_entries)


def write_pomdpx(model: POMDP | MDP, path: str | os.PathLike[str]) -> Path:
    """Write ``model`` as a POMDPX file (atomically) that :func:`read_pomdpx` reads back.

    A model without an observed factor is written with one state variable ``state`` (the
    state labels as its values when they are distinct blank-free tokens, else ``s0, s1,
    ...``), one action and one observation variable likewise; an :class:`~mdpkit.MDP` as
    one fully observed state variable and no observation. A model with an observed factor
    (:attr:`~mdpkit.POMDP.observed`) is written as the fully observed variable ``x`` and the
    hidden ``y``, with ``P(x' | s, a)`` and ``P(y' | s, a, x')`` as tables; where some ``x``
    has fewer states than ``Y`` the missing pairs ``(x, y)`` are written as unreachable
    absorbing states (zero reward, start probability 0), so the file's model has
    ``X * Y`` states, the model's own at ``factor.states``. Rewards are written as the
    expected rewards ``r[s, a]``, probabilities with ``repr`` (full precision), rows as their
    non-zero entries when at most a quarter of the row is non-zero, else whole. Reading the
    file back gives the same arrays up to rounding (the tables are renormalised, and a
    factored row is the product ``P(x'|s,a) P(y'|s,a,x')``), and the labels of a model
    without factor.

    Parameters
    ----------
    model : POMDP or MDP
    path : str or path-like

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    ValidationError
        If ``model`` is neither a POMDP nor an MDP, or the folder does not exist.
    """
    check_path(path, "path")
    return atomic_write_text(path, format_pomdpx(model))
