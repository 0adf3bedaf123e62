"""The README is a front page and every relative link in it and in docs/ resolves."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
SUBSYSTEM_DOCS = ("design-import", "camera-and-simulator", "perception", "state-and-agents",
                  "planning-and-execution", "service-and-crew-access", "updates-and-the-box",
                  "fleet", "safety", "benchmarks", "canopen")
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")
FENCE = re.compile(r"^```.*?^```", re.M | re.S)
INLINE_CODE = re.compile(r"`[^`\n]*`")
HTML_ANCHOR = re.compile(r"<a\s+(?:id|name)=\"([^\"]+)\"")


def markdown_files() -> list[Path]:
    return [ROOT / "README.md", *sorted(DOCS.glob("*.md"))]


def slug(heading: str) -> str:
    """GitHub's anchor for a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = heading.strip().lower()
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def anchors(path: Path) -> set[str]:
    text = FENCE.sub("", path.read_text(encoding="utf-8"))
    found: set[str] = set(HTML_ANCHOR.findall(text))  # <a id="load"></a> before a paragraph
    for line in text.splitlines():
        match = re.match(r"#{1,6}\s+(.*)", line)
        if match:
            base = slug(match.group(1))
            name, n = base, 1
            while name in found:
                name, n = f"{base}-{n}", n + 1
            found.add(name)
    return found


def links(path: Path) -> list[str]:
    text = INLINE_CODE.sub("", FENCE.sub("", path.read_text(encoding="utf-8")))
    return [target for target in LINK.findall(text)
            if not re.match(r"[a-z][a-z0-9+.-]*:", target)]


def test_slug_is_githubs() -> None:
    assert slug("Product pipeline (`PerceptionSettings.fast = True`, the default)") == \
        "product-pipeline-perceptionsettingsfast--true-the-default"
    assert slug("Headline figures beside the paper's") == "headline-figures-beside-the-papers"


@pytest.mark.parametrize("path", markdown_files(), ids=lambda p: p.relative_to(ROOT).as_posix())
def test_relative_links_resolve(path: Path) -> None:
    broken = []
    for target in links(path):
        file_part, _, anchor = target.partition("#")
        dest = (path.parent / file_part).resolve() if file_part else path
        if not dest.exists():
            broken.append(f"{target}: no such file")
        elif anchor and dest.suffix == ".md" and anchor not in anchors(dest):
            broken.append(f"{target}: no heading #{anchor} in {dest.relative_to(ROOT)}")
    assert not broken, f"{path.relative_to(ROOT)}: " + "; ".join(broken)


def test_readme_is_a_front_page() -> None:
    lines = (ROOT / "README.md").read_text(encoding="utf-8").splitlines()
    assert len(lines) <= 300, f"README.md has {len(lines)} lines (a front page: 300 at most)"
    readme_links = set(links(ROOT / "README.md"))
    for name in SUBSYSTEM_DOCS:
        assert (DOCS / f"{name}.md").is_file(), f"docs/{name}.md is missing"
        assert f"docs/{name}.md" in readme_links, f"README.md does not link docs/{name}.md"


@pytest.mark.parametrize("name", SUBSYSTEM_DOCS)
def test_subsystem_doc_says_what_it_is_for(name: str) -> None:
    text = (DOCS / f"{name}.md").read_text(encoding="utf-8")
    head = "\n".join(text.splitlines()[:20])
    assert text.startswith("# "), f"docs/{name}.md does not start with a title"
    assert "What it is for" in head and "Entry points" in head, \
        f"docs/{name}.md does not start with what it is for and its entry points"
