r"""``index.html``: the report document as one self-contained HTML file.

Self-contained means no external request at all: the stylesheet is inline and every image (PNG figures, GIF
episodes) is embedded as a base64 ``data:`` URI, so the file can be mailed or archived alone. Tables come from
the same pipe-table markdown as ``report.md`` (parsed here, cell text HTML-escaped), so the two never
disagree.

A small inline script stamps ``data-images-decoded="<count>"`` on ``<body>`` once the page has loaded: the
number of images the browser actually decoded (``naturalWidth > 0``). The headless-Chromium test reads it from
``--dump-dom``; a reader never sees it. To check a report in a real browser by hand::

    chromium --headless --no-sandbox --disable-gpu --disable-background-networking \
        --disable-component-update --disable-sync --no-first-run --user-data-dir=$(mktemp -d) \
        --dump-dom file://$PWD/reports/x/index.html | grep -o 'data-images-decoded="[0-9]*"'
    chromium ...same flags... --window-size=1280,2400 --screenshot=page.png file://$PWD/reports/x/index.html
"""

from __future__ import annotations

import base64
import html
from pathlib import Path
from typing import Any

MIME = {".png": "image/png", ".gif": "image/gif", ".jpg": "image/jpeg", ".jpeg": "image/jpeg"}
STYLE = """
body { font-family: system-ui, sans-serif; max-width: 1200px; margin: 2em auto; padding: 0 1em; color: #222; }
table { border-collapse: collapse; margin: 0.5em 0 0.2em; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; }
th { background: #f2f2f2; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
li.regression { color: #b00020; font-weight: 600; }
li.improvement { color: #1b5e20; font-weight: 600; }
li.no-significant-change, li.undefined { color: #444; }
p.note, figcaption { color: #555; font-size: 0.85em; }
img { max-width: 100%; height: auto; }
figure { margin: 1em 0; }
figure.animation { display: inline-block; vertical-align: top; margin: 0.5em 1.5em 0.5em 0; max-width: 46em; }
figure.animation img { image-rendering: auto; border: 1px solid #ddd; }
p.lead { font-size: 1.15em; font-weight: 600; background: #f4f7fb; border-left: 4px solid #1f5fbf;
         padding: 0.6em 0.9em; }
"""
SELF_CHECK = """
window.addEventListener("load", function () {
  var decoded = Array.prototype.filter.call(document.images, function (im) { return im.naturalWidth > 0; });
  document.body.setAttribute("data-images-decoded", String(decoded.length));
});
"""


def render_html(title: str, sections: list[dict[str, Any]], root: str | Path) -> str:
    """The report as an HTML string; image paths in ``sections`` are read relative to ``root``."""
    root = Path(root)
    parts = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
             f"<title>{html.escape(title)}</title><style>{STYLE}</style><script>{SELF_CHECK}</script></head>",
             "<body>", f"<h1>{html.escape(title)}</h1>"]
    for section in sections:
        parts.append(f"<section><h2>{html.escape(section['title'])}</h2>")
        parts += [_block(block, root) for block in section["blocks"]]
        parts.append("</section>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


def _block(block: dict[str, Any], root: Path) -> str:
    kind = block["type"]
    if kind == "paragraph":
        return f"<p>{html.escape(block['text'])}</p>"
    if kind == "lead":
        return f'<p class="lead">{html.escape(block["text"])}</p>'
    if kind == "list":
        return "<ul>" + "".join(f"<li>{html.escape(item)}</li>" for item in block["items"]) + "</ul>"
    if kind == "findings":
        if not block["items"]:
            return "<p>No before/after comparison was possible.</p>"
        items = [f'<li class="{f["change"].replace(" ", "-")}">{html.escape(f["text"])}</li>'
                 for f in block["items"]]
        return '<ul class="findings">' + "".join(items) + "</ul>"
    if kind == "table":
        note = f'<p class="note">{html.escape(block["note"])}</p>' if block.get("note") else ""
        return f"<h3>{html.escape(block['title'])}</h3>" + table_html(block["markdown"]) + note
    if kind in ("image", "animation"):
        caption = html.escape(block["caption"])
        css = ' class="animation"' if kind == "animation" else ""
        return (f'<figure{css}><img src="{data_uri(root / block["path"])}" alt="{caption}">'
                f"<figcaption>{caption}</figcaption></figure>")
    raise ValueError(f"unknown report block type {kind!r}")


def table_html(markdown: str) -> str:
    """A pipe table (header row, ``|---|---:|`` rule, body rows) as an HTML ``<table>``; right-aligned columns
    (``---:``) get ``class="num"``."""
    lines = [line.strip() for line in markdown.strip().splitlines() if line.strip().startswith("|")]
    if len(lines) < 2:
        raise ValueError("a pipe table needs a header and a rule line")
    header, rule, body = _cells(lines[0]), _cells(lines[1]), [_cells(line) for line in lines[2:]]
    numeric = [cell.endswith(":") for cell in rule]
    head = "".join(f"<th>{html.escape(c)}</th>" for c in header)
    cell = ['<td class="num">' if right else "<td>" for right in numeric]
    rows = ["<tr>" + "".join(f"{cell[i]}{html.escape(c)}</td>" for i, c in enumerate(row)) + "</tr>"
            for row in body]
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(rows)}</tbody></table>"


def _cells(line: str) -> list[str]:
    return [cell.strip() for cell in line.strip().strip("|").split("|")]


def data_uri(path: str | Path) -> str:
    """``data:<mime>;base64,<bytes>`` of an image file."""
    path = Path(path)
    mime = MIME.get(path.suffix.lower())
    if mime is None:
        raise ValueError(f"{path}: cannot embed images of type {path.suffix!r} (known: {', '.join(MIME)})")
    return f"data:{mime};base64,{base64.b64encode(path.read_bytes()).decode('ascii')}"
