"""The benchmark harness: a tiny grid end to end, kill-and-resume, statistics, reports."""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from benchmarks.config import load_config
from benchmarks.harness import run_benchmark
from benchmarks.report import placement_table, write_report, write_results
from benchmarks.stats import mean_ci, rank_correlations
from benchmarks.store import ResultStore
from placement.core.errors import ConfigError

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
TINY = ROOT / "tests" / "configs" / "tiny.toml"
# search: 3 groups x 2 strategies x 2 k; validate: distinct placements x 2 seeds; fidelity: 1


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    run_benchmark(load_config(TINY), out, progress=False, log=lambda s: None)
    return out


def test_mean_ci_on_known_data():
    mean, half, n = mean_ci([1.0, 2.0, 3.0, 4.0, 5.0])
    # s = sqrt(2.5), t(0.975, 4) = 2.7764
    assert (mean, n) == (3.0, 5) and half == pytest.approx(2.7764451 * math.sqrt(2.5 / 5))
    assert math.isnan(mean_ci([2.0])[1]) and mean_ci([2.0])[0] == 2.0
    assert mean_ci([])[2] == 0
    assert mean_ci([1.0, float("nan"), 3.0])[0] == 2.0


def test_rank_correlations():
    assert rank_correlations([1, 2, 3, 4], [10, 20, 30, 40]) == {
        "spearman": 1.0,
        "kendall": 1.0,
        "n": 4,
    }
    assert rank_correlations([1, 2, 3, 4], [4, 3, 2, 1])["kendall"] == -1.0


def test_shipped_configs_load():
    quick, full = load_config("quick"), load_config("full")
    assert quick.name == "quick" and full.name == "full"
    assert set(quick.architectures) == {"transformer", "birnn"}
    assert {"dip6", "paper_birnn6", "paper_transformer6", "all", "random"} <= set(quick.references)
    with pytest.raises(FileNotFoundError, match="quick"):
        load_config("nonexistent")
    s2r = load_config("sim_to_real")
    assert all(
        d.real_test.source == "deepmimic" and d.real_test.params["part"] == "test"
        for d in s2r.datasets
    )
    assert any(d.train_extra is not None and d.train_extra.source == "deepmimic"
               for d in s2r.datasets)  # fmt: skip
    from benchmarks.config import CONFIG_DIR
    from experiments.common import CONFIG_DIR as EXPERIMENTS

    shipped = {p.stem: load_config(p.stem) for p in CONFIG_DIR.glob("*.toml")}
    assert set(shipped) == {"quick", "full", "sensors", "sim_to_real"}
    studies = {p.stem: load_config(p) for p in EXPERIMENTS.glob("*.toml")}
    assert {"sim_to_real_root", "sim_to_real_clips"} <= set(studies)
    # an entry's features are computed one way for its training and its test data alike
    for config in [*shipped.values(), *studies.values()]:
        for d in config.datasets:
            n = d.data.params.get("smoothing", 1)
            for extra in (d.real_test, d.train_extra):
                assert extra is None or extra.params.get("smoothing", 1) == n
                assert extra is None or extra.normalization == d.data.normalization
    varied = {d.name: d.train_extra.params for d in studies["sim_to_real_clips"].datasets}
    assert (
        varied["clips_varied"]["perturb"] == 4 and "perturb" not in varied["extended_clips_n4_root"]
    )


