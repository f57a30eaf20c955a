"""Tokens of Cassandra's POMDP/MDP file format (the lexical rules of ``CASSANDRA.md``).

:func:`tokenize` returns two parallel lists, the kind and the text of each token, ending
with an ``"eof"`` token. Kinds: ``"int"``, ``"float"``, ``"name"``, ``"kw"`` (a reserved
word), ``":"``, ``"*"``, ``"+"``, ``"-"``. Positions are only computed when a message
needs one (:func:`position`), which keeps reading large files fast.
"""

from __future__ import annotations

import re
import string

from mdpkit.errors import ParseError

__all__ = ["RESERVED", "position", "show", "tokenize"]

#: Words that are never names (case-sensitive: ``t`` is a name, ``T`` is not).
RESERVED = frozenset(
    "discount values states actions observations T O R uniform identity reward cost "
    "start include exclude reset".split()
)

# Whitespace (space, tab, CR, LF) is skipped by the search; any other character that starts
# no token is matched alone by the last alternative and reported as illegal.
_TOKEN = re.compile(
    r"\#[^\n]*"
    r"|[0-9]+(?:\.[0-9]*(?:[eE][+-]?[0-9]+)?|[eE][+-]?[0-9]+)?"
    r"|[A-Za-z][A-Za-z0-9_\-]*"
    r"|[^ \t\r\n]"
)
_FIRST = dict.fromkeys(string.digits, "num") | dict.fromkeys(string.ascii_letters, "name")
_FIRST |= {"#": "#", ":": ":", "*": "*", "+": "+", "-": "-"}


def show(text: str) -> str:
    """``text`` quoted for an error message, with control characters escaped."""
    if text.isprintable():
        return f"'{text}'"
    return "'" + text.encode("unicode_escape").decode("ascii") + "'"


def _offsets(text: str) -> list[int]:
    return [m.start() for m in _TOKEN.finditer(text) if m.group()[0] != "#"]


def position(text: str, k: int) -> tuple[int, int]:
    """1-based ``(line, column)`` of token ``k`` of ``text`` (a tab counts as one column)."""
    starts = _offsets(text)
    offset = starts[k] if k < len(starts) else len(text)
    line_start = text.rfind("\n", 0, offset) + 1
    return text.count("\n", 0, offset) + 1, offset - line_start + 1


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


def tokenize(text: str, filename: str) -> tuple[list[str], list[str]]:
    """Split ``text`` into ``(kinds, texts)``; raise :class:`ParseError` at an illegal character.

    ``INT`` is ``[0-9]+``; ``FLOAT`` is digits followed by ``.`` and optional digits and
    exponent, or by an exponent alone (``1.``, ``1.0``, ``1e0``; not ``.5``); a name is
    ``[A-Za-z][A-Za-z0-9_-]*``; comments run from ``#`` to the end of the line.

    The text is read in chunks of about a megabyte, and equal tokens share one string object,
    so memory is two pointers per token plus the distinct tokens (a 160 MB model file has a
    few hundred thousand distinct tokens among its 20 million).
    """
    kinds: list[str] = []
    words: list[str] = []
    kind_of = _Kinds()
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
    if "bad" in kind_of.values():
        k = kinds.index("bad")
        word = words[k]
        line, col = position(text, k)
        offset = _offsets(text)[k]
        hint = ""
        if word == "." and text[offset + 1 : offset + 2].isdigit():
            hint = " (a number needs a digit before its point: write 0.5, not .5)"
        raise ParseError(
            f"{filename}:{line}:{col}: expected a number, a name, ':', '*', '+', '-' or "
            f"a '#' comment{hint}, got {show(word)}"
        )
    kinds.append("eof")
    words.append("end of file")
    return kinds, words
