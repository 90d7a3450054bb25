"""HTML building blocks of the report: every value from the data is escaped here.

Values are formatted by :func:`fmt` and escaped by :func:`esc`; the only markup that is not
escaped is the one these functions write themselves.
"""

from __future__ import annotations

import html
import math
from collections.abc import Mapping, Sequence
from typing import Any

from matplotlib.figure import Figure

from ._common import png_data_uri

CSS = """
body { font: 14px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, sans-serif;
       color: #1d232b; margin: 0 auto; padding: 1.2em 2em 3em; max-width: 1180px; }
h1 { font-size: 1.6em; margin: 0.2em 0 0.1em; }
h2 { font-size: 1.25em; margin-top: 2em; border-bottom: 1px solid #d5dbe3; }
h3 { font-size: 1.05em; margin: 1.2em 0 0.4em; }
p.sub, figcaption, caption, p.note { color: #56606d; }
p.warning { color: #8a4b00; }
p.headline { font-size: 1.1em; background: #eef6ee; border-left: 4px solid #3a9a4a;
             padding: 0.5em 0.8em; }
nav { font-size: 0.92em; margin: 0.8em 0; }
nav a { margin-right: 1em; color: #2b5c9e; text-decoration: none; }
table { border-collapse: collapse; margin: 0.4em 0 1em; font-size: 0.92em; }
caption { caption-side: top; text-align: left; padding-bottom: 0.3em; }
th, td { border: 1px solid #d5dbe3; padding: 0.2em 0.6em; text-align: left;
         vertical-align: top; }
th { background: #f2f5f8; font-weight: 600; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
tr.best td, tr.selected td { background: #fff4cf; font-weight: 600; }
tr.chosen td { background: #dce9fb; }
tr.final td { background: #fbdcdc; font-weight: 600; }
.cards { display: flex; flex-wrap: wrap; gap: 1.2em; }
.cards > div { flex: 1 1 260px; }
figure { margin: 1em 0; }
figure img { max-width: 100%; height: auto; border: 1px solid #e3e7ec; }
details { margin: 0.5em 0 1em; }
summary { cursor: pointer; color: #2b5c9e; }
"""


def esc(value: Any) -> str:
    """The formatted value, HTML-escaped (quotes included)."""
    return html.escape(fmt(value), quote=True)


def fmt(value: Any) -> str:
    """A value as report text: 4 significant digits, ``–`` for missing, lists joined."""
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return "–" if math.isnan(value) else f"{value:.4g}"
    if isinstance(value, Mapping):
        return ", ".join(f"{k}={fmt(v)}" for k, v in value.items()) or "–"
    if isinstance(value, list | tuple):
        return ", ".join(fmt(v) for v in value) or "–"
    return str(value)


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def table(
    headers: Sequence[str] | None,
    rows: Sequence[Sequence[Any]],
    *,
    caption: str | None = None,
    row_classes: Sequence[str | None] | None = None,
) -> str:
    """An HTML table (no header row when ``headers`` is None); every header, cell and the
    caption are escaped."""
    head = (
        "<thead><tr>" + "".join(f"<th>{esc(h)}</th>" for h in headers) + "</tr></thead>"
        if headers is not None
        else ""
    )
    body = []
    for k, row in enumerate(rows):
        cls = row_classes[k] if row_classes else None
        cells = "".join(
            f'<td class="num">{esc(v)}</td>' if _is_number(v) else f"<td>{esc(v)}</td>"
            for v in row
        )
        body.append(f'<tr class="{esc(cls)}">{cells}</tr>' if cls else f"<tr>{cells}</tr>")
    cap = f"<caption>{esc(caption)}</caption>" if caption else ""
    return f"<table>{cap}{head}<tbody>{''.join(body)}</tbody></table>"


def key_values(items: Mapping[str, Any] | Sequence[tuple[str, Any]], caption: str) -> str:
    """A two-column table of names and values."""
    pairs = list(items.items()) if isinstance(items, Mapping) else list(items)
    return table(None, pairs, caption=caption)


def figure(fig: Figure, caption: str) -> str:
    """A figure as an inline PNG with an escaped caption (also its alt text)."""
    return (
        f'<figure><img src="{png_data_uri(fig)}" alt="{esc(caption)}">'
        f"<figcaption>{esc(caption)}</figcaption></figure>"
    )


def paragraph(text: str, cls: str | None = None) -> str:
    attr = f' class="{esc(cls)}"' if cls else ""
    return f"<p{attr}>{esc(text)}</p>"


def details(summary: str, body: str) -> str:
    """A collapsed block (native HTML, no script)."""
    return f"<details><summary>{esc(summary)}</summary>{body}</details>"


def section(anchor: str, title: str, parts: Sequence[str]) -> str:
    return f'<section id="{esc(anchor)}"><h2>{esc(title)}</h2>{"".join(parts)}</section>'


def document(title: str, header: str, sections: Sequence[tuple[str, str, str]]) -> str:
    """The whole page: head with inline CSS, a header, a contents line and the sections
    (``(anchor, title, html)``)."""
    nav = "".join(f'<a href="#{esc(anchor)}">{esc(name)}</a>' for anchor, name, _ in sections)
    body = "".join(part for _, _, part in sections)
    return (
        "<!DOCTYPE html>\n"
        '<html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f"<title>{esc(title)}</title><style>{CSS}</style></head>"
        f"<body>{header}<nav>{nav}</nav>{body}</body></html>\n"
    )
