"""Run configurations: every field refused with its path before any work, run files, reruns."""

from __future__ import annotations

import inspect
import json
from dataclasses import fields
from pathlib import Path

import pytest

import placement.api as api
from placement.cli import main
from placement.config import SECTIONS, DataConfig, RunConfig, StrategyConfig
from placement.core.errors import ConfigError, InputError
from placement.evaluation.verify import VerifyConfig
from placement.runfile import apply_override, parse_value
from tests.placement.test_cli import TINY

#: (field, a bad --set value or None, else the flags that set it, a fragment of the one-line
#: error); "{tmp}" is the test's folder.  Every field of every section has a row.
BAD_FIELDS = [
    ("data.source", "mocapx", [], "data.source"),
    (  # a missing folder is this machine's: refused where the run starts, before any data
        "data.source",
        None,
        ["--set", "data.source=amass:{tmp}/nowhere", "--set", "data.params={}"],
        "data.source: '{tmp}/nowhere' does not exist",
    ),
    ("data.params", "{n_subjectz = 4}", [], "data.params.n_subjectz: unknown field; did you mean"),
    ("data.params", "{n_subjects = 'four'}", [], "data.params.n_subjects: must be an integer"),
    (
        "data.body",
        None,
        [
            "--set",
            "data.source=amass:{tmp}",
            "--set",
            "data.params={}",
            "--body",
            "smpl:{tmp}/SMPL_NEUTRAL.npz",
        ],
        "data.body: no SMPL model",
    ),  # fmt: skip
    ("data.window", "0", [], "data.window"),
    ("data.stride", "-3", [], "data.stride"),
    ("data.split", "[0.6, 0.6]", [], "data.split: the validation and test fractions sum to 1.2"),
    ("data.split_by", '"window"', [], "data.split_by: must be one of subject, time"),
    ("data.val_stride", "0", [], "data.val_stride"),
    ("data.normalization", "local", [], "data.normalization"),
    ("data.sensors", "fitbit", [], "data.sensors: unknown sensor profile 'fitbit'"),
    ("data.draws", "4", [], "data.draws: 4 draws of sensor errors need data.sensors"),
    ("data.window_store", "{tmp}/afile", [], "data.window_store: "),
    ("surrogate.architecture", "gru", [], "surrogate.architecture"),
    ("surrogate.size", "huge", [], "surrogate.size"),
    ("surrogate.any_subset", "yes", [], "surrogate.any_subset"),
    ("surrogate.network", "{layers = -1}", [], "surrogate.network.layers"),
    ("surrogate.network", "{heads = 3}", [], "surrogate.network: transformer cannot be built"),
    ("surrogate.train", "{epochs = 0}", [], "surrogate.train.epochs"),
    ("surrogate.train", "{seed = 1}", [], "surrogate.train.seed: set it as problem.seed"),
    ("scorer.kind", "oracle", [], "scorer.kind: unknown scorer 'oracle'"),
    ("scorer.objective", "cvar:nonsense", [], "scorer.objective: unknown objective"),
    ("scorer.options", "{epochz = 2}", [], "scorer.options.epochz: unknown field"),
    ("problem.k", "0", [], "problem.k"),
    ("problem.pool", "surface:100000", [], "problem.pool: pool 'surface:100000' asks for more"),
    (
        "problem.pool",
        "vertices:50",
        [],
        "problem.pool: pool 'vertices:50' takes vertices of an SMPL",
    ),
    ("problem.constraints", "{bogus = 1}", [], "problem.constraints: unknown constraint keys"),
    (
        "problem.constraints",
        None,
        ["--k", "2", "--required", "pelvis", "neck", "head"],
        "problem.constraints.required: 3 required sites do not fit in k=2",
    ),
    ("problem.zones", '""', [], "problem.zones: names no zone"),
    ("problem.zones", "ankle_bracelet", [], "problem.zones: unknown zone 'ankle_bracelet'"),
    ("problem.budget", "{evaluations = 0}", [], "problem.budget"),
    ("problem.seed", "-1", [], "problem.seed"),
    ("problem.references", "5", [], "problem.references"),
    ("strategy.name", "annealing", [], "strategy.name: unknown strategy 'annealing'"),
    ("strategy.params", "{bogus = 1}", [], "strategy.params.bogus: unknown field"),
    ("verify.n", "1", [], "verify.n"),
    ("verify.eta", "0.5", [], "verify.eta"),
    ("verify.finetune_epochs", "-1", [], "verify.finetune_epochs"),
    ("verify.supernet_epochs", "0", [], "verify.supernet_epochs"),
    ("verify.retrain_epochs", '"three"', [], "verify.retrain_epochs: must be an integer"),
    ("verify.seeds", "[]", [], "verify.seeds"),
    ("verify.references", "3", [], "verify.references"),
    ("verify.n_jobs", "0", [], "verify.n_jobs"),
    ("compute.device", "cuda:7", [], "compute.device"),
    ("compute.precision", "fp64", [], "compute.precision"),
    ("compute.threads", "many", [], "compute.threads"),
    ("compute.cache_dir", None, ["--cache-dir", "{tmp}/afile"], "compute.cache_dir"),
    ("compute.progress", "loud", [], "compute.progress"),
    ("compute.executor", "spark://x", [], "compute.executor: unknown executor 'spark://x'"),
    ("nested", "yes", [], "nested"),
    ("surrogates", "0", [], "surrogates: must be an integer >= 1"),
    # the common flags go the same way
    ("problem.k", None, ["--k", "0"], "problem.k"),
    ("data.sensors", None, ["--sensors", "fitbit"], "data.sensors"),
    ("problem.zones", None, ["--zones", "ankle_bracelet"], "problem.zones"),
    ("scorer.objective", None, ["--objective", "cvar:nonsense"], "scorer.objective"),
    ("problem.seed", None, ["--seed", "-1"], "problem.seed"),
    ("problem.budget", None, ["--budget", "0"], "problem.budget"),
    ("verify.n", None, ["--verify", "1"], "verify.n"),
]


