"""The report document: number formatting, Markdown blocks, and the HTML rendered from that Markdown.

Statistics and tables are data (:class:`stats.EpisodeStats`, :class:`tables.Table`); they become text here.
``report.html`` is ``report.md`` rendered by markdown-it-py (CommonMark plus tables), its images embedded as
base64 data URIs, so the file stands alone.
"""

from __future__ import annotations

import base64
import html
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from uuvgrukf.analysis.stats import EpisodeStats

if TYPE_CHECKING:
    from uuvgrukf.report.tables import Table


def fmt(v: float | None) -> str:
    """A number for a reader: three significant digits, "–" for none."""
    if v is None or not math.isfinite(v):
        return "–"
    return f"{v:.0f}" if abs(v) >= 1000 else f"{v:.3g}"


def fmt_stats(s: EpisodeStats | None) -> str:
    """Mean [95 % interval], and how many episodes never gave a value; "–" where there is nothing."""
    if s is None or s.n_total == 0:
        return "–"
    if s.n == 0:
        return "never (all episodes)"
    text = fmt(s.mean) if s.n == 1 else f"{fmt(s.mean)} [{fmt(s.ci95[0])}, {fmt(s.ci95[1])}]"
    if s.n_nan:
        text += f" ({s.n_nan} of {s.n_total} never)"
    return text


def _cell(text: object) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


@dataclass
class Doc:
    """The report as Markdown blocks, in order."""

    blocks: list[str] = field(default_factory=list)

    def h(self, level: int, text: str) -> None:
        self.blocks.append("#" * level + " " + text)

    def p(self, text: str) -> None:
        self.blocks.append(text)

    def ul(self, items: Sequence[str]) -> None:
        self.blocks.append("\n".join(f"- {item}" for item in items))

    def warning(self, title: str, items: Sequence[str]) -> None:
        self.blocks.append("\n".join([f"> **{title}**", ">", *(f"> - {item}" for item in items)]))

    def table(self, table: Table) -> None:
        headers = table.headers()
        lines = ["| " + " | ".join(map(_cell, headers)) + " |", "|" + "---|" * len(headers)]
        lines += ["| " + " | ".join(map(_cell, r)) + " |" for r in table.markdown_rows()]
        self.blocks.append("\n".join(lines))

    def img(self, rel: str, caption: str) -> None:
        self.blocks.append(f"![{caption}]({rel})\n\n*{caption}*")

    def markdown(self) -> str:
        return "\n\n".join(self.blocks) + "\n"


STYLE = ("body{font-family:sans-serif;max-width:1200px;margin:2em auto;padding:0 1em}"
         "table{border-collapse:collapse;font-size:13px;margin:1em 0}"
         "td,th{border:1px solid #ccc;padding:3px 6px;text-align:left;vertical-align:top}"
         "th{background:#eee}img{max-width:100%}blockquote{border-left:4px solid #c60;margin:1em 0;"
         "padding:0.2em 1em;background:#fff4e5}")


def to_html(markdown: str, root: Path, title: str) -> str:
    """Self-contained HTML of ``markdown``: every image below ``root`` embedded as a base64 data URI."""
    from markdown_it import MarkdownIt

    md = MarkdownIt("commonmark", {"html": False}).enable("table")
    tokens = md.parse(markdown)
    for token in tokens:
        for child in token.children or ():
            src = child.attrGet("src") if child.type == "image" else None
            if src and not str(src).startswith("data:"):
                data = base64.b64encode((root / str(src)).read_bytes()).decode()
                child.attrSet("src", f"data:image/png;base64,{data}")
    body = md.renderer.render(tokens, md.options, {})
    return (f"<!doctype html>\n<html><head><meta charset='utf-8'><title>{html.escape(title)}</title>\n"
            f"<style>{STYLE}</style></head><body>\n{body}</body></html>\n")
