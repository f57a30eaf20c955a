"""Write the method table of the README and the planning guide from ``mdpkit.planning.METHODS``.

Run ``python docs/_methods.py`` after adding a method: it rewrites the table between the
markers in place, so no table is edited by hand. ``tests/test_docs.py`` fails while a
table differs from the registry.
"""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: The files that hold the method table, between :data:`START` and :data:`END`.
FILES = ("README.md", "docs/guide/planning-at-scale.md")
START = "<!-- methods: generated from mdpkit.planning.METHODS; tests/test_docs.py checks it -->"
END = "<!-- /methods -->"


def _split(text: str) -> tuple[str, str, str]:
    """``(before, table, after)`` of a file's text around the markers."""
    start = text.index(START) + len(START)
    end = text.index(END, start)
    return text[:start], text[start:end], text[end:]


def stale() -> list[str]:
    """The files whose table differs from :func:`mdpkit.planning.method_table`."""
    from mdpkit.planning import method_table

    return [
        name
        for name in FILES
        if _split((ROOT / name).read_text(encoding="utf-8"))[1].strip() != method_table()
    ]


def update() -> list[str]:
    """Rewrite the stale tables; return the files written."""
    from mdpkit.planning import method_table

    written = stale()
    for name in written:
        path = ROOT / name
        before, _, after = _split(path.read_text(encoding="utf-8"))
        path.write_text(f"{before}\n{method_table()}\n{after}", encoding="utf-8")
    return written


if __name__ == "__main__":
    print("\n".join(f"updated {name}" for name in update()) or "the method tables are current")
