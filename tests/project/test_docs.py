"""The docs' relative links lead to files the repository holds (a report kept only on the
machine that wrote it, or caught by a .gitignore pattern, is a dead link for everyone else)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from tests.helpers import run_module

ROOT = Path(__file__).resolve().parents[2]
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
    pages += sorted((ROOT / "experiments").rglob("*.md"))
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


def test_the_generated_reference_pages_are_current():
    import runpy

    generate = runpy.run_path(str(ROOT / "docs" / "generate.py"), run_name="docgen")
    assert generate["main"](["--check"]) == 0, "run: python docs/generate.py"


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """The docs site, built strictly (a warning fails the build)."""
    out = tmp_path_factory.mktemp("site")
    run_module("mkdocs", "build", "--strict", "--site-dir", str(out))
    return out


def test_the_docs_build_strictly_with_the_generated_reference(site):
    api = (site / "api.html").read_text()
    assert "select_sensors" in api and "DataConfig" in api  # from the numpydoc docstrings
    assert "data.params" in (site / "run-files.html").read_text()
    assert "imuopt select" in (site / "cli.html").read_text()


@pytest.fixture(scope="module")
def served(site):
    """The built site on a loopback HTTP server of the test's own."""
    import functools
    import http.server
    import threading

    class Quiet(http.server.SimpleHTTPRequestHandler):
        def log_message(self, *args):  # no request lines in the test output
            pass

    server = http.server.ThreadingHTTPServer(
        ("127.0.0.1", 0), functools.partial(Quiet, directory=str(site))
    )
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{server.server_address[1]}"
    server.shutdown()


#: The pages a new user meets first, and one benchmark report the site publishes.
PAGES = ["index.html", "getting-started.html", "results/sim_to_real.html"]


@pytest.mark.integration
def test_the_site_loads_in_a_real_browser(served):
    from urllib.error import HTTPError
    from urllib.request import urlopen

    from placement.core.errors import InputError
    from placement.deploy.sheet import headless_chromium

    try:
        driver = headless_chromium()
    except InputError as exc:
        pytest.skip(f"{exc} (.ci/run installs them)")
    problems, checked = [], set()
    try:
        for page in PAGES:
            driver.get(f"{served}/{page}")
            assert driver.title, page
            for entry in driver.get_log("browser"):
                if entry["level"] == "SEVERE":
                    problems.append(f"{page}: console: {entry['message']}")
            broken = driver.execute_script(
                "return Array.from(document.images)"
                ".filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.src)"
            )
            problems += [f"{page}: image did not load: {src}" for src in broken]
            links = driver.execute_script(
                "return Array.from(document.querySelectorAll('a[href]')).map(a => a.href)"
            )
            for link in links:
                target = link.split("#")[0]
                if not target.startswith(served) or target in checked:
                    continue
                checked.add(target)
                try:
                    urlopen(target, timeout=10).close()
                except HTTPError as exc:
                    problems.append(f"{page}: broken link {target} ({exc.code})")
    finally:
        driver.quit()
    assert not problems, "\n".join(problems)
    assert len(checked) > 10  # it did follow the navigation


def test_the_concepts_page_lists_the_import_contracts_layers():
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover
        import tomli as tomllib
    contract = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]
    layers = [" | ".join(p.strip() for p in layer.split("|")) for layer in
              contract["contracts"][0]["layers"]]  # fmt: skip
    text = (ROOT / "docs" / "concepts.md").read_text().split("## Layers", 1)[1]
    block = text.split("```")[1]
    listed = [
        line.split("  ")[0].strip()
        for line in block.splitlines()
        if line.strip() and not line.startswith(" ")
    ]
    assert listed == layers


#: phrases of a lab notebook, not of a user page (the history goes to experiments/ and the
#: CHANGELOG)
HISTORY = ("this stop", "earlier run", "before this release", "first version of",
           "earlier the same day", "in this session", "the issue's")  # fmt: skip