def _every_field() -> set[str]:
    out = {f"{name}.{f.name}" for name, cls in SECTIONS.items() for f in fields(cls)}
    out |= {f"verify.{f.name}" for f in fields(VerifyConfig)}
    return out | {"nested", "surrogates"}


def test_the_table_covers_every_field_of_every_section():
    assert {row[0] for row in BAD_FIELDS} == _every_field()


@pytest.mark.parametrize(
    "path, value, argv, fragment", BAD_FIELDS, ids=[f"{r[0]}={r[1] or r[2]}" for r in BAD_FIELDS]
)
def test_a_bad_field_is_refused_by_name_before_any_data(
    path, value, argv, fragment, tmp_path, capsys, count_loads
):
    (tmp_path / "afile").write_text("not a folder")
    (tmp_path / "SMPL_NEUTRAL.npz").unlink(missing_ok=True)
    cache = tmp_path / "cache"
    cache.mkdir()
    (cache / "keep.txt").write_text("an earlier result")
    extra = ["--set", f"{path}={value}"] if value is not None else argv
    extra = [a.replace("{tmp}", str(tmp_path)) for a in extra]
    quiet = [a for a in TINY if a != "--quiet"]  # --quiet would set compute.progress
    base = ["select", "--out", str(tmp_path / "out"), "--cache-dir", str(cache), *quiet]
    rc = main(base + extra)
    err = capsys.readouterr().err
    assert rc == 2, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("imuopt: error: "), err
    assert fragment.replace("{tmp}", str(tmp_path)) in lines[0], lines[0]
    assert count_loads == []  # nothing was synthesised or loaded
    assert sorted(p.name for p in cache.rglob("*")) == ["keep.txt"]


def test_a_bad_field_from_the_api_names_its_path():
    with pytest.raises(ConfigError, match="data.params.n_subjectz: unknown field; did you mean"):
        api.select_sensors(6, data={"params": {"n_subjectz": 4}})
    with pytest.raises(ConfigError, match="surrogate.netwrok: unknown field; did you mean network"):
        api.select_sensors(6, surrogate={"netwrok": {}})
    with pytest.raises(ConfigError, match="problem.k: give it as select_sensors' first argument"):
        api.select_sensors(6, problem={"k": 4})
    with pytest.raises(ConfigError, match="datta: unknown field; did you mean data"):
        RunConfig.from_dict({"datta": {}})
    with pytest.raises(InputError, match="drop data= or drop workbench="):
        api.select_sensors(6, data="synthetic", workbench=object())


