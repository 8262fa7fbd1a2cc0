"""``report.md``: the report document (:mod:`focalad_rl.report.document`) as GitHub-flavoured markdown.

Images are linked by their path relative to the report directory (``figures/...``), so the file reads
correctly next to its ``figures/`` folder; ``index.html`` is the self-contained variant.
"""

from __future__ import annotations

from typing import Any


def render_markdown(title: str, sections: list[dict[str, Any]]) -> str:
    """The whole report as one markdown string (ends with a newline)."""
    out = [f"# {title}", ""]
    for section in sections:
        out += [f"## {section['title']}", ""]
        for block in section["blocks"]:
            out += _block(block) + [""]
    return "\n".join(out).rstrip() + "\n"


def _block(block: dict[str, Any]) -> list[str]:
    kind = block["type"]
    if kind == "paragraph":
        return [block["text"]]
    if kind == "lead":
        return [f"**{block['text']}**"]
    if kind == "list":
        return [f"- {item}" for item in block["items"]]
    if kind == "findings":
        if not block["items"]:
            return ["No before/after comparison was possible."]
        return [f"- {'**' + f['text'] + '**' if f['change'] == 'regression' else f['text']}"
                for f in block["items"]]
    if kind == "table":
        lines = [f"**{block['title']}**", "", block["markdown"]]
        return lines + (["", block["note"]] if block.get("note") else [])
    if kind in ("image", "animation"):
        return [f"![{block['caption']}]({block['path']})", "", f"*{block['caption']}*"]
    raise ValueError(f"unknown report block type {kind!r}")