def test_no_user_page_tells_the_history_of_its_figures():
    pages = sorted((ROOT / "docs").glob("*.md")) + sorted((ROOT / "docs" / "howto").glob("*.md"))
    pages.append(ROOT / "README.md")
    found = []
    for page in pages:
        text = page.read_text().lower()
        found += [f"{page.name}: {p!r}" for p in HISTORY if p in text]
        # a commit id: seven or more hex digits, with a letter and a digit, in backticks
        found += [f"{page.name}: commit {m}" for m in re.findall(r"`([0-9a-f]{7,40})`", text)
                  if re.search(r"[a-f]", m) and re.search(r"[0-9]", m)]  # fmt: skip
    assert not found, found


def test_every_module_is_in_a_layer_of_the_import_contract():
    """lint-imports checks only the modules its layers name: none may be left out."""
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover
        import tomli as tomllib
    contract = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]
    named = [m.strip() for layer in contract["contracts"][0]["layers"] for m in layer.split("|")]
    for package in ("placement", "surrogates", "strategies", "benchmarks"):
        for path in (ROOT / package).rglob("*.py"):
            module = ".".join(path.relative_to(ROOT).with_suffix("").parts)
            module = module.removesuffix(".__init__")
            if module == "placement":
                continue  # the root package: its __init__ re-exports the API lazily
            assert any(module == n or module.startswith(n + ".") for n in named), module


def test_nothing_in_the_package_imports_the_experiments():
    for package in ("placement", "surrogates", "strategies", "benchmarks"):
        for path in (ROOT / package).rglob("*.py"):
            assert "experiments" not in re.findall(r"^\s*(?:from|import) (\w+)", path.read_text(),
                                                   re.M), path  # fmt: skip


def test_release_files_say_one_version_and_cite_the_paper(capsys):
    """LICENSE, CHANGELOG.md and CITATION.cff exist; the version is one (the package's, the
    CLI's, the citation's); the citation carries the fields CFF 1.2 requires and the paper."""
    from importlib.metadata import version

    import yaml

    import placement
    from placement.cli import main

    assert (ROOT / "LICENSE").read_text().startswith("MIT License")
    assert "## [Unreleased]" in (ROOT / "CHANGELOG.md").read_text()
    with pytest.raises(SystemExit):
        main(["--version"])
    assert capsys.readouterr().out.strip() == f"imuopt {placement.__version__}"
    assert version("imuoptimize") == placement.__version__
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    assert cff["cff-version"] == "1.2.0" and cff["version"] == placement.__version__
    for key in ("message", "title", "authors"):
        assert cff[key], key
    paper = cff["preferred-citation"]
    assert paper["year"] == 2024 and "2402.08923" in paper["url"]
    assert [a["family-names"] for a in paper["authors"]] == ["Ramani", "Khayami", "Bai", "Garg",
                                                             "Roy"]  # fmt: skip


def test_the_docs_and_the_code_are_spelled_right(capsys):
    """codespell over the pages and the package (its word list and skips are in
    pyproject.toml); the tests themselves misspell on purpose and are left out."""
    codespell = pytest.importorskip("codespell_lib", reason="needs the test extra")
    paths = ["README.md", "CHANGELOG.md", "CONTRIBUTING.md", "docs", "placement", "strategies",
             "surrogates", "benchmarks", "experiments"]  # fmt: skip
    found = codespell.main("--toml", str(ROOT / "pyproject.toml"), *(str(ROOT / p) for p in paths))
    assert found == 0, capsys.readouterr().out


def test_the_outputs_a_page_shows_come_from_the_runs_it_describes():
    """Every marked output block is what ``docs/outputs.py`` writes from the stored transcript
    of its run (``docs/figures/outputs/NAME.txt``, the command on its first line), so no
    page shows output typed by hand or left from an older run."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("outputs", ROOT / "docs" / "outputs.py")
    outputs = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(outputs)
    marked = 0
    for page in outputs.pages():
        text = page.read_text()
        marked += len(outputs.MARKER.findall(text))
        assert outputs.filled(page) == text, f"{page.name}: run `python docs/outputs.py --fill`"
    for name, command in outputs.RUNS.items():
        first = (outputs.TRANSCRIPTS / f"{name}.txt").read_text().splitlines()[0]
        assert first == f"$ {command}", f"{name}: rerun `python docs/outputs.py --run {name}`"
    assert marked >= 6