def test_select_sensors_is_small_and_takes_no_kwargs():
    params = inspect.signature(api.select_sensors).parameters
    assert len(params) <= 13  # k, strategy, the sections, verify, nested, surrogates, seed...
    assert not any(p.kind is p.VAR_KEYWORD for p in params.values())


def test_the_json_flags_are_gone(capsys):
    with pytest.raises(SystemExit):
        main(["select", "--help"])
    text = capsys.readouterr().out
    for flag in ("--dataset-params", "--strategy-params", "--surrogate-params", "--train ",
                 "--scorer-params", "--verify-params", "--constraints"):  # fmt: skip
        assert flag not in text, flag
    assert "--config" in text and "--set" in text


def test_set_values_read_as_toml_then_json_then_text():
    assert parse_value("4") == 4 and parse_value("0.5") == 0.5 and parse_value("true") is True
    assert parse_value('["walk", "jog"]') == ["walk", "jog"]
    assert parse_value("{epochs = 2}") == {"epochs": 2} == parse_value('{"epochs": 2}')
    assert parse_value("birnn") == "birnn" and parse_value("/a/b c") == "/a/b c"
    with pytest.raises(ConfigError, match="neither a TOML nor a JSON value"):
        parse_value("{epochs: 2}")
    run: dict = {"verify": 8}
    apply_override(run, "verify.seeds=[0, 1]")
    apply_override(run, "data.params.n_subjects=4")
    assert run == {"verify": {"n": 8, "seeds": [0, 1]}, "data": {"params": {"n_subjects": 4}}}
    with pytest.raises(ConfigError, match="is not PATH=VALUE"):
        apply_override(run, "data.window")


def _select(argv, out, capsys):
    rc = main(["select", "--out", str(out), "--cache-dir", "", *argv])
    assert rc == 0, capsys.readouterr().err
    capsys.readouterr()
    (path,) = out.glob("selection-*.json")
    return json.loads(path.read_text())


@pytest.mark.slow
def test_imuopt_config_then_select_config_equals_the_flags(tmp_path, capsys):
    flags = ["--k", "3", "--strategy", "ablation", "--seed", "1", *TINY]
    assert main(["config", *flags]) == 0
    toml = capsys.readouterr().out
    assert "[data]" in toml and "n_subjects = 4" in toml and "[problem]" in toml
    (tmp_path / "run.toml").write_text(toml)
    direct = _select(flags, tmp_path / "direct", capsys)
    from_file = _select(["--config", str(tmp_path / "run.toml")], tmp_path / "file", capsys)
    # each trained its own surrogate (no cache), so this is a rerun, not a cache hit
    assert direct["sites"] == from_file["sites"] and direct["score"] == from_file["score"]
    assert direct["importances"] == from_file["importances"]
    assert direct["config"]["run"] == from_file["config"]["run"]
    # the selection JSON and the run file written beside it rerun it too
    first = next((tmp_path / "direct").glob("selection-*.json"))
    again = _select(["--config", str(first)], tmp_path / "again", capsys)
    assert again["sites"] == direct["sites"] and again["score"] == direct["score"]
    beside = next((tmp_path / "direct").glob("*-run.toml"))
    third = _select(["--config", str(beside)], tmp_path / "third", capsys)
    assert third["score"] == direct["score"]


def test_a_selection_says_what_its_numbers_are(tmp_path, capsys):
    rc = main(["select", "--k", "2", "--out", str(tmp_path), "--cache-dir", "", *TINY])
    assert rc == 0
    out = capsys.readouterr().out
    assert "absent sites zeroed" in out and "--verify" in out
    saved = json.loads(next(tmp_path.glob("selection-*.json")).read_text())
    assert "absent sites zeroed" in saved["config"]["scores_note"]


