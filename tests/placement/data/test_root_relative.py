"""Root-relative features are taken relative to the pelvis sensor, so every placement over
them must hold it: windows, scorers, searches, any-subset training and the benchmark's
reference placements all keep it (a placement without it would read a sensor it lacks)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from benchmarks.config import load_config
from benchmarks.harness import random_placement, reference_placements
from placement.core import registry
from placement.core.candidates import Candidate
from placement.core.constraints import Constraints
from placement.core.errors import InputError
from placement.core.sites import SMPL_SITES
from placement.scorers import MaskedScorer, RetrainScorer
from placement.testing import OracleModel, signal_dataset
from surrogates.training import TrainConfig, _random_site_mask


def _windows(normalization: str):
    return signal_dataset(n=20).windows(12, 12, normalization=normalization)


def test_root_relative_windows_refuse_a_placement_without_the_pelvis():
    rooted, plain = _windows("root_relative"), _windows("global")
    assert rooted.required_sites == {"pelvis"} and plain.required_sites == frozenset()
    for subset in (rooted.with_sites, rooted.masked):
        with pytest.raises(InputError, match="pelvis sensor, so every placement needs it"):
            subset(["head", "left_wrist"])
    assert rooted.with_sites(["pelvis", "head"]).pool.names == ("pelvis", "head")
    assert plain.with_sites(["head", "left_wrist"]).pool.names == ("head", "left_wrist")


def test_scorers_on_root_relative_windows_need_the_pelvis():
    w = _windows("root_relative")
    masked = MaskedScorer(OracleModel(w.pool.names), w)
    retrain = RetrainScorer(w, w, "transformer", train_config=TrainConfig(epochs=1))
    without = Candidate.from_sites(w.pool, ["left_wrist", "right_knee"])
    for scorer in (masked, retrain):
        assert scorer.required_sites == {"pelvis"}
        assert scorer.describe()["required_sites"] == ["pelvis"]
        with pytest.raises(InputError, match=r"needs \['pelvis'\] in every placement"):
            scorer.score_one(without)
        assert scorer.cost.evaluations == 0  # refused before any work
    plain = _windows("global")
    assert "required_sites" not in MaskedScorer(OracleModel(plain.pool.names), plain).describe()


def test_a_search_on_root_relative_windows_keeps_the_pelvis():
    w = _windows("root_relative")
    scorer = MaskedScorer(OracleModel(w.pool.names), w)
    # unconstrained, the oracle's best pair is the two signal sites (left_wrist, right_knee)
    sel = registry.load("strategy", "backward")().select(scorer, 2, seed=0)
    assert "pelvis" in sel.sites and sel.config["constraints"]["required"] == ["pelvis"]
    with pytest.raises(InputError, match=r"\['pelvis'\] are forbidden"):
        registry.load("strategy", "backward")().select(
            scorer, 2, constraints=Constraints(forbidden={"pelvis"})
        )


def test_any_subset_masks_keep_the_required_sites_and_draw_as_before():
    a = _random_site_mask(500, 6, torch.Generator().manual_seed(3))
    b = _random_site_mask(500, 6, torch.Generator().manual_seed(3), always=[2])
    assert b[:, 2].all() and not a[:, 2].all()
    keep = [0, 1, 3, 4, 5]
    assert torch.equal(a[:, keep], b[:, keep])  # the same draw, the required column set


def test_random_references_hold_the_required_sites():
    pool = SMPL_SITES
    refs = reference_placements(pool, [6], ["random:20", "dip6"], required=["pelvis"])
    randoms = [s for label, s in refs.items() if label.startswith("random")]
    assert len(randoms) == len(set(randoms)) == 20
    assert all("pelvis" in s and len(s) == 6 for s in randoms)
    # without required sites the draws are the ones earlier versions made
    rng = np.random.default_rng(0)
    old = tuple(sorted(rng.choice(pool.names, 6, replace=False), key=pool.names.index))
    assert reference_placements(pool, [6], ["random"])["random6"] == old
    assert random_placement(np.random.default_rng(0), pool, 6) == old
    with pytest.raises(ValueError, match="'imuposer' lacks the required sites"):
        reference_placements(pool, [6], ["imuposer"], required=["pelvis"])


def test_a_root_relative_benchmark_entry_needs_the_pelvis_required(tmp_path):
    entry = '[[datasets]]\nname = "rooted"\nnormalization = "root_relative"\n'
    bad = tmp_path / "bad.toml"
    bad.write_text(entry)
    with pytest.raises(ValueError, match=r'constraints = \{ required = \["pelvis"\] \}'):
        load_config(bad)
    good = tmp_path / "good.toml"
    good.write_text('[base]\nproblem = { constraints = { required = ["pelvis"] } }\n' + entry)
    assert load_config(good).required == ["pelvis"]
    # every shipped root-relative config requires it
    from experiments.common import experiment_config

    for name in ("sim_to_real_features", "sim_to_real_smooth", "sim_to_real_explore"):
        assert "pelvis" in experiment_config(name).required
    assert "pelvis" in load_config("sim_to_real").required


def test_select_sensors_on_root_relative_features_keeps_the_pelvis(cache_dir, tiny_dataset):
    from placement.api import select_sensors

    data = {"source": signal_dataset(n=20), "window": 12, "stride": 12,
            "normalization": "root_relative"}  # fmt: skip
    common = {
        "data": data,
        "surrogate": {
            "network": {"d_model": 16, "layers": 1, "heads": 2, "ff": 32},
            "train": {"epochs": 1, "batch_size": 8},
        },
        "compute": {"cache_dir": cache_dir, "progress": False},
    }
    # refused before any training: a forbidden pelvis, a reference without it
    with pytest.raises(InputError, match=r"\['pelvis'\] are forbidden"):
        select_sensors(2, "backward", constraints={"forbidden": ["pelvis"]}, **common)
    with pytest.raises(InputError, match="search pool .* must hold \\['pelvis'\\]"):
        select_sensors(2, "backward", problem={"pool": ["head", "left_wrist", "right_knee"]},
                       **common)  # fmt: skip
    with pytest.raises(InputError, match="reference 'imuposer' lacks"):
        select_sensors(
            2, "backward", problem={"references": ("imuposer",)},
            **{**common, "data": {**data, "source": tiny_dataset}},
        )  # fmt: skip
    sel = select_sensors(2, "backward", problem={"references": ("all",)}, **common)
    assert "pelvis" in sel.sites
    assert sel.config["resolved"]["search"]["constraints"]["required"] == ["pelvis"]
