"""A self-contained HTML page for judging a calibration at a glance (no scripts, no external resources).

The page is plain HTML with inline CSS; pictures are PNG files referenced by relative paths, so the page and its
folder can be copied or archived as a whole. :func:`render_report` returns the text; the CLI writes it.
:func:`image_sources` lists the pictures a page references (the CLI and the tests check that they exist).
"""

from __future__ import annotations

import html
import json
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from fls3d.evaluate import Table

__all__ = ["Figure", "ReportPage", "Section", "image_sources", "render_report"]


@dataclass(frozen=True)
class Figure:
    """A picture on the page.

    Attributes:
        src: path of the PNG relative to the page.
        caption: text under it.
        width_px: display width (``None``: the picture's own, capped at the column width).
    """

    src: str
    caption: str = ""
    width_px: int | None = None


@dataclass(frozen=True)
class Section:
    """One section of the page: a heading, an explanation, then tables, key-value rows, figures.

    Attributes:
        title: the heading.
        intro: a paragraph of plain text under the heading (escaped).
        tables: tables of the evaluation (best values in bold).
        rows: ``(key, value)`` pairs shown as a two-column table.
        figures: pictures; more than one are laid out as a grid (a contact sheet).
        details: a JSON-compatible object shown folded (``<details>``), e.g. the settings.
        notes: warning lines, shown highlighted.
    """

    title: str
    intro: str = ""
    tables: Sequence[Table] = ()
    rows: Sequence[tuple[str, str]] = ()
    figures: Sequence[Figure] = ()
    details: Any = None
    notes: Sequence[str] = ()


@dataclass(frozen=True)
class ReportPage:
    """The whole page.

    Attributes:
        title: page title and first heading.
        subtitle: one line under it (the dataset, the calibration file).
        verdict: short lines at the top (the headline numbers).
        sections: the sections in order.
        status: the calibration run's verdict (``"pass"``, ``"warn"``, ``"fail"``), which colours the box at the top
            green, amber or red; ``None`` (no verdict known: a calibration file without its run) draws it grey.
        reasons: the verdict's reasons, listed first in the box.
        footer: a last line (the version).
    """

    title: str
    subtitle: str = ""
    verdict: Sequence[str] = ()
    sections: Sequence[Section] = field(default_factory=tuple)
    footer: str = ""
    status: str | None = None
    reasons: Sequence[str] = ()


_STYLE = """
body { font-family: -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; margin: 24px auto; max-width: 1320px;
       color: #1d2328; background: #fafbfc; line-height: 1.4; }
h1 { font-size: 24px; margin-bottom: 2px; } h2 { font-size: 18px; margin-top: 30px; border-bottom: 1px solid #d0d7de; }
.subtitle { color: #57606a; margin-top: 0; }
.verdict { background: #f0f3f6; border: 1px solid #d0d7de; border-radius: 6px; padding: 8px 14px; }
.verdict-pass { background: #eef6ee; border-color: #b7dcb7; }
.verdict-warn { background: #fff4d6; border-color: #e0a800; }
.verdict-fail { background: #fde8e8; border-color: #d1242f; }
.verdict .status { font-weight: bold; font-size: 16px; }
.note { background: #fff8e1; border-left: 4px solid #e0a800; padding: 4px 10px; margin: 6px 0; }
table { border-collapse: collapse; margin: 8px 0 14px 0; font-size: 14px; }
th, td { border: 1px solid #d0d7de; padding: 4px 10px; text-align: right; }
th:first-child, td:first-child { text-align: left; }
th { background: #f0f3f6; } td.best { font-weight: bold; color: #116329; }
.caption-table { font-weight: 600; margin-top: 10px; }
.grid { display: grid; grid-template-columns: repeat(auto-fill, minmax(300px, 1fr)); gap: 10px; }
figure { margin: 0; } figure img { max-width: 100%; border: 1px solid #d0d7de; background: #fff; }
figcaption { font-size: 12px; color: #57606a; }
pre { background: #f6f8fa; padding: 10px; font-size: 12px; overflow-x: auto; }
footer { margin-top: 40px; color: #57606a; font-size: 12px; }
"""


