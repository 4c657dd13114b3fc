"""The how-to pages do what they say: every command they show is a valid run, every run file
and grid they show loads, and the own-arrays walk-through runs end to end."""

from __future__ import annotations

import shlex
import sys
from pathlib import Path

import pytest

import placement.api as api
from placement.cli import main
from placement.config import RunConfig

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

DOCS = Path(__file__).resolve().parents[2] / "docs"
#: every user page and the README (a benchmark's generated report pages excepted)
PAGES = [
    *sorted(p for p in DOCS.rglob("*.md") if "results" not in p.parts),
    DOCS.parent / "README.md",
]
#: the pages' placeholder paths, made to exist in the test's folder
FOLDERS = (
    "~/data/AMASS",
    "~/data/DIP_IMU",
    "~/data/TotalCapture",
    "~/data/captures",
    "~/data/suit",
)
FILES = ("~/models/SMPL_NEUTRAL.npz", "~/models/SMPL_NEUTRAL.pkl", "~/data/mine.npz")


def blocks(page: Path, lang: str) -> list[str]:
    text = page.read_text()
    return [b.split("\n", 1)[1] for b in text.split("```")[1::2] if b.startswith(lang + "\n")]


def commands(page: Path) -> list[list[str]]:
    """The ``imuopt`` command lines of a page's bash blocks, continuation lines joined."""
    out = []
    for block in blocks(page, "bash"):
        for line in block.replace("\\\n", " ").splitlines():
            argv = shlex.split(line)
            if argv and argv[0] == "imuopt":
                out.append(argv[1:])
    return out


@pytest.fixture
def home(tmp_path, monkeypatch):
    """A home folder holding the pages' data folders and model files (empty: the checks
    before any loading only need them to exist)."""
    monkeypatch.setenv("HOME", str(tmp_path))
    for folder in FOLDERS:
        Path(folder).expanduser().mkdir(parents=True)
    for file in FILES:
        path = Path(file).expanduser()
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(b"")
    return tmp_path


@pytest.mark.parametrize("page", PAGES, ids=[p.stem for p in PAGES])
def test_every_run_a_page_shows_is_valid_before_any_data(page, home, capsys, count_loads):
    """Each ``imuopt select``/``config`` line, run as ``imuopt config`` (every check, no data),
    is accepted; each grid it names exists.  A GPU page's runs build here without a GPU: the
    device is checked where a run starts, not where its configuration is written."""
    shown = commands(page)
    for argv in shown:
        if argv[0] in ("select", "config"):
            args = argv[1:]
            if "--out" in args:
                i = args.index("--out")
                del args[i : i + 2]
            if "--config" in args:  # a file the run before it wrote
                continue
            rc = main(["config", *args])
            err = capsys.readouterr().err
            assert rc == 0, f"{page.name}: imuopt {shlex.join(argv)}\n{err}"
        elif argv[0] == "benchmark":
            from benchmarks.config import load_config

            load_config(argv[1])
    assert count_loads == []


def test_the_run_files_and_grids_the_pages_show_load(home):
    from benchmarks.config import from_dict

    shown = 0
    for page in PAGES:
        for block in blocks(page, "toml"):
            table = tomllib.loads(block)
            if "project" in table:  # a pyproject.toml excerpt
                continue
            if "datasets" in table:
                from_dict(table)
            else:
                RunConfig.from_dict(table)
            shown += 1
    assert shown >= 2


def test_the_python_calls_the_pages_show_are_valid_runs(monkeypatch):
    """The pages' ``select_sensors`` calls build valid run configurations (``run`` is
    replaced by a recorder: the full runs take minutes; they are tested elsewhere)."""
    seen: list[RunConfig] = []
    monkeypatch.setattr(api, "run", lambda config, workbench=None: seen.append(config))
    for name in ("constraints-zones", "verify"):
        for block in blocks(DOCS / "howto" / f"{name}.md", "python"):
            exec(block.replace("sel.verification", "sel and sel.verification"), {})
    exec(blocks(DOCS / "getting-started.md", "python")[0].replace("sel.", "sel and sel."), {})
    assert [c.strategy.name for c in seen] == ["backward", "backward", "forward"]
    assert seen[0].problem.constraints["groups"][0]["name"] == "arms"
    assert seen[1].verify.n == 8 and list(seen[2].problem.zones) == ["wrist", "pocket", "shoe"]


