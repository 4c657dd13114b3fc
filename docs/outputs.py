"""The printed outputs the pages show, from the runs the pages describe.

    python docs/outputs.py                  # run every command below, then fill the pages
    python docs/outputs.py --run select-k6  # one of them
    python docs/outputs.py --fill           # fill the pages from the stored transcripts

Each run's whole output (stdout and stderr, as a terminal shows them) is stored under
``docs/figures/outputs/NAME.txt`` with its command on the first line; the figures and run
file of a run a page links (:data:`FIGURES`) go to ``docs/figures/FOLDER/``.  A page shows
part of a transcript in a ``text`` block preceded by a marker::

    <!-- output: NAME; lines: chosen sites: | ... | core sites | placement * -->

Each ``|``-separated item picks the next line of the transcript that starts with it (after
the line the item before it picked; ``$`` picks the command); an item ending in `` *`` picks
that line and the lines after it up to the next blank one; ``...`` is written as is, for
lines left out, and an empty item as a blank line.  The docs tests check that every marked
block is what ``--fill`` writes, so a page never shows output that its transcript does not
hold.
"""

from __future__ import annotations

import argparse
import os
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

DOCS = Path(__file__).resolve().parent
TRANSCRIPTS = DOCS / "figures" / "outputs"
#: the runs the pages show: name -> the command as the page gives it
RUNS = {
    "select-k6": "imuopt select --k 6",
    "getting-started": "imuopt select --k 4 --strategy forward --pool surface:100 "
    "--zones wrist,pocket,shoe --sensors watch --verify 4 --out gs-out",
    "bad-zone": "imuopt select --zones wrist,pocket,ankle_bracelet",
    "nested-k8": "imuopt select --k 8 --nested --out choose-k",
}
#: runs whose figures a page shows: name -> (folder under docs/figures/, the endings of the
#: files kept, each kept as its ending: "...-heatmap.png" as "heatmap.png")
FIGURES = {
    "getting-started": ("getting-started",
                        ("-heatmap.png", "-importance.png", "-near-best.png", "-run.toml")),
    "nested-k8": ("choose-k", ("-nested.png",)),
}  # fmt: skip
MARKER = re.compile(
    r"<!-- output: (?P<name>[\w-]+); lines: (?P<lines>.*?) -->\n```text\n(?P<body>.*?)```", re.S
)


def run(name: str, cache_dir: str | None) -> None:
    """Run ``RUNS[name]`` in a scratch folder (its own empty model cache unless ``cache_dir``
    is given, so that it shows what a first run shows; ``--quiet``, so that no progress bar
    joins the transcript) and store its transcript."""
    argv = shlex.split(RUNS[name])[1:]
    with tempfile.TemporaryDirectory() as scratch:
        if "--out" in argv:  # the page's output folder, inside the scratch one
            i = argv.index("--out") + 1
            argv[i] = str(Path(scratch) / argv[i])
        if argv[0] == "select":
            argv.append("--quiet")
        # the cache through the environment, so the run file it writes sets none
        env = {**os.environ, "IMUOPT_CACHE": cache_dir or str(Path(scratch) / "cache")}
        code = "from placement.cli import main; raise SystemExit(main())"
        done = subprocess.run(
            [sys.executable, "-c", code, *argv],
            cwd=scratch,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        text = done.stdout.replace(scratch + os.sep, "")
        if name in FIGURES and "--out" in argv:
            folder, endings = FIGURES[name]
            keep(Path(argv[argv.index("--out") + 1]), DOCS / "figures" / folder, endings)
    TRANSCRIPTS.mkdir(parents=True, exist_ok=True)
    (TRANSCRIPTS / f"{name}.txt").write_text(f"$ {RUNS[name]}\n{text}")
    print(f"{name}: exit {done.returncode}, {len(text.splitlines())} lines")


def keep(out: Path, folder: Path, endings: tuple[str, ...]) -> None:
    """The files a run wrote to ``out`` that end in ``endings``, as ``folder/heatmap.png``."""
    folder.mkdir(parents=True, exist_ok=True)
    for path in out.iterdir():
        for suffix in endings:
            if path.name.endswith(suffix):
                shutil.copyfile(path, folder / suffix[1:])
    run_file = folder / "run.toml"
    if run_file.exists():  # the page's command shows bars: only the transcript's run is quiet
        text = run_file.read_text().replace("\nprogress = false\n", "\nprogress = true\n")
        run_file.write_text(text)


def pick(transcript: str, items: str) -> str:
    """The lines of ``transcript`` that ``items`` name (see the module's text)."""
    lines = transcript.splitlines()
    out, at = [], 0
    for item in (i.strip() for i in items.split("|")):
        if item in ("...", ""):
            out.append(item)
            continue
        block = item.endswith(" *")
        prefix = item[:-2] if block else item
        found = next((i for i in range(at, len(lines)) if lines[i].startswith(prefix)), None)
        if found is None:
            raise ValueError(f"no line starting with {prefix!r} after line {at} of the transcript")
        stop = found + 1
        while block and stop < len(lines) and lines[stop].strip():
            stop += 1
        out += lines[found:stop]
        at = stop
    return "\n".join(out) + "\n"


def filled(page: Path) -> str:
    """``page`` with every marked block as its transcript gives it."""

    def body(m: re.Match) -> str:
        transcript = (TRANSCRIPTS / f"{m['name']}.txt").read_text()
        head = m.group(0)[: m.start("body") - m.start()]
        return head + pick(transcript, m["lines"]) + "```"

    return MARKER.sub(body, page.read_text())


def pages() -> list[Path]:
    """The user pages (a benchmark's generated report pages excepted) and the README."""
    return [*sorted(p for p in DOCS.rglob("*.md") if "results" not in p.parts),
            DOCS.parent / "README.md"]  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--run", action="append", choices=sorted(RUNS), help="only these runs")
    p.add_argument("--fill", action="store_true", help="fill the pages; run nothing")
    p.add_argument("--cache-dir", default=None, help="the runs' model cache (default: yours)")
    args = p.parse_args(argv)
    if not args.fill:
        for name in args.run or RUNS:
            run(name, args.cache_dir)
    for page in pages():
        text = filled(page)
        if text != page.read_text():
            page.write_text(text)
            print(f"filled {page.relative_to(DOCS.parent)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
