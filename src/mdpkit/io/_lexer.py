"""Tokens of Cassandra's POMDP/MDP file format (the lexical rules of ``CASSANDRA.md``).

A file is cut into *pieces* that each start at the beginning of a line (no token spans a
line break, so a line start is always a token boundary):

- **runs**: stretches of at least :data:`MIN_RUN` lines that each hold one simple entry of a
  fixed shape and nothing else but blanks and a trailing comment: ``T: a : s : s' p``
  (kind ``"T"``), ``R: a : s : s' v`` (``"R3"``), ``R: a : s : s' : o v`` (``"R4"``),
  ``O: a : s' : o p`` (``"O4"``) or ``O: a : s' p_1 ... p_n`` (``"OZ"``, a row of
  unsigned numbers, however many), where ``a``, ``s`` and ``o`` are names or indices and,
  for ``R``, ``s'`` and ``o`` may also be ``*`` (:func:`stretches`). The parser converts a
  run in bulk, a chunk of lines at a time, without a token per word (:data:`LINES` gives
  the fields of each line);
- **text**: everything else, split by :func:`split` into two parallel lists, the kind and
  the text of each token. Kinds: ``"int"``, ``"float"``, ``"name"``, ``"kw"`` (a reserved
  word), ``":"``, ``"*"``, ``"+"``, ``"-"``, and ``"bad"`` for an illegal character.
  Positions are only computed when a message needs one (:func:`locate`).

A file is scanned as ``bytes``, a block of lines at a time (:func:`stretches` finds the runs
of a block; the reader joins a run split by the end of a block), and its text pieces decoded
one by one (UTF-8, invalid bytes replaced: a line break is never part of a multi-byte
character, so this decodes exactly as the whole file would); a string is scanned as it is.
"""

from __future__ import annotations

import re
import string
from collections.abc import Iterator, Sequence
from typing import Any

__all__ = [
    "LINES",
    "MIN_RUN",
    "RESERVED",
    "line_pattern",
    "locate",
    "new_kinds",
    "show",
    "split",
    "stretches",
    "t_fields",
    "token_matches",
]

#: Words that are never names (case-sensitive: ``t`` is a name, ``T`` is not).
RESERVED = frozenset(
    "discount values states actions observations T O R uniform identity reward cost "
    "start include exclude reset".split()
)

# INT is [0-9]+; FLOAT is digits then '.', optional digits and exponent, or digits then an
# exponent (1., 1.0, 1e0; not .5); a name is [A-Za-z][A-Za-z0-9_-]*. The quantifiers are
# possessive so that the patterns of run lines below end a word exactly where this lexer
# does ("s2-5" is one name, "3-5" is 3, '-', 5).
_NUM = r"[0-9]++(?:\.[0-9]*+(?:[eE][+-]?[0-9]++)?|[eE][+-]?[0-9]++)?"
_NAME = r"[A-Za-z][A-Za-z0-9_\-]*+"

# Whitespace (space, tab, CR, LF) is skipped by the search; any other character that starts
# no token is matched alone by the last alternative and reported as illegal.
_TOKEN = re.compile(r"\#[^\n]*" f"|{_NUM}|{_NAME}" r"|[^ \t\r\n]")
_FIRST = dict.fromkeys(string.digits, "num") | dict.fromkeys(string.ascii_letters, "name")
_FIRST |= {"#": "#", ":": ":", "*": "*", "+": "+", "-": "-"}

# One line of a run, its fields captured. A number right after a name or an index would
# merge with it, so blanks must separate them unless a sign comes between (a sign is a token
# of its own, and may be followed by blanks).
_SP = r"[ \t\r]*+"
_COLON = _SP + ":" + _SP
_REF = f"({_NAME}|[0-9]++)"
_REF_R = f"({_NAME}|[0-9]++|\\*)"
_END = _SP + r"(?:\#[^\n]*+)?\n"
_VALUE = r"(?:[ \t\r]++|(?=[+-]))([+-]?)" + _SP + f"({_NUM})"
#: The line pattern of each kind of run; groups: the references, then (for R) the sign,
#: then the number (for OZ, the row's numbers as one field).
LINES = {
    "T": f"{_SP}T{_COLON}{_REF}{_COLON}{_REF}{_COLON}{_REF}[ \\t\\r]++({_NUM}){_END}",
    "R3": f"{_SP}R{_COLON}{_REF}{_COLON}{_REF}{_COLON}{_REF_R}{_VALUE}{_END}",
    "R4": f"{_SP}R{_COLON}{_REF}{_COLON}{_REF}{_COLON}{_REF_R}{_COLON}{_REF_R}{_VALUE}{_END}",
    "O4": f"{_SP}O{_COLON}{_REF}{_COLON}{_REF}{_COLON}{_REF}[ \\t\\r]++({_NUM}){_END}",
    "OZ": f"{_SP}O{_COLON}{_REF}{_COLON}{_REF}((?:[ \\t\\r]++{_NUM})++){_END}",
}
#: Fewest lines that make a run (shorter stretches are read token by token).
MIN_RUN = 16