@pytest.mark.parametrize("page", ["../README.md", "sensors.md", "strategies.md", "verification.md"])
def test_the_select_sensors_calls_of_the_other_pages_are_valid_runs(page, monkeypatch,
                                                                    tmp_path):  # fmt: skip
    """Every other page's Python block runs as written, with ``run`` a recorder (the runs
    themselves take minutes): each builds a valid run configuration."""
    seen: list[RunConfig] = []
    monkeypatch.setattr(api, "run", lambda config, workbench=None: seen.append(config))
    monkeypatch.chdir(tmp_path)
    (block,) = blocks(DOCS / page, "python")
    if "import select_sensors" not in block:
        block = "from placement import select_sensors\n" + block
    exec(block.replace("sel.", "sel and sel."), {})
    assert seen and all(isinstance(c, RunConfig) for c in seen)
    if page == "strategies.md":  # the refined run, by its parameters and as a wrapper
        assert [c.strategy_instance().recorded_params()["refine"] for c in seen] == ["swap"] * 2


@pytest.mark.slow
def test_the_concepts_pages_contract_check_runs():
    (block,) = blocks(DOCS / "concepts.md", "python")
    ns: dict = {}
    exec(block, ns)
    assert callable(ns["test_contract"])


def test_the_benchmark_howto_grid_is_built_from_the_run_sections():
    ns: dict = {}
    exec(blocks(DOCS / "howto" / "benchmarks.md", "python")[0], ns)
    grid = ns["grid"]
    assert [s.name for s in grid.strategies] == ["ablation", "optuna"]
    assert grid.datasets[0].data.params == {"n_subjects": 8}
    import inspect

    from benchmarks.harness import run_benchmark

    # the page's second block starts the (minutes-long) run: its call binds as written
    call = blocks(DOCS / "howto" / "benchmarks.md", "python")[1].split("#")[0].strip()
    assert call == 'run_benchmark(grid, "results/mine")'
    inspect.signature(run_benchmark).bind(grid, "results/mine")


@pytest.mark.slow
def test_the_own_arrays_walkthrough_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    ns: dict = {}
    assert "duration=4.0" in (DOCS / "howto" / "own-data.md").read_text()
    for block in blocks(DOCS / "howto" / "own-data.md", "python"):
        # the page's code as written, on half its recording length (the suite's time budget)
        block = block.replace("duration=4.0", "duration=2.0")
        exec(block.replace('"forward",', '"forward",\n    compute={"cache_dir": ""},'), ns)
    sel = ns["sel"]
    assert len(sel.sites) == 4 and set(sel.sites) <= set(ns["sites"])
    assert sel.config["run"]["data"]["source"] == "arrays"
    assert "all24" in sel.references


def test_the_api_pages_progress_example_runs():
    """docs/api.md's block, with a loader in place of its ``...``: bars shown inside the
    block, and the setting restored after it."""
    from placement import runtime

    (block,) = [b for b in blocks(DOCS / "api.md", "python") if "progress=True" in b]
    seen: list[bool] = []
    exec(block.replace("...", "seen.append(runtime.bars())"), {"seen": seen})
    assert seen == [True] and runtime.bars() is False


def test_the_api_pages_runtime_example_makes_a_scorer_that_keeps_both(tmp_path):
    """docs/api.md's runtime block: the retrain scorer made inside it caches under the
    folder and sends its trainings to the executor named, after the block too."""
    from placement import runtime
    from tests.helpers import signal_dataset

    (block,) = [b for b in blocks(DOCS / "api.md", "python") if "executor=" in b]
    w = signal_dataset(n=8, t=12).windows(12, 12)
    space: dict = {"train": w, "val": w}
    exec(block.replace("/scratch/imuopt", str(tmp_path)), space)
    scorer = space["scorer"]
    assert scorer.executor == "dask://10.0.0.5:8786"
    assert scorer.cache_root == tmp_path / "retrain"
    assert runtime.current().executor == "local"  # the setting ended with the block


def test_the_api_pages_workbench_example_builds_a_scorer_in_its_runtime(tiny_dataset, tmp_path):
    """docs/api.md's scorers block, on the tiny dataset: the retrain scorer is built from the
    workbench's sections, with its seed and cache, after prepare has returned."""
    from placement import runtime
    from tests.conftest import TINY_NET, TINY_TRAIN

    (block,) = [b for b in blocks(DOCS / "api.md", "python") if "build_scorer" in b]
    small = block.replace(
        'prepare("synthetic", "transformer", seed=0)', "prepare(DATA, NET, seed=3, compute=COMPUTE)"
    ).replace("epochs=5", "epochs=1")
    assert small != block
    space: dict = {
        "DATA": {"source": tiny_dataset, "window": 32, "stride": 16},
        "NET": {"network": TINY_NET["transformer"], "train": TINY_TRAIN},
        "COMPUTE": {"cache_dir": str(tmp_path), "progress": False, "device": "cpu"},
    }
    exec(small, space)
    retrain = space["retrain"]
    assert retrain.name == "retrain" and retrain.train_config.epochs == 1
    assert retrain.train_config.seed == 3 and retrain.cache_root == tmp_path / "retrain"
    assert runtime.current().seeds.seed == 0  # the workbench's runtime ended with the call
