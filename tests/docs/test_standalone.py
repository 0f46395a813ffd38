"""The repository stands alone: no file refers to a file outside it, and every relative link of a
Markdown page resolves to a file of the repository (checked on the files git tracks or would track,
the way a fresh clone sees them)."""
import re
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]

# Names of the project's former outside companions (a directory beside the checkout); written split
# so that this file does not match itself.
SHARED = "sha" + "red"
OUTSIDE = [re.compile(p) for p in (r"\.\./" + SHARED, r"\b" + SHARED + "/", r"\bMODEL" + r"\.md",
                                   r"\bINTERFACES" + r"\.md", r"\bseeds" + "/0")]
LINK = re.compile(r"\]\(([^)\s]+)\)")


def _files():
    out = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard"], cwd=REPO,
                         check=True, capture_output=True, text=True).stdout.split("\n")
    return [REPO / f for f in out if f and (REPO / f).is_file()]


def _text(path):
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        return None     # binary (figures, wheels): no references to read


def test_no_reference_to_files_outside_the_repository():
    hits = []
    for path in _files():
        text = _text(path)
        if text is None:
            continue
        for n, line in enumerate(text.splitlines(), 1):
            if any(p.search(line) for p in OUTSIDE):
                hits.append(f"{path.relative_to(REPO)}:{n}: {line.strip()[:100]}")
    assert not hits, "references to files outside the repository:\n" + "\n".join(hits)


def _markdown_pages():
    return sorted(p for p in _files() if p.suffix == ".md")


@pytest.mark.parametrize("page", _markdown_pages(), ids=lambda p: str(p.relative_to(REPO)))
def test_relative_links_resolve(page):
    broken = []
    for target in LINK.findall(page.read_text(encoding="utf-8")):
        if re.match(r"[a-z]+:", target) or target.startswith("#"):
            continue            # a URL or an anchor of the same page
        path = target.split("#", 1)[0]
        if not (page.parent / path).exists():
            broken.append(target)
    assert not broken, f"{page.relative_to(REPO)}: links to missing files: {broken}"


def test_readme_is_an_introduction_of_at_most_150_lines():
    """Issue 22: a newcomer reads the README in five minutes; the reference lives in docs/."""
    lines = (REPO / "README.md").read_text(encoding="utf-8").splitlines()
    assert len(lines) <= 150, f"README.md has {len(lines)} lines; move reference text into docs/"