def _compile(pattern: str, kind: type) -> re.Pattern[Any]:
    return re.compile(pattern.encode("ascii") if kind is bytes else pattern)


_LINE_RE = {
    kind: {k: _compile("(?m)^" + v, kind) for k, v in LINES.items()} for kind in (str, bytes)
}
_CAPTURE = re.compile(r"\((?!\?)")  # a capturing group's "(", made non-capturing for runs
_GROUPS = "|".join("(?P<" + k + ">(?:" + _CAPTURE.sub("(?:", v) + ")++)" for k, v in LINES.items())
_RUN_RE = {kind: _compile("(?m)^(?:" + _GROUPS + ")", kind) for kind in (str, bytes)}
# Lines of a T run one after the other, nothing captured (see t_fields).
_T_LINES = {
    kind: _compile("(?:" + _CAPTURE.sub("(?:", LINES["T"]) + ")++", kind) for kind in (str, bytes)
}


def line_pattern(kind: str, data: str | bytes) -> re.Pattern[Any]:
    """The compiled pattern of one line of a run of ``kind`` (a key of :data:`LINES`)."""
    return _LINE_RE[type(data)][kind]


def stretches(data: str | bytes) -> Iterator[tuple[str, int, int, int]]:
    """``(kind, start, end, lines)`` of every stretch of run lines in ``data``, however short.

    A stretch is as long as it can be, so two stretches of one kind are never adjacent: a
    text read block by block (blocks ending at a line break) finds the stretches of the whole
    text by joining a stretch that ends where its block ends to one of the same kind that
    starts the next block.
    """
    nl = b"\n" if isinstance(data, bytes) else "\n"
    for m in _RUN_RE[type(data)].finditer(data):
        kind = m.lastgroup
        start, end = m.span()
        if kind is not None:
            yield kind, start, end, data.count(nl, start, end)  # type: ignore[arg-type]


def t_fields(block: Any) -> tuple[Sequence[Any], ...] | None:
    """The fields ``a``, ``s``, ``s'``, ``p`` of each line of a block of ``T`` run lines.

    ``None`` if a line of ``block`` (whole lines, ending with a line break) is not one. A
    block without comments is checked by one match and cut at blanks and colons (a run line
    holds nothing else: no tuple per line is made, so the garbage collector is not kept busy
    by millions of them); one with comments is read with the captures of
    :data:`LINES` ``["T"]``.
    """
    text = isinstance(block, str)
    if ("#" if text else b"#") in block:
        found = line_pattern("T", block).findall(block)
        if len(found) != block.count("\n" if text else b"\n"):
            return None
        return tuple(zip(*found, strict=True))
    if _T_LINES[type(block)].fullmatch(block) is None:
        return None
    words = block.replace(":" if text else b":", " " if text else b" ").split()
    return words[1::5], words[2::5], words[3::5], words[4::5]


def show(text: str) -> str:
    """``text`` quoted for an error message, with control characters escaped."""
    if text.isprintable():
        return f"'{text}'"
    return "'" + text.encode("unicode_escape").decode("ascii") + "'"


def locate(text: str, k: int) -> int:
    """Offset in ``text`` of its token ``k`` (``len(text)`` past the last token)."""
    for j, m in enumerate(token_matches(text)):
        if j == k:
            return m.start()
    return len(text)


class _Kinds(dict):  # type: ignore[type-arg]
    """Token text -> kind, worked out once per distinct text (files repeat their tokens)."""

    def __missing__(self, word: str) -> str:
        kind = _FIRST.get(word[0], "bad")
        if kind == "num":
            kind = "int" if word.isdigit() else "float"
        elif kind == "name" and word in RESERVED:
            kind = "kw"
        self[word] = kind
        return kind


#: Characters of text tokenised at a time; chunks end at a newline, which no token spans.
_CHUNK = 1 << 20


def split(text: str, kind_of: _Kinds | None = None) -> tuple[list[str], list[str]]:
    """Split ``text`` into ``(kinds, texts)`` (an illegal character has kind ``"bad"``).

    The text is read in chunks of about a megabyte, and equal tokens share one string object,
    so memory is two pointers per token plus the distinct tokens (a 160 MB model file has a
    few hundred thousand distinct tokens among its 20 million).
    """
    kind_of = _Kinds() if kind_of is None else kind_of
    kinds: list[str] = []
    words: list[str] = []
    same: dict[str, str] = {}
    start = 0
    while start < len(text):
        end = text.find("\n", start + _CHUNK)
        end = len(text) if end < 0 else end + 1
        found = _TOKEN.findall(text, start, end)
        if "#" in text[start:end]:
            found = [w for w in found if w[0] != "#"]
        found = list(map(same.setdefault, found, found))
        words += found
        kinds += map(kind_of.__getitem__, found)
        start = end
    return kinds, words


def new_kinds() -> _Kinds:
    """A token-kind cache for :func:`split`, shared by the pieces of one file."""
    return _Kinds()


def token_matches(text: str) -> Iterator[re.Match[str]]:
    """The tokens of ``text`` as matches (comments left out), for their offsets."""
    return (m for m in _TOKEN.finditer(text) if m.group()[0] != "#")
