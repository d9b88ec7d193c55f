"""A tiny document model rendered to Markdown and to self-contained HTML.

The study report is built once as a list of blocks (headings, paragraphs,
tables, figures) and rendered twice, so ``report.md`` and ``report.html`` always
say the same thing. Figures are referenced by file name in Markdown and
embedded as base64 PNG in HTML.
"""

from __future__ import annotations

import base64
import html
import re
from dataclasses import dataclass, field
from pathlib import Path


@dataclass(frozen=True)
class Heading:
    text: str
    level: int = 2


@dataclass(frozen=True)
class Paragraph:
    text: str


@dataclass(frozen=True)
class Table:
    header: list[str]
    rows: list[list[str]]
    caption: str = ""


@dataclass(frozen=True)
class Figure:
    """A PNG figure: referenced by ``path`` in Markdown, embedded in HTML (``data``, else the file at ``path``)."""

    path: Path
    caption: str
    data: bytes | None = None


@dataclass
class Document:
    """An ordered list of blocks with a title."""

    title: str
    blocks: list[Heading | Paragraph | Table | Figure] = field(default_factory=list)

    def heading(self, text: str, level: int = 2) -> None:
        self.blocks.append(Heading(text, level))

    def paragraph(self, text: str) -> None:
        self.blocks.append(Paragraph(text))

    def table(self, header: list[str], rows: list[list[str]], caption: str = "") -> None:
        self.blocks.append(Table(header, rows, caption))

    def figure(self, path: Path, caption: str, data: bytes | None = None) -> None:
        self.blocks.append(Figure(path, caption, data))

    def to_markdown(self) -> str:
        out = [f"# {self.title}", ""]
        for block in self.blocks:
            if isinstance(block, Heading):
                out += ["#" * block.level + " " + block.text, ""]
            elif isinstance(block, Paragraph):
                out += [block.text, ""]
            elif isinstance(block, Table):
                if block.caption:
                    out += [f"*{block.caption}*", ""]
                out.append("| " + " | ".join(block.header) + " |")
                out.append("|" + "---|" * len(block.header))
                out += ["| " + " | ".join(row) + " |" for row in block.rows]
                out.append("")
            else:
                out += [f"![{block.caption}]({block.path.name})", "", f"*{block.caption}*", ""]
        return "\n".join(out)

    def to_html(self) -> str:
        out = [
            "<!DOCTYPE html>",
            '<html lang="en"><head><meta charset="utf-8">',
            f"<title>{html.escape(self.title)}</title>",
            "<style>body{font-family:sans-serif;max-width:70em;margin:2em auto;padding:0 1em;line-height:1.4}"
            "table{border-collapse:collapse;margin:0.5em 0 1.5em}td,th{border:1px solid #bbb;padding:2px 8px;text-align:left;vertical-align:top}"
            "th{background:#eee}.num{text-align:right;font-variant-numeric:tabular-nums}figure{margin:1em 0}img{max-width:100%}"
            "figcaption,caption{font-style:italic;color:#444}code{background:#f4f4f4}</style>",
            "</head><body>",
            f"<h1>{html.escape(self.title)}</h1>",
        ]
        for block in self.blocks:
            if isinstance(block, Heading):
                out.append(f"<h{block.level}>{html.escape(block.text)}</h{block.level}>")
            elif isinstance(block, Paragraph):
                out.append(f"<p>{_inline(block.text)}</p>")
            elif isinstance(block, Table):
                out.append("<table>")
                if block.caption:
                    out.append(f"<caption>{_inline(block.caption)}</caption>")
                numeric = numeric_columns(block)
                out.append("<tr>" + "".join(_cell("th", h, k in numeric) for k, h in enumerate(block.header)) + "</tr>")
                out += ["<tr>" + "".join(_cell("td", c, k in numeric and is_number(c)) for k, c in enumerate(row)) + "</tr>" for row in block.rows]
                out.append("</table>")
            else:
                png = block.data if block.data is not None else block.path.read_bytes()
                data = base64.b64encode(png).decode("ascii")
                out.append(
                    f'<figure><img alt="{html.escape(block.caption)}" src="data:image/png;base64,{data}">'
                    f"<figcaption>{_inline(block.caption)}</figcaption></figure>"
                )
        out.append("</body></html>")
        return "\n".join(out) + "\n"


#: A number cell: digits with sign, point, exponent, %, ×, ≤ / ≥, ± spreads and " / " lists of them; "–" (none) and "∞".
_NUMBER = re.compile(r"^[\s+\-−≤≥<>~]*(\d[\d,]*(\.\d*)?([eE][+\-−]?\d+)?|\.\d+|–|∞|inf)\s*(%|×|\*)?$")


def is_number(cell: str) -> bool:
    """Whether a table cell reads as a number (or a few, joined by `` ± `` or `` / ``): right-aligned in HTML."""
    parts = re.split(r"\s*(?:±|/)\s*", cell.strip().strip("*"))
    return bool(cell.strip()) and all(_NUMBER.match(part) for part in parts)


def numeric_columns(table: Table) -> set[int]:
    """Columns whose every body cell is a number (:func:`is_number`), not only dashes: their header is right-aligned too."""
    columns = set()
    for k in range(len(table.header)):
        cells = [row[k] for row in table.rows if k < len(row)]
        if cells and all(is_number(c) for c in cells) and any(c.strip() not in ("–", "") for c in cells):
            columns.add(k)
    return columns


def _cell(tag: str, text: str, number: bool) -> str:
    """One HTML table cell: numbers right-aligned (class ``num``), text left-aligned."""
    return f'<{tag} class="num">{_inline(text)}</{tag}>' if number else f"<{tag}>{_inline(text)}</{tag}>"


def _inline(text: str) -> str:
    """Escape text for HTML, rendering `code` and **bold** spans."""
    escaped = html.escape(text)
    parts = escaped.split("`")
    escaped = "".join(f"<code>{p}</code>" if k % 2 else p for k, p in enumerate(parts))
    parts = escaped.split("**")
    return "".join(f"<b>{p}</b>" if k % 2 else p for k, p in enumerate(parts))
