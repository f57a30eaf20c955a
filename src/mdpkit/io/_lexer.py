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


def tokenize(text: str, filename: str) -> tuple[list[str], list[str]]:
    """Split ``text`` into ``(kinds, texts)``; raise :class:`ParseError` at an illegal character.

    ``INT`` is ``[0-9]+``; ``FLOAT`` is digits followed by ``.`` and optional digits and
    exponent, or by an exponent alone (``1.``, ``1.0``, ``1e0``; not ``.5``); a name is
    ``[A-Za-z][A-Za-z0-9_-]*``; comments run from ``#`` to the end of the line.
    """
    words = [w for w in _TOKEN.findall(text) if w[0] != "#"]
    kinds = [_FIRST.get(w[0], "bad") for w in words]
    for k, (kind, word) in enumerate(zip(kinds, words, strict=True)):
        if kind == "num":
            kinds[k] = "int" if word.isdigit() else "float"
        elif kind == "name":
            if word in RESERVED:
                kinds[k] = "kw"
        elif kind == "bad":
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
