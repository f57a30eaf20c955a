"""Markdown and HTML renderings of the lab report, both from the same section blocks.

The HTML page is self-contained: inline CSS, no scripts, no web fonts, no external URLs;
images are relative ``<img>`` references to the PNG files beside it.
"""

from __future__ import annotations

import html
import re
from collections.abc import Sequence

from mdpkit.lab._core import Block, Bullets, Image, Pre, Section, Table, Text

__all__ = ["to_markdown", "to_html"]

_RIGHT = ' class="r"'
_CODE = re.compile(r"`([^`]+)`")
_BOLD = re.compile(r"\*\*(.+?)\*\*")

CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; color: #1d232b;
       max-width: 960px; margin: 0 auto; padding: 1.5rem 1.25rem 4rem; line-height: 1.5; }
h1 { font-size: 1.9rem; margin-bottom: 0.2rem; }
h2 { font-size: 1.35rem; margin-top: 2.6rem; padding-top: 0.6rem; border-top: 1px solid #d5dae1; }
.meta, .timing { color: #5b6573; font-size: 0.9rem; }
nav ol { columns: 2; padding-left: 1.4rem; }
nav a, h2 a { color: #1f3b73; text-decoration: none; }
table { border-collapse: collapse; margin: 0.8rem 0 1rem; font-size: 0.92rem; }
caption { caption-side: bottom; text-align: left; color: #5b6573; font-size: 0.85rem;
          padding-top: 0.3rem; }
th, td { border: 1px solid #d5dae1; padding: 0.25rem 0.6rem; vertical-align: top; }
th { background: #eef1f5; text-align: left; }
td.r { text-align: right; font-variant-numeric: tabular-nums; }
pre { background: #f5f7fa; border: 1px solid #e1e5ea; padding: 0.6rem 0.8rem; overflow-x: auto;
      font-size: 0.88rem; line-height: 1.35; }
code { background: #f0f2f5; padding: 0 0.2rem; border-radius: 3px; font-size: 0.9em; }
figure { margin: 1rem 0 1.4rem; }
figure img { max-width: 100%; height: auto; border: 1px solid #e1e5ea; }
figcaption { color: #5b6573; font-size: 0.88rem; }
.pretitle { font-weight: 600; margin: 0.8rem 0 0.2rem; font-size: 0.92rem; }
"""


def _inline_html(text: str) -> str:
    out = html.escape(text, quote=False)
    out = _CODE.sub(lambda m: f"<code>{m.group(1)}</code>", out)
    return _BOLD.sub(lambda m: f"<strong>{m.group(1)}</strong>", out)


def _md_italic(text: str) -> str:
    """``text`` in Markdown italics, its own asterisks escaped so they cannot end the span."""
    return "*" + text.replace("*", "\\*") + "*"


def _md_cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _block_markdown(block: Block) -> str:
    if isinstance(block, Text):
        return block.text
    if isinstance(block, Bullets):
        return "\n".join(f"- {item}" for item in block.items)
    if isinstance(block, Table):
        align = block.align or ("l",) * len(block.header)
        lines = [
            "| " + " | ".join(_md_cell(h) for h in block.header) + " |",
            "|" + "|".join("---:" if a == "r" else "---" for a in align) + "|",
        ]
        lines += ["| " + " | ".join(_md_cell(c) for c in row) + " |" for row in block.rows]
        if block.caption:
            lines += ["", _md_italic(block.caption)]
        return "\n".join(lines)
    if isinstance(block, Pre):
        head = f"{block.title}:\n\n" if block.title else ""
        return f"{head}```\n{block.text}\n```"
    if isinstance(block, Image):
        return f"![{block.alt}]({block.file})\n\n{_md_italic(block.caption)}"
    raise TypeError(f"unknown block {type(block).__name__}")


def to_markdown(sections: Sequence[Section], *, title: str, meta: str) -> str:
    """The report as Markdown: a title, a contents list, then one ``##`` heading per section."""
    parts = [f"# {title}", meta, "## Contents", "\n".join(f"- {s.id} {s.title}" for s in sections)]
    for s in sections:
        parts.append(f"## {s.id} {s.title}")
        parts += [_block_markdown(b) for b in s.blocks]
        parts.append(f"*Computed in {s.seconds:.2f} s.*")
    return "\n\n".join(parts) + "\n"


def _block_html(block: Block) -> str:
    if isinstance(block, Text):
        return f"<p>{_inline_html(block.text)}</p>"
    if isinstance(block, Bullets):
        items = "".join(f"<li>{_inline_html(item)}</li>" for item in block.items)
        return f"<ul>{items}</ul>"
    if isinstance(block, Table):
        align = block.align or ("l",) * len(block.header)
        head = "".join(f"<th>{_inline_html(h)}</th>" for h in block.header)
        body = "".join(
            "<tr>"
            + "".join(
                f"<td{_RIGHT if a == 'r' else ''}>{_inline_html(c)}</td>"
                for c, a in zip(row, align, strict=True)
            )
            + "</tr>"
            for row in block.rows
        )
        cap = f"<caption>{_inline_html(block.caption)}</caption>" if block.caption else ""
        return f"<table>{cap}<thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"
    if isinstance(block, Pre):
        head = f'<div class="pretitle">{html.escape(block.title)}</div>' if block.title else ""
        return f"{head}<pre>{html.escape(block.text, quote=False)}</pre>"
    if isinstance(block, Image):
        w, h = block.display_size
        src = html.escape(block.file)
        return (
            f'<figure><a href="{src}"><img src="{src}" width="{w}" height="{h}" '
            f'alt="{html.escape(block.alt)}"></a><figcaption>{_inline_html(block.caption)}'
            "</figcaption></figure>"
        )
    raise TypeError(f"unknown block {type(block).__name__}")


def to_html(sections: Sequence[Section], *, title: str, meta: str) -> str:
    """The report as one self-contained HTML page (inline CSS, relative images, no scripts)."""
    toc = "".join(
        f'<li><a href="#{s.anchor}">{html.escape(s.id)} {html.escape(s.title)}</a></li>'
        for s in sections
    )
    body = []
    for s in sections:
        body.append(f'<section id="{s.anchor}">')
        body.append(
            f'<h2><a href="#{s.anchor}">{html.escape(s.id)}</a> {html.escape(s.title)}</h2>'
        )
        body += [_block_html(b) for b in s.blocks]
        body.append(f'<p class="timing">Computed in {s.seconds:.2f} s.</p>')
        body.append("</section>")
    return "\n".join(
        [
            "<!DOCTYPE html>",
            '<html lang="en">',
            "<head>",
            '<meta charset="utf-8">',
            '<meta name="viewport" content="width=device-width, initial-scale=1">',
            f"<title>{html.escape(title)}</title>",
            f"<style>{CSS}</style>",
            "</head>",
            "<body>",
            f"<h1>{html.escape(title)}</h1>",
            f'<p class="meta">{_inline_html(meta)}</p>',
            f'<nav><h2 style="border:0;margin-top:1.2rem">Contents</h2><ol>{toc}</ol></nav>',
            *body,
            "</body>",
            "</html>",
            "",
        ]
    )
