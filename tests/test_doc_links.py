"""Every relative markdown link in the README, docs/, the model cards and experiments/ points at a file or folder
of the repository (moving a result or a study must move its links too)."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LINK = re.compile(r"\]\(([^)\s]+)\)")
PAGES = [ROOT / "README.md", *(ROOT / "docs").rglob("*.md"), *(ROOT / "pretrained").glob("*/README.md"),
         *(ROOT / "experiments").rglob("*.md")]


def _relative_links(page: Path) -> list[tuple[int, str]]:
    """(line number, target without its #anchor) of every link that is not a URL or an in-page anchor."""
    links = []
    for number, line in enumerate(page.read_text().splitlines(), start=1):
        for target in LINK.findall(line):
            if not re.match(r"[a-z][a-z0-9+.-]*:", target) and not target.startswith("#"):
                links.append((number, target.split("#", 1)[0]))
    return links


def _broken(page: Path) -> list[str]:
    return [f"{page.relative_to(page.parents[1])}:{number}: {target}" for number, target in _relative_links(page)
            if not (page.parent / target).resolve().exists()]


def test_the_check_finds_a_broken_link_and_passes_good_ones(tmp_path):
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "there.md").write_text("x")
    page = tmp_path / "docs" / "page.md"
    page.write_text("[ok](there.md#a) [up](../docs/) [web](https://example.org) [anchor](#x)\n[gone](../missing.md)\n")
    assert _broken(page) == ["docs/page.md:2: ../missing.md"]


def test_every_relative_markdown_link_resolves():
    assert (ROOT / "experiments" / "README.md") in PAGES and (ROOT / "docs" / "results" / "summary.md") in PAGES
    assert [line for page in PAGES for line in _broken(page)] == []
