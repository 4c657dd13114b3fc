"""The docs' relative links lead to files the repository holds (a report kept only on the
machine that wrote it, or caught by a .gitignore pattern, is a dead link for everyone else)."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")


def _shipped() -> set[str] | None:
    """Paths git tracks or would add (untracked, not ignored); None outside a git checkout."""
    try:
        listing = subprocess.run(
            ["git", "ls-files", "--cached", "--others", "--exclude-standard"],
            cwd=ROOT,
            capture_output=True,
            text=True,
            check=True,
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    return set(listing.splitlines())


def _relative_links(page: Path) -> list[str]:
    return [t for t in LINK.findall(page.read_text()) if "://" not in t and ":" not in t[:8]]


def _dead_links(pages: list[Path], root: Path, shipped: set[str] | None) -> list[str]:
    """``page -> target`` for each relative link to a file that is missing or unshipped."""
    dead = []
    for page in pages:
        for target in _relative_links(page):
            path = (page.parent / target).resolve()
            rel = path.relative_to(root).as_posix() if path.is_relative_to(root) else None
            present = path.exists() and (
                shipped is None
                or rel is None
                or rel in shipped
                or any(s.startswith(rel + "/") for s in shipped)
            )
            if not present:
                dead.append(f"{page.relative_to(root)} -> {target}")
    return dead


def test_relative_links_in_the_readme_and_docs_resolve():
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
    dead = _dead_links(pages, ROOT, _shipped())
    assert not dead, "dead or unshipped links:\n" + "\n".join(dead)


def test_the_link_check_sees_missing_and_unshipped_files(tmp_path):
    tmp_path = tmp_path.resolve()
    (tmp_path / "docs" / "results").mkdir(parents=True)
    (tmp_path / "docs" / "results" / "kept.md").write_text("local only")
    (tmp_path / "docs" / "shipped.md").write_text("in git")
    page = tmp_path / "docs" / "page.md"
    page.write_text(
        "[a](results/missing.md) [b](results/kept.md) [c](shipped.md#part) "
        "[d](https://example.org/x.md)"
    )
    shipped = {"docs/page.md", "docs/shipped.md"}
    assert _dead_links([page], tmp_path, shipped) == [
        "docs/page.md -> results/missing.md",
        "docs/page.md -> results/kept.md",
    ]
    assert _dead_links([page], tmp_path, None) == ["docs/page.md -> results/missing.md"]