def test_flags_override_the_run_file(tmp_path, capsys):
    (tmp_path / "run.toml").write_text('[problem]\nk = 5\n[strategy]\nname = "forward"\n')
    assert main(["config", "--config", str(tmp_path / "run.toml"), "--k", "3"]) == 0
    toml = capsys.readouterr().out
    assert "k = 3" in toml and 'name = "forward"' in toml
    (tmp_path / "bad.toml").write_text("[problem]\nkk = 5\n")
    assert main(["config", "--config", str(tmp_path / "bad.toml")]) == 2
    assert "problem.kk: unknown field; did you mean k?" in capsys.readouterr().err


BAD_GRIDS = [
    ('sourse = "synthetic"', "datasets[0].sourse: unknown field; did you mean source?"),
    ("params = { n_subjectz = 4 }", "datasets[0].params.n_subjectz: unknown field"),
    (
        'real_test = { source = "deepmimic", params = { prt = "test" } }',
        "datasets[0].real_test.params.prt: unknown field; did you mean part?",
    ),
    (
        'real_test = { source = "deepmimic", normalization = "root_relative" }',
        "datasets[0].real_test.normalization: is the entry's; real_test takes source, params",
    ),
    ('train_extra = "deepmimic"', "datasets[0].train_extra: must be a table"),
    ("window = 32", "datasets[0].window: is shared by every entry: set it in the grid's base run"),
    ('sensors = "fitbit"', "datasets[0].sensors: unknown sensor profile"),
]


