"""HTML building blocks of the reports: one self-contained page (inline CSS, images as data
URIs, links relative to the page's folder), every value escaped.

`GENERATOR` marks a page as ours: a report.html without it is a user's file and is never
replaced (`croptrack.report.output`).
"""

from __future__ import annotations

import base64
from collections.abc import Iterable, Sequence
from datetime import datetime, timezone
from html import escape

import croptrack

GENERATOR = '<meta name="generator" content="croptrack report">'
SIZE_MARK = "@@PAGE_SIZE@@"  # replaced by the page's own size once it is rendered

CSS = """
body{font:14px/1.45 system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:0;
color:#1d2327;background:#fff}
main{max-width:1100px;margin:0 auto;padding:16px 24px 40px}
h1{font-size:22px;margin:8px 0 4px}h2{font-size:17px;margin:28px 0 8px;
border-bottom:1px solid #dde3e8;padding-bottom:4px}
.sub{color:#5b6770;margin:0 0 12px}
table{border-collapse:collapse;margin:6px 0 10px}
th,td{border:1px solid #d5dce1;padding:4px 10px;text-align:left;vertical-align:top}
th{background:#eef3f6}td.n,th.n{text-align:right;font-variant-numeric:tabular-nums}
tr.total td{font-weight:600;background:#f6f8fa}
.status{display:inline-block;padding:1px 8px;border-radius:9px;color:#fff;font-weight:600}
.done{background:#2e7d32}.failed{background:#c62828}.interrupted{background:#ef6c00}
.pending,.skipped,.unknown{background:#607d8b}
.cols{display:flex;gap:0 40px}.cols>div{min-width:0}
@media (max-width:760px){.cols{flex-wrap:wrap}}.grid{display:flex;flex-wrap:wrap;gap:10px}
figure{margin:0}figcaption{color:#5b6770;font-size:12px}
img.plot{max-width:100%;height:auto}video{max-width:100%;background:#000}
ul.warn li{color:#8a4b00}pre{background:#f6f8fa;padding:8px;overflow:auto;font-size:12px}
.wide{overflow-x:auto}footer{color:#5b6770;font-size:12px;margin-top:30px}
"""


def page(title: str, subtitle: str, body: Iterable[str]) -> str:
    """A whole page; `body` is HTML already escaped. The footer states the page's size."""
    made = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    html = (
        f'<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n{GENERATOR}\n'
        f'<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f"<title>{escape(title)}</title>\n<style>{CSS}</style>\n</head>\n<body>\n<main>\n"
        f'<h1>{escape(title)}</h1>\n<p class="sub">{escape(subtitle)}</p>\n'
        + "\n".join(body)
        + f"\n<footer>Made by croptrack {escape(croptrack.__version__)} on {made}; this page "
        f"is {SIZE_MARK}, self-contained (no network).</footer>\n</main>\n</body>\n</html>\n"
    )
    size = len(html.encode("utf-8")) - len(SIZE_MARK)
    return html.replace(SIZE_MARK, f"{size / 1024:.0f} KB" if size >= 10240 else f"{size} bytes")


def section(heading: str, *parts: str, id_: str | None = None) -> str:
    """An <h2> and its content."""
    anchor = f' id="{escape(id_)}"' if id_ else ""
    return f"<section{anchor}>\n<h2>{escape(heading)}</h2>\n" + "\n".join(parts) + "\n</section>"


def cell(value: object) -> str:
    """A table cell; numbers right-aligned, floats to 2 decimals."""
    if isinstance(value, bool) or value is None:
        return f"<td>{escape(str(value if value is not None else ''))}</td>"
    if isinstance(value, int | float):
        text = f"{value:.2f}" if isinstance(value, float) else str(value)
        return f'<td class="n">{text}</td>'
    if isinstance(value, Raw):
        return f"<td>{value.html}</td>"
    return f"<td>{escape(str(value))}</td>"


class Raw:
    """HTML that is already escaped (a link), for a table cell."""

    def __init__(self, html: str) -> None:
        self.html = html


def table(
    header: Sequence[str],
    rows: Iterable[Sequence[object]],
    *,
    id_: str | None = None,
    total: Sequence[object] | None = None,
) -> str:
    """A table (scrolled sideways where it is wider than the page); `total` is a last, bold
    row."""
    anchor = f' id="{escape(id_)}"' if id_ else ""
    head = "".join(f"<th>{escape(h)}</th>" for h in header)
    body = ["<tr>" + "".join(cell(v) for v in row) + "</tr>" for row in rows]
    if total is not None:
        body.append('<tr class="total">' + "".join(cell(v) for v in total) + "</tr>")
    rows_html = "\n".join(body)
    return f'<div class="wide"><table{anchor}>\n<tr>{head}</tr>\n{rows_html}\n</table></div>'


def link(href: str, text: str | None = None) -> Raw:
    """A relative link (the page travels with its folder)."""
    return Raw(f'<a href="{escape(href)}">{escape(text if text is not None else href)}</a>')


def columns(*parts: str) -> str:
    """Blocks side by side where the page is wide enough, one under another where not."""
    return '<div class="cols">' + "".join(f"<div>{p}</div>" for p in parts) + "</div>"


def links(hrefs: Iterable[str]) -> str:
    """A bulleted list of relative links."""
    return "<ul>" + "".join(f"<li>{link(h).html}</li>" for h in hrefs) + "</ul>"


def status(value: str) -> str:
    """A coloured status badge."""
    kind = value if value in ("done", "failed", "interrupted", "pending", "skipped") else "unknown"
    return f'<span class="status {kind}">{escape(value)}</span>'


def image(data: bytes, alt: str, *, mime: str = "image/png", css: str = "plot") -> str:
    """An <img> holding `data` inline (base64)."""
    uri = f"data:{mime};base64,{base64.b64encode(data).decode('ascii')}"
    return f'<img class="{css}" alt="{escape(alt)}" src="{uri}">'


def items(lines: Iterable[str], css: str = "") -> str:
    """A bulleted list of plain-text lines."""
    cls = f' class="{css}"' if css else ""
    return f"<ul{cls}>" + "".join(f"<li>{escape(line)}</li>" for line in lines) + "</ul>"


def paragraph(text: str) -> str:
    return f"<p>{escape(text)}</p>"