def _table_html(table: Table) -> str:
    parts = [f'<div class="caption-table">{html.escape(table.title)}</div>', "<table>", "<tr>"]
    parts += [f"<th>{html.escape(header)}</th>" for header in table.headers]
    parts.append("</tr>")
    for cells, flags in zip(table.rows, table.best, strict=True):
        parts.append("<tr>")
        parts += [
            f'<td class="best">{html.escape(cell)}</td>' if flag else f"<td>{html.escape(cell)}</td>"
            for cell, flag in zip(cells, flags, strict=True)
        ]
        parts.append("</tr>")
    parts.append("</table>")
    return "\n".join(parts)


def _figure_html(figure: Figure) -> str:
    width = f' width="{figure.width_px}"' if figure.width_px else ""
    source = html.escape(figure.src, quote=True)
    caption = f"<figcaption>{html.escape(figure.caption)}</figcaption>" if figure.caption else ""
    return (
        f'<figure><a href="{source}"><img src="{source}" alt="{html.escape(figure.caption, quote=True)}"{width}>'
        f"</a>{caption}</figure>"
    )


def _section_html(section: Section) -> str:
    parts = [f"<h2>{html.escape(section.title)}</h2>"]
    if section.intro:
        parts.append(f"<p>{html.escape(section.intro)}</p>")
    parts += [f'<div class="note">{html.escape(note)}</div>' for note in section.notes]
    parts += [_table_html(table) for table in section.tables]
    if section.rows:
        parts.append("<table>")
        parts += [f"<tr><td>{html.escape(k)}</td><td>{html.escape(v)}</td></tr>" for k, v in section.rows]
        parts.append("</table>")
    if len(section.figures) == 1:
        parts.append(_figure_html(section.figures[0]))
    elif section.figures:
        parts.append('<div class="grid">')
        parts += [_figure_html(figure) for figure in section.figures]
        parts.append("</div>")
    if section.details is not None:
        text = json.dumps(section.details, indent=2, sort_keys=True, default=str)
        parts.append(f"<details><summary>details</summary><pre>{html.escape(text)}</pre></details>")
    return "\n".join(parts)


def render_report(page: ReportPage) -> str:
    """The page as one HTML document (UTF-8 text)."""
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{html.escape(page.title)}</title><style>{_STYLE}</style></head><body>",
        f"<h1>{html.escape(page.title)}</h1>",
    ]
    if page.subtitle:
        parts.append(f'<p class="subtitle">{html.escape(page.subtitle)}</p>')
    if page.verdict or page.status is not None:
        status = page.status if page.status in ("pass", "warn", "fail") else None
        head = (
            f'<span class="status">verdict: {status.upper()}</span>'
            if status is not None
            else '<span class="status">no verdict: this calibration file comes without its fls3d calibrate run</span>'
        )
        reasons = "".join(f"<li>{html.escape(reason)}</li>" for reason in page.reasons)
        parts.append(
            f'<div class="verdict verdict-{status or "unknown"}">{head}'
            + (f"<ul>{reasons}</ul>" if reasons else "<br>")
            + "<br>".join(html.escape(line) for line in page.verdict)
            + "</div>"
        )
    parts += [_section_html(section) for section in page.sections]
    if page.footer:
        parts.append(f"<footer>{html.escape(page.footer)}</footer>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


_IMG_SRC = re.compile(r'<img\b[^>]*\bsrc="([^"]*)"', re.IGNORECASE)


def image_sources(document: str) -> list[str]:
    """The ``src`` of every ``<img>`` of an HTML document, unescaped, in order."""
    return [html.unescape(source) for source in _IMG_SRC.findall(document)]