@pytest.mark.parametrize("entry, fragment", BAD_GRIDS, ids=[b[1].split(":")[0] for b in BAD_GRIDS])
def test_a_bad_benchmark_entry_is_refused_by_name(entry, fragment, tmp_path, capsys, count_loads):
    grid = tmp_path / "grid.toml"
    grid.write_text(f'name = "g"\n[[datasets]]\nname = "s"\n{entry}\n')
    assert main(["benchmark", str(grid), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("imuopt: error: ") and fragment in err and "\n" not in err, err
    assert count_loads == [] and not list((tmp_path / "out").glob("*"))


@pytest.mark.parametrize(
    "top, fragment",
    [
        ('strategies = ["ablation", "anealing"]', "strategies[1]: unknown strategy 'anealing'"),
        ('strategies = [{ name = "optuna", params = { n_trails = 3 } }]',
         "strategies[0].params.n_trails: unknown field; did you mean n_trials?"),
        ('strategies = ["ablation", "ablation"]', "strategies: strategy names must differ"),
        ("[base]\ndata = { window = 0 }", "base.data.window: must be a positive integer"),
        ('architectures = ["gru"]', "architectures: unknown surrogate 'gru'"),
        ("[surrogate_params]\ntransformer = { layers = -1 }",
         "surrogate_params.transformer.layers"),
        ("retrain = { epochz = 3 }", "retrain.epochz: unknown field"),
        # the base run: what the axes set, what a grid does not use, a field set twice
        ("[base]\nproblem = { k = 4 }", "base.problem.k: is an axis of the grid: set k at"),
        ('[base]\nstrategy = { name = "ablation" }', "base.strategy.name: is an axis of the "
         "grid: set strategies"),
        ("[base]\nproblem = { budget = { evaluations = 9 } }",
         "base.problem.budget: is not used by a benchmark grid"),
        ('[base]\ncompute = { precision = "bf16" }', "base.compute.precision: is not used"),
        ("[base]\nproblem = { constraints = { max_cost = 2.0 } }",
         "base.problem.constraints.max_cost: is not used by a benchmark grid"),
        ("[base]\ndata = { windw = 32 }", "base.data.windw: unknown field; did you mean window?"),
        ("train = { epochs = 2 }\n[base]\nsurrogate = { train = { epochs = 3 } }",
         "train: is also set as base.surrogate.train; set it once"),
    ],
)  # fmt: skip
def test_a_bad_grid_is_refused_before_its_first_run(top, fragment, tmp_path, capsys, count_loads):
    grid = tmp_path / "grid.toml"
    head, _, tables = top.partition("\n[")
    tables = f"[{tables}\n" if tables else ""
    grid.write_text(f'name = "g"\n{head}\n{tables}[[datasets]]\nname = "s"\n')
    assert main(["benchmark", str(grid), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("imuopt: error: ") and fragment in err, err
    assert count_loads == [] and not list((tmp_path / "out").glob("*"))


def _doc_blocks(page: str) -> list[str]:
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "docs" / page).read_text()
    return [b.split("\n", 1)[1] for b in text.split("```")[1::2] if b.startswith("python")]


@pytest.mark.slow
def test_the_plugin_howto_strategy_passes_the_shipped_checks_and_runs(signal_workbench):
    blocks = _doc_blocks("howto/strategy-plugin.md")
    ns: dict = {}
    exec(blocks[0], ns)  # the class, as the page writes it
    exec(blocks[2], ns)  # check_strategy(SwapSearch, {"max_rounds": 2}) raises on a broken rule
    swap = ns["SwapSearch"]
    assert "swap" not in __import__("placement.core.registry", fromlist=["x"]).names("strategy")
    sel = api.select_sensors(
        2, swap(max_rounds=2), workbench=signal_workbench, problem={"references": ()}
    )
    assert sorted(sel.sites) == ["left_wrist", "right_knee"]  # the two sites that carry the pose
    assert sel.config["run"]["strategy"] == {"name": "swap", "params": {"max_rounds": 2}}
    with pytest.raises(ConfigError, match="pass an instance, SwapSearch\\(\\), not the class"):
        api.select_sensors(2, swap, workbench=signal_workbench)
    with pytest.raises(InputError, match="max_rounds must be a positive integer"):
        api.select_sensors(2, swap(max_rounds=0), workbench=signal_workbench)


def test_the_harness_takes_the_run_configurations_sections_and_an_instance(tmp_path):
    """A grid built in Python from DataConfig, StrategyConfig and an unregistered strategy
    instance runs; its records carry the instance's name and parameters."""
    from dataclasses import replace

    from benchmarks.config import BenchmarkConfig, DatasetEntry, from_dict, load_config
    from benchmarks.harness import run_benchmark
    from benchmarks.store import ResultStore

    ns: dict = {}
    exec(_doc_blocks("howto/strategy-plugin.md")[0], ns)
    tiny = load_config(Path(__file__).resolve().parents[1] / "configs" / "tiny.toml")
    assert from_dict(tiny.to_dict()).digest() == tiny.digest()  # config.json reads back
    data = DataConfig(params={"n_subjects": 4, "trials": 1, "duration": 2.0,
                              "activities": ["walk", "waving"]}, window=32, stride=32)  # fmt: skip
    grid = replace(
        tiny, datasets=[DatasetEntry("mine", data)], k=[2], references=[], validation_seeds=[0],
        fidelity_candidates=0, strategies=[StrategyConfig("forward"), ns["SwapSearch"](1)],
    )  # fmt: skip
    assert isinstance(grid, BenchmarkConfig)
    run_benchmark(grid, tmp_path, progress=False, log=lambda s: None)
    search = {r["strategy"]: r for r in ResultStore(tmp_path).records("search")}
    assert set(search) == {"forward", "swap"} and search["swap"]["params"] == {"max_rounds": 1}
    assert all(len(r["sites"]) == 2 for r in search.values())
    with pytest.raises(ConfigError, match=r"strategies\[1\]: unknown strategy 'swop'"):
        replace(grid, strategies=["forward", "swop"])
    with pytest.raises(ConfigError, match=r"datasets\[0\]\.data\.params\.n_subjectz"):
        replace(grid, datasets=[{"name": "x", "data": {"params": {"n_subjectz": 4}}}])


@pytest.mark.parametrize(
    "argv, field",
    [(["--verify", "4"], "verify"), (["--sensors", "watch"], "data.sensors"),
     (["--zones", "wrist"], "problem.zones"), (["--objective", "cvar:loc_rot_err"], "scorer")],
)  # fmt: skip
def test_stability_refuses_what_it_would_ignore(argv, field, tmp_path, capsys, count_loads):
    rc = main(["stability", "--out", str(tmp_path), "--cache-dir", "", *TINY, *argv])
    err = capsys.readouterr().err
    assert rc == 2 and f"{field}: imuopt stability does not use it" in err, err
    assert count_loads == []
