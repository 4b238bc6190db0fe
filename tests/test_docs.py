"""The user docs stay scannable: a short README, no tracker numbers, and every relative link resolves."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from conftest import ROOT

README = ROOT / "README.md"
DOCS = sorted([README, *(ROOT / "docs").glob("*.md")])
LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
ISSUE = re.compile(r"\b(?:issues?|PR|pull requests?) #?\d+", re.I)
HASH_NUMBER = re.compile(r"(?<![\w&])#\d+\b")


def _without_fences(text: str) -> str:
    return re.sub(r"^(```|~~~).*?^\1[^\n]*$", "", text, flags=re.S | re.M)


def _prose(text: str) -> str:
    """The text outside fenced code blocks and inline code spans."""
    return re.sub(r"(`+)(?!`).+?(?<!`)\1(?!`)", "``", _without_fences(text), flags=re.S)


def _slug(heading: str) -> str:
    """GitHub's anchor for a Markdown heading."""
    heading = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading.strip().lower())
    return re.sub(r"[^\w\- ]", "", heading).replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    anchors, counts = set(), {}
    for line in _without_fences(path.read_text()).splitlines():
        if match := re.match(r"#{1,6}\s+(.+?)\s*#*\s*$", line):
            slug = _slug(match.group(1))
            n = counts.get(slug, 0)
            anchors.add(slug if n == 0 else f"{slug}-{n}")
            counts[slug] = n + 1
    return anchors


def test_there_are_docs_beside_the_readme():
    names = {p.name for p in DOCS}
    assert {"README.md", "index.md", "guide.md", "results.md"} <= names


def test_the_readme_is_short_enough_to_scan():
    lines = README.read_text().splitlines()
    assert len(lines) <= 200, f"README.md has {len(lines)} lines; move detail into docs/"


@pytest.mark.parametrize("path", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_user_docs_name_no_issue_numbers(path):
    text = path.read_text()
    assert not ISSUE.findall(text), f"{path.name}: say what changed, not which issue: {ISSUE.findall(text)}"
    prose = re.sub(r"\]\([^)]*\)", "]()", _prose(text))  # a link's target (an anchor) is not prose
    assert not HASH_NUMBER.findall(prose), f"{path.name}: {HASH_NUMBER.findall(prose)}"


@pytest.mark.parametrize("path", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_resolves(path):
    links = LINK.findall(_prose(path.read_text()))
    broken = []
    for link in links:
        if re.match(r"[a-z][a-z0-9+.-]*:", link, re.I):  # https:, mailto: ...
            continue
        target, _, anchor = link.partition("#")
        file = (path.parent / target).resolve() if target else path
        if not file.exists():
            broken.append(link)
        elif anchor and file.suffix == ".md" and anchor.lower() not in _anchors(file):
            broken.append(f"{link} (no such heading)")
    assert not broken, f"{path.relative_to(ROOT)}: broken links {broken}"
