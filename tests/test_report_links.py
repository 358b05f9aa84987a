"""Every committed results index (reports/results/**/index.md and index.html) links only files that exist, and
its in-page anchors name headings that exist (GitHub's heading ids for Markdown, the page's ids for HTML)."""

import re
import unicodedata
from pathlib import Path
from urllib.parse import unquote

import pytest

RESULTS = Path(__file__).resolve().parents[1] / "reports" / "results"
pytestmark = pytest.mark.fast  # make test-fast
INDEXES = sorted(RESULTS.rglob("index.md")) + sorted(RESULTS.rglob("index.html"))


def github_id(heading: str) -> str:
    """GitHub's heading id: lower case, only letters, marks, digits, '_', '-' and spaces kept, spaces as '-'."""
    kept = "".join(c for c in heading.lower() if c in " -_" or unicodedata.category(c)[0] in "LMN")
    return kept.replace(" ", "-")


def markdown_targets(text: str) -> tuple[list[str], set[str]]:
    links = re.findall(r"\]\(([^)\s]+)\)", text)
    ids, seen = set(), {}
    for line in text.splitlines():
        m = re.match(r"^#{1,6} (.*)$", line)
        if m:
            a = github_id(m.group(1).strip())
            n = seen.get(a, 0)
            seen[a] = n + 1
            ids.add(a if n == 0 else f"{a}-{n}")
    return links, ids


def html_targets(text: str) -> tuple[list[str], set[str]]:
    return re.findall(r"(?:href|src)='([^']+)'", text), set(re.findall(r"id='([^']+)'", text))


def broken(index: Path) -> list[str]:
    text = index.read_text()
    links, ids = (markdown_targets if index.suffix == ".md" else html_targets)(text)
    bad = []
    for link in links:
        if re.match(r"^[a-z]+:", link):  # http:, mailto:, ...: not a file of the repository
            continue
        path, _, frag = link.partition("#")
        if path and not (index.parent / unquote(path)).is_file():
            bad.append(f"{link} (no such file)")
        elif not path and unquote(frag) not in ids:
            bad.append(f"{link} (no such heading)")
    return bad


@pytest.mark.parametrize("index", INDEXES, ids=[str(p.relative_to(RESULTS)) for p in INDEXES])
def test_committed_index_has_no_broken_link(index):
    assert broken(index) == []


def test_the_walk_finds_indexes_and_catches_a_broken_link(tmp_path):
    assert INDEXES, "no committed reports/results/**/index.md"
    (tmp_path / "here.png").write_bytes(b"x")
    md = tmp_path / "index.md"
    md.write_text("# A report\n\n## Table 1: td3_caher\n\n[ok](here.png) [ok](#table-1-td3_caher) [gone](gone.png) "
                  "[gone](#table-1-td3caher)\n")
    assert broken(md) == ["gone.png (no such file)", "#table-1-td3caher (no such heading)"]