def test_config_refuses_a_real_test_set_synthesised_differently(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(
        '[[datasets]]\nname = "s"\nparams = { smoothing = 4 }\n'
        'real_test = { source = "deepmimic", params = { part = "test" } }\n'
    )
    with pytest.raises(
        ConfigError,
        match=r"datasets\[0\]\.real_test\.params\.smoothing: is 1 but the entry's params "
        "synthesise with smoothing = 4",
    ):
        load_config(bad)


def test_bad_config_keys(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('strategy = ["ablation"]\n[[datasets]]\nname = "s"\n')
    with pytest.raises(ConfigError, match="strategy: unknown field; did you mean strategies"):
        load_config(bad)


def test_tiny_grid_end_to_end(finished):
    store = ResultStore(finished)
    search = list(store.records("search"))
    assert len(search) == 3 * 2 * 2
    assert {r["group"] for r in search} == {"all", "legs", "arms"}
    for r in search:
        assert len(r["sites"]) == r["k"] and r["version"] and r["config"]
        assert r["cost"]["evaluations"] >= 1
    validate = list(store.records("validate"))
    labels = {lab for r in validate for lab in r["labels"]}
    assert {"all24", "dip6", "random2", "random3", "ablation", "random"} <= labels
    assert {r["seed"] for r in validate} == {0, 1}
    for r in validate:
        assert set(r["metrics"]) == {"all", "legs", "arms"}
        errs = r["errors"]["all"]
        assert len(errs["loc_rot_err"]) == len(errs["sequence"]) > 0
        assert sum(errs["loc_rot_err"]) / len(errs["loc_rot_err"]) == pytest.approx(
            r["metrics"]["all"]["loc_rot_err"], rel=1e-4
        )
        assert len(r["history"]) >= 1 and "val_loss" in r["history"][0]
        assert r["n_params"] > 0 and r["latency_ms_per_frame"] > 0
        assert r["n_sensors"] == len(r["sites"]) == r["site_cost"]
    (fid,) = store.records("fidelity")
    assert set(fid["correlations"]["loc_rot_err"]) == {"full-pool", "any-subset"}
    assert len(fid["candidates"]) == 5


def test_results_tables_and_figures(finished):
    paths = write_results(finished)
    md = paths["md"].read_text()
    assert "## synthetic × transformer" in md and "dip6" in md and "all24" in md
    assert "± " in md and "Scorer fidelity" in md
    table = placement_table(ResultStore(finished))
    dip = table[(table.placement == "dip6") & (table.group == "all")].iloc[0]
    assert dip.n_seeds == 2 and dip.loc_rot_err_ci > 0
    for name in ("importance", "heatmap", "body", "error_vs_k", "cost_vs_quality", "learning"):
        png = finished / "figures" / f"{name}-synthetic-transformer.png"
        assert png.read_bytes()[:4] == b"\x89PNG", name
    assert "vs dip6 (°, paired)" in md and "## Budget adequacy" in md
    assert dip.vs_dip6.mean == 0 and not dip.vs_dip6.significant  # dip6 against itself
    searched = table[(table.placement == "ablation") & (table.group == "all")].iloc[0]
    assert searched.vs_dip6.n_seeds == 2 and searched.vs_dip6.low <= searched.vs_dip6.high


def test_budget_checks_flag_a_subset_that_beats_all_sites():
    """On known per-window errors: a 2-site placement far better than all sites, and a k=3
    best worse than the k=2 best, are both flagged; equal errors are not."""
    import numpy as np
    import pandas as pd

    from benchmarks.report import _with_paired_columns, budget_checks

    rng = np.random.default_rng(0)
    seqs = np.repeat([f"s{i}" for i in range(8)], 5)
    base = rng.normal(10, 1, size=(2, 40))

    def errs(shift):
        return {s: {"loc_rot_err": base[s] + shift, "sequence": seqs} for s in range(2)}

    rows = [
        ("all24", 24, "a, b, c", 0.0),
        ("backward", 2, "a, b", -2.0),
        ("forward", 3, "a, c, d", 1.0),
    ]
    table = pd.DataFrame(
        [
            {
                "dataset": "d",
                "arch": "t",
                "group": "all",
                "placement": p,
                "k": k,
                "sites": s,
                "loc_rot_err": float((base + shift).mean()),
            }
            for p, k, s, shift in rows
        ]
    )
    errors = {("d", "t", tuple(s.split(", ")), "all"): errs(shift) for _, _, s, shift in rows}
    flags = budget_checks(_with_paired_columns(table, errors), errors)
    assert any("backward (2 sites) retrains better than all24" in f for f in flags)
    assert any("best k=3 placement retrains worse than the best k=2" in f for f in flags)
    calm = {key: errs(0.0) for key in errors}
    assert budget_checks(_with_paired_columns(table, calm), calm) == []


def test_report_by_activity_is_self_contained(finished):
    paths = write_report(finished, by="activity")
    page = paths["html"].read_text()
    assert (
        page.count("data:image/png;base64,") >= 4 and "<img" in page and 'src="figures' not in page
    )
    md = paths["md"].read_text()
    assert "## synthetic / legs" in md and "## synthetic / arms" in md
    assert "Shared and group-specific sites" in md and "vs dip6" in md
    by_dataset = write_report(finished, by="dataset")
    assert "synthetic / all" in by_dataset["md"].read_text()
    with pytest.raises(ValueError, match="no groups by subset"):
        write_report(finished, by="subset")


def test_benchmark_killed_midway_resumes_losing_nothing(tmp_path, capsys):
    from placement.cli import main

    out = tmp_path / "bench"
    cmd = [
        sys.executable,
        "-m",
        "placement.cli",
        "benchmark",
        str(ROOT / "tests" / "configs" / "tiny-resume.toml"),  # the tiny grid, 11 records
        "--out",
        str(out),
        "--quiet",
    ]
    # The first run crashes (SIGKILL: no clean-up) right after its 5th record is written: an
    # event in the run itself decides when, not a clock.
    crash = textwrap.dedent(f"""
        import os, signal, sys
        from benchmarks.store import ResultStore
        put = ResultStore.put
        def put_then_crash(self, rid, record):
            put(self, rid, record)
            if len(list(self.dir.glob("*.json"))) >= 5:
                os.kill(os.getpid(), signal.SIGKILL)
        ResultStore.put = put_then_crash
        from placement.cli import main
        sys.exit(main({cmd[3:]!r}))
    """)
    proc = subprocess.run(
        [sys.executable, "-c", crash], cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    assert proc.returncode == -signal.SIGKILL, proc.stderr[-2000:]
    records = out / "records"
    first = {p.name: p.read_bytes() for p in records.glob("*.json")}
    assert len(first) == 5
    for content in first.values():
        json.loads(content)  # every finished record is complete
    assert main(cmd[3:]) == 0  # resumed here: only the killed run needs a process of its own
    assert f"{len(first)} already finished" in capsys.readouterr().out
    after = {p.name: p.read_bytes() for p in records.glob("*.json")}
    assert len(after) == 11
    for name, content in first.items():
        assert after[name] == content  # nothing finished was redone or lost


def test_trained_ideal_against_trained_real_on_the_same_readings(tmp_path):
    config = load_config(ROOT / "tests" / "configs" / "tiny-sensors.toml")
    run_benchmark(config, tmp_path, progress=False, log=lambda s: None)
    records = list(ResultStore(tmp_path).records("validate"))
    by_name = {}
    for r in records:
        by_name.setdefault(r["dataset"], {})[tuple(r["sites"]), r["seed"]] = r
    ideal, real = by_name["watch-trained-ideal"], by_name["watch-trained-watch"]
    shared = sorted(set(ideal) & set(real))
    assert shared  # the references, at least, are validated under both regimes
    for key in shared:  # the same test readings, window by window
        assert ideal[key]["errors"]["all"]["sequence"] == real[key]["errors"]["all"]["sequence"]
        assert (
            ideal[key]["errors"]["all"]["loc_rot_err"] != real[key]["errors"]["all"]["loc_rot_err"]
        )
    write_results(tmp_path)
    md = (tmp_path / "results.md").read_text()
    assert "## Training on real sensors" in md
    section = md.split("## Training on real sensors")[1]
    assert "| watch | watch | transformer | " in section and "p=" in section
    # the two entries' choices side by side on the body
    assert "## Placements side by side" in md
    png = (tmp_path / "figures" / "placements-across-datasets.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"


def test_sim_to_real_entries_test_on_held_out_clips(tmp_path):
    pytest.importorskip("pybullet_data", reason="needs the mocap extra")
    from placement.data.deepmimic import HELD_OUT_CLIPS

    config = load_config(ROOT / "tests" / "configs" / "tiny-sim-to-real.toml")
    logs = []
    run_benchmark(config, tmp_path, progress=False, log=logs.append)
    assert any("+ deepmimic" in line for line in logs)
    records = list(ResultStore(tmp_path).records("validate"))
    held = {f"deepmimic:{c}" for c in HELD_OUT_CLIPS}
    for r in records:
        real = r["errors"]["real"]
        assert {s.split("/")[0] for s in real["sequence"]} == held  # only held-out clips
        assert set(r["metrics"]) == {"all", "real"}
    # the same real windows for both entries: they pair
    by = {(r["dataset"], tuple(r["sites"])): r for r in records}
    shared = [s for d, s in by if d == "synthetic" and ("with-clips", s) in by]
    assert shared
    a, b = by["synthetic", shared[0]], by["with-clips", shared[0]]
    assert a["errors"]["real"]["sequence"] == b["errors"]["real"]["sequence"]
    write_results(tmp_path)
    md = (tmp_path / "results.md").read_text()
    section = md.split("## Sim-to-real")[1]
    assert "gap ratio" in section and "rank agreement over" in section
    assert "all 24 sites gap ratio" in section
    assert "against entry `synthetic`" in section and "p=" in section


def test_sim_to_real_refuses_a_real_test_set_seen_in_training(tmp_path):
    pytest.importorskip("pybullet_data", reason="needs the mocap extra")
    text = (ROOT / "tests" / "configs" / "tiny-sim-to-real.toml").read_text()
    leaky = text.replace('params = { part = "test" }', 'params = { part = "train" }')
    path = tmp_path / "leaky.toml"
    path.write_text(leaky)
    with pytest.raises(ValueError, match="shares subjects"):
        run_benchmark(load_config(path), tmp_path / "out", progress=False, log=lambda s: None)


def test_gap_ratio_and_rank_agreement_statistics():
    import numpy as np

    from benchmarks.sim_to_real import gap_ratio, rank_agreement

    rng = np.random.default_rng(0)
    seqs = np.repeat([f"s{i}" for i in range(10)], 5)
    synth = [(rng.normal(m, 0.3, 50), seqs) for m in (5, 6, 7, 8, 9)]
    real = [(rng.normal(2 * m, 0.3, 50), seqs) for m in (5, 6, 7, 8, 9)]
    g, lo, hi = gap_ratio(real[0], synth[0])
    assert lo < 2.0 < hi and lo < g < hi
    ra = rank_agreement(real, synth)
    assert ra["spearman"] == pytest.approx(1.0) and ra["n"] == 5
    flipped = rank_agreement(real[::-1], synth)
    assert flipped["spearman"] == pytest.approx(-1.0) and flipped["high"] < 0


def test_sim_to_real_gap_on_the_synthetic_activities_entries_share():
    """An entry whose synthetic test set adds harder trials gets its gap ratio also on the
    activities every entry shares, where the harder trials cannot lower it."""
    import numpy as np

    from benchmarks.sim_to_real import section, shared_activities

    rng = np.random.default_rng(0)
    sites = ("pelvis", "head")

    def errs(mean, seqs):
        return {0: {"loc_rot_err": rng.normal(mean, 0.1, len(seqs)), "sequence": seqs}}

    walk = np.array([f"s{i}/walk" for i in range(8) for _ in range(4)])
    hard = np.array([f"s{i}/free_clips" for i in range(8) for _ in range(4)])
    real = np.array([f"clip{i}/clip{i}" for i in range(5) for _ in range(4)])
    errors = {
        ("base", "t", sites, "all"): errs(5.0, walk),
        ("base", "t", sites, "real"): errs(10.0, real),
        ("more", "t", sites, "all"): {
            0: {
                "loc_rot_err": np.r_[rng.normal(5.0, 0.1, 32), rng.normal(15.0, 0.1, 32)],
                "sequence": np.r_[walk, hard],
            }
        },
        ("more", "t", sites, "real"): errs(10.0, real),
    }
    entries = [("base", "t"), ("more", "t")]
    assert shared_activities(errors, entries) == {"walk"}
    text = "\n".join(
        section(errors, {}, {"base": sites, "more": sites}, ("loc_rot_err",), ["base", "more"])
    )
    assert "more × t: all 2 sites gap ratio 1.00" in text  # 10 / mean(5, 15): the artefact
    line = next(x for x in text.splitlines() if "every entry shares" in x)
    assert "without free_clips" in line and ": 2.00 [" in line and "(synthetic 5.0" in line
    assert sum("every entry shares" in x for x in text.splitlines()) == 1  # not for "base"


def test_rank_agreement_resamples_the_shared_test_sequences_jointly():
    """Placements tested on the same clips share each clip's difficulty: a bootstrap that
    resampled clips separately per placement would scatter their means and pull rho to 0,
    leaving the point estimate above its own interval."""
    import numpy as np

    from benchmarks.sim_to_real import rank_agreement

    rng = np.random.default_rng(0)
    clips = np.repeat([f"c{i}" for i in range(5)], 8)
    clip_effect = np.repeat(rng.normal(0, 5.0, 5), 8)  # far larger than the placements' spread
    subjects = np.repeat([f"s{i}" for i in range(10)], 6)
    real, synth = [], []
    for p in range(12):
        real.append((10 + 0.3 * p + clip_effect + rng.normal(0, 0.2, 40), clips))
        synth.append((5 + 0.2 * p + rng.normal(0, 0.2, 60), subjects))
    ra = rank_agreement(real, synth)
    assert ra["spearman"] > 0.9
    assert ra["low"] <= ra["spearman"] <= ra["high"] and ra["low"] > 0.6


def test_rank_agreement_difference_between_two_entries():
    import numpy as np

    from benchmarks.sim_to_real import rank_agreement_difference

    rng = np.random.default_rng(2)
    clips = np.repeat([f"c{i}" for i in range(5)], 8)
    subjects = np.repeat([f"s{i}" for i in range(10)], 6)
    real = [(10 + 0.5 * p + rng.normal(0, 0.3, 40), clips) for p in range(12)]
    agree = [(5 + 0.3 * p + rng.normal(0, 0.2, 60), subjects) for p in range(12)]
    disagree = [(5 - 0.3 * p + rng.normal(0, 0.2, 60), subjects) for p in range(12)]
    same = rank_agreement_difference((real, agree), (real, agree))
    assert same["difference"] == 0 and same["low"] <= 0 <= same["high"] and same["n"] == 12
    worse = rank_agreement_difference((real, agree), (real, disagree))
    assert worse["difference"] < -1.5 and worse["high"] < 0 and worse["p_value"] < 0.01


def test_sim_to_real_compares_each_entry_with_the_one_before():
    import numpy as np

    from benchmarks.sim_to_real import section

    rng = np.random.default_rng(1)
    sites = ("pelvis", "head")
    walk = np.array([f"s{i}/walk" for i in range(8) for _ in range(4)])
    real = np.array([f"clip{i}/clip{i}" for i in range(5) for _ in range(4)])
    noise = rng.normal(0, 0.05, len(real))
    errors = {}
    for name, real_mean in (("a", 12.0), ("b", 10.0), ("c", 9.0)):
        errors[(name, "t", sites, "all")] = {
            0: {"loc_rot_err": rng.normal(5.0, 0.1, len(walk)), "sequence": walk}
        }
        errors[(name, "t", sites, "real")] = {
            0: {"loc_rot_err": real_mean + noise, "sequence": real}
        }
    labels = {(n, "t", sites): "dip6" for n in "abc"}
    lines = section(errors, labels, {}, ("loc_rot_err",), ["a", "b", "c"])
    assert any(x.startswith("- c × t, dip6: -3.00") for x in lines)  # against the first
    assert any(x.startswith("- c − b × t, dip6: -1.00") for x in lines)  # against the one before
    assert not any(x.startswith("- b − a") for x in lines)  # that one is the first comparison


def test_sim_to_real_pairs_each_placement_with_dip6_on_the_real_clips():
    """Whether a placement beats dip6 on real motion is the claim users act on: every row of
    the sim-to-real table carries it, paired over the real windows, n.s. where it holds 0."""
    import numpy as np

    from benchmarks.sim_to_real import section

    rng = np.random.default_rng(4)
    walk = np.array([f"s{i}/walk" for i in range(8) for _ in range(4)])
    real = np.array([f"clip{i}/clip{i}" for i in range(6) for _ in range(4)])
    clip = np.repeat(rng.normal(0, 3.0, 6), 4)  # hard clips are hard for every placement
    rows = {"dip6": 12.0, "chosen": 10.0, "tie": 12.0}
    errors, labels = {}, {}
    for i, (name, real_mean) in enumerate(rows.items()):
        sites = ("pelvis", f"site{i}")
        labels[("e", "t", sites)] = name
        errors[("e", "t", sites, "all")] = {
            0: {"loc_rot_err": rng.normal(5.0, 0.1, len(walk)), "sequence": walk}
        }
        errors[("e", "t", sites, "real")] = {
            0: {"loc_rot_err": real_mean + clip + rng.normal(0, 0.3, len(real)), "sequence": real}
        }
    lines = section(errors, labels, {}, ("loc_rot_err",), ["e"])
    assert any("real: vs dip6 (paired)" in x for x in lines)
    row = {x.split("|")[1].strip(): x for x in lines if x.startswith("| ")}
    assert row["dip6"].endswith("| 0 (itself) |")
    chosen = row["chosen"].split("|")[-2]
    assert float(chosen.split()[0]) == pytest.approx(-2.0, abs=0.3) and "n.s." not in chosen
    assert "(n.s.)" not in chosen  # six clips let the sign-flip test reach 0.031
    assert "(n.s.)" in row["tie"].split("|")[-2]


def test_paired_cells_mark_what_is_not_shown_and_never_contradict_their_p_value():
    """Five clips: the sign-flip test cannot reach 0.05, so the interval holds 0 and the cell
    says n.s.; twenty clips show the same difference."""
    import numpy as np

    from benchmarks.stats import fmt_paired
    from placement.stats import paired_difference

    rng = np.random.default_rng(5)

    def cell(n_seq, delta):
        seqs = np.repeat([f"c{i}" for i in range(n_seq)], 4)
        b = rng.normal(10, 2, (2, len(seqs)))
        return fmt_paired(paired_difference(b + delta + rng.normal(0, 0.1, b.shape), b, seqs))

    few, many, none = cell(5, -2.0), cell(20, -2.0), cell(20, 0.0)
    assert few.endswith("(n.s.)") and "p=0.062" in few
    assert "(" not in many.split("p=")[1]  # shown: no mark
    assert none.endswith("(n.s.)")


def test_config_digest_ignores_later_fields_at_their_defaults():
    from dataclasses import replace

    quick = load_config("quick")
    # validation windows every window length changed what a grid computes, so its digest
    assert quick.digest() == "0ec8609f202f"
    # with the earlier validation windows stated, the digest a config had before the
    # sim-to-real fields existed (a finished run resumes)
    earlier = [replace(e, data=replace(e.data, val_stride=e.data.stride)) for e in quick.datasets]
    assert replace(quick, datasets=earlier).digest() == "ecb6be1e2858"
    real = replace(quick, datasets=[replace(quick.datasets[0], real_test="deepmimic")])
    assert real.digest() != quick.digest()
    # the grid built in Python from the run configuration's sections has the TOML's digest
    from benchmarks.config import BenchmarkConfig, DatasetEntry
    from placement.config import DataConfig, RunConfig, StrategyConfig, SurrogateConfig

    entry = quick.datasets[0]
    built = BenchmarkConfig(
        "mine",
        datasets=[DatasetEntry("synthetic", DataConfig(params=entry.data.params),
                               groups=entry.groups)],
        base=RunConfig(surrogate=SurrogateConfig(train={"epochs": 8})),
        strategies=["ablation", {"name": "backward"}, StrategyConfig("optuna", {"n_trials": 40})],
        k=[3, 6], validation_seeds=[0, 1, 2], fidelity_candidates=12,
        retrain={"epochs": 3}, surrogate_params=quick.surrogate_params,
    )  # fmt: skip
    assert built.digest() == quick.digest()


def test_sim_to_real_training_table_pairs_epoch_counts():
    import numpy as np

    from experiments.sim_to_real_training import table

    rng = np.random.default_rng(3)
    real_seqs = np.repeat([f"c{i}/c{i}" for i in range(5)], 6)
    synth_seqs = np.repeat([f"s{i}/walk" for i in range(6)], 5)

    def group(mean, n):
        return {m: [rng.normal(mean, 0.1, n) for _ in range(2)] for m in ("loc_rot_err", "sip_err")}

    result = {
        "errors": {
            4: {"synthetic": group(6.0, 30), "real": group(12.0, 30)},
            40: {"synthetic": group(3.0, 30), "real": group(7.5, 30)},
        },
        "sequences": {"synthetic": synth_seqs, "real": real_seqs},
    }
    lines = table(result, [4, 40])
    row4 = next(x for x in lines if x.startswith("| 4 | loc_rot_err"))
    row40 = next(x for x in lines if x.startswith("| 40 | loc_rot_err"))
    cells4, cells40 = row4.split(" | "), row40.split(" | ")
    assert float(cells4[4].split()[0]) == pytest.approx(2.0, abs=0.03) and row4.endswith("| – |")
    assert float(cells40[4].split()[0]) == pytest.approx(2.5, abs=0.03)
    assert cells40[5].startswith("-4.5")  # paired: real error at 40 epochs minus at 4


def test_sim_to_real_dev_table_pairs_variants_by_clip():
    import numpy as np

    from experiments.sim_to_real_dev import table

    rng = np.random.default_rng(4)
    clips = [f"c{i}" for i in range(9)]
    real_seqs = np.repeat(clips, 4)
    synth_seqs = np.repeat([f"s{i}/walk" for i in range(6)], 5)

    def group(mean, n):
        return {m: rng.normal(mean, 0.1, (1, n)) for m in ("loc_rot_err", "sip_err")}

    result = {
        "errors": {
            "base": {"synthetic": group(5.0, 30), "real": group(12.0, 36)},
            "varied": {"synthetic": group(5.0, 30), "real": group(9.0, 36)},
        },
        "sequences": {"synthetic": synth_seqs, "real": real_seqs},
        "clips": clips,
    }
    lines = table(result, [("base", {}), ("varied", {"perturb": 4})])
    base = next(x for x in lines if x.startswith("| base | loc_rot_err"))
    varied = next(x for x in lines if x.startswith("| varied | loc_rot_err"))
    assert base.endswith("| – |") and float(base.split(" | ")[4].split()[0]) == pytest.approx(
        2.4, abs=0.03
    )
    diff = varied.split(" | ")[5]
    assert float(diff.split()[0]) == pytest.approx(-3.0, abs=0.05)
    assert "p=0.0039" in diff  # nine clips: the sign-flip floor, 2 / 2**9
    per_clip = [
        x.strip("| ").split(" | ") for x in lines if x.startswith("| c") and "clip" not in x
    ]
    assert [c[0] for c in per_clip] == clips
    assert all(abs(float(c[1]) - 12) < 0.2 and abs(float(c[2]) - 9) < 0.2 for c in per_clip)


def test_a_grid_is_a_base_run_and_its_axes(tmp_path):
    """The shared fields live in the base run; a file with them at the top still reads (with
    a warning) into the same grid, digest included; entries take the base data's fields they
    leave out; the grid's tables read back to the same grid."""
    import warnings

    from benchmarks.config import from_dict

    entry = '[[datasets]]\nname = "s"\n[[datasets]]\nname = "r"\nnormalization = "global"\n'
    new = tmp_path / "new.toml"
    new.write_text(
        'name = "g"\nk = [3]\n[base]\ndata = { window = 32, stride = 16, normalization = '
        '"root_relative" }\nsurrogate = { train = { epochs = 2 } }\nproblem = { constraints = '
        '{ required = ["pelvis"], site_cost = { head = 2.0 } } }\ncompute = { device = "cpu" }\n'
        + entry
    )
    old = tmp_path / "old.toml"
    old.write_text(
        'name = "g"\nk = [3]\nwindow = 32\nstride = 16\ntrain = { epochs = 2 }\nrequired = '
        '["pelvis"]\nsite_cost = { head = 2.0 }\ndevice = "cpu"\n'
        + entry.replace('name = "s"\n', 'name = "s"\nnormalization = "root_relative"\n')
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        grid = load_config(new)
    with pytest.warns(DeprecationWarning, match="window as base.data.window"):
        flat = load_config(old)
    assert grid.digest() == flat.digest() and grid.to_dict() == flat.to_dict()
    assert (grid.window, grid.stride, grid.train, grid.device) == (32, 16, {"epochs": 2}, "cpu")
    assert grid.required == ["pelvis"] and grid.site_cost == {"head": 2.0}
    # the first entry took the base's normalization; the second set its own
    assert [d.data.normalization for d in grid.datasets] == ["root_relative", "global"]
    assert [d.data.window for d in grid.datasets] == [32, 32]
    assert grid.surrogate("birnn").train == {"epochs": 2}
    again = from_dict(grid.to_dict())
    assert again.digest() == grid.digest() and again.to_dict() == grid.to_dict()
    moved = grid.with_compute(device="cpu", executor="dask://127.0.0.1:8786")
    assert moved.executor == "dask://127.0.0.1:8786" and moved.digest() == grid.digest()


def test_a_python_grid_refuses_an_entry_off_the_base_window():
    from benchmarks.config import BenchmarkConfig, DatasetEntry
    from placement.config import DataConfig, RunConfig
    from placement.core.errors import ConfigError

    with pytest.raises(ConfigError, match=r"datasets\[0\].window: is 32 but the grid's is 64"):
        BenchmarkConfig("g", datasets=[DatasetEntry("s", DataConfig(window=32))])
    grid = BenchmarkConfig("g", datasets=[DatasetEntry("s", DataConfig(window=32))],
                           base=RunConfig(data=DataConfig(window=32)))  # fmt: skip
    assert grid.window == 32
    with pytest.raises(ConfigError, match="base.problem.k: is an axis of the grid"):
        BenchmarkConfig("g", datasets=[DatasetEntry("s")], base={"problem": {"k": 4}})
