"""Every relative Markdown link in README.md and docs/*.md points at a file that exists and, with a #fragment, at a
heading of that file (GitHub's anchor rules), so the README's map of the docs pages and their cross-links stay whole."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
_FENCE = re.compile(r"^(```|~~~).*?^\1", flags=re.S | re.M)
_CODE = re.compile(r"`[^`\n]*`")
_LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
_HEADING = re.compile(r"^#{1,6}\s+(.*?)\s*#*\s*$", flags=re.M)


def _prose(text: str) -> str:
    """The text outside fenced code blocks (a link-like string inside code is not a link)."""
    return _FENCE.sub("", text)


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped (word characters, spaces and hyphens kept),
    each space a hyphen."""
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading)  # a link in a heading anchors by its text
    return re.sub(r"[^\w\- ]", "", text.strip().lower()).replace(" ", "-")


def anchors(text: str) -> set[str]:
    """Every heading anchor of a page, repeated headings numbered -1, -2, ... as GitHub does."""
    seen: dict[str, int] = {}
    out = set()
    for heading in _HEADING.findall(_prose(text)):
        base = slug(heading)
        n = seen.get(base, 0)
        out.add(base if n == 0 else f"{base}-{n}")
        seen[base] = n + 1
    return out


def broken_links(page: Path) -> list[str]:
    """The relative links of one page whose file or anchor does not exist."""
    text = page.read_text(encoding="utf-8")
    bad = []
    for target in _LINK.findall(_CODE.sub("", _prose(text))):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target) or target.startswith("//"):
            continue  # an absolute URL (https:, mailto:): not a file of the repository
        path, _, fragment = target.partition("#")
        dest = (page.parent / path).resolve() if path else page
        if not dest.exists():
            bad.append(f"{target}: no file {dest.relative_to(ROOT) if dest.is_relative_to(ROOT) else dest}")
        elif fragment and dest.suffix == ".md" and fragment not in anchors(dest.read_text(encoding="utf-8")):
            bad.append(f"{target}: no heading with anchor #{fragment}")
    return bad


def test_slug_follows_githubs_anchor_rules():
    assert slug("Predictor (`coiler/predictor/`)") == "predictor-coilerpredictor"
    assert slug("The paper's Table 2, reproduced on the simulated cell") == "the-papers-table-2-reproduced-on-the-simulated-cell"
    assert slug("Executors (`executor: thread | process`)") == "executors-executor-thread--process"
    assert slug("(c) DEFORM DLO2–5 (every variant, seeds 0 and 1)") == "c-deform-dlo25-every-variant-seeds-0-and-1"
    assert anchors("# A\n## A\n```\n# not a heading\n```\n## A\n") == {"a", "a-1", "a-2"}


def test_the_checker_finds_a_broken_file_and_a_broken_anchor(tmp_path):
    (tmp_path / "other.md").write_text("# Other page\n\n## A section\n", encoding="utf-8")
    page = tmp_path / "page.md"
    page.write_text("# Page\n\n[ok](other.md#a-section) [ok](#page) [ok](https://example.org/x) `[code](nowhere.md)`\n"
                    "[gone](missing.md) [bad anchor](other.md#no-such-section) [bad](#nope)\n"
                    "```\n[in a fence](fenced.md)\n```\n", encoding="utf-8")
    assert [b.split(":")[0] for b in broken_links(page)] == ["missing.md", "other.md#no-such-section", "#nope"]


@pytest.mark.parametrize("page", PAGES, ids=[p.relative_to(ROOT).as_posix() for p in PAGES])
def test_every_relative_link_resolves(page):
    assert broken_links(page) == []


def test_the_readme_links_every_docs_page():
    linked = {m.partition("#")[0] for m in _LINK.findall(_prose((ROOT / "README.md").read_text(encoding="utf-8")))}
    pages = {p.relative_to(ROOT).as_posix() for p in (ROOT / "docs").glob("*.md")}
    assert pages - linked == set()
