"""The retrain scorer and the any-subset surrogate."""

from __future__ import annotations

import pytest

from placement.api import prepare
from placement.core.candidates import Candidate
from placement.scorers.retrain import RetrainScorer
from surrogates.training import TrainConfig
from tests.conftest import SIGNAL_NET
from tests.helpers import signal_dataset, uncached

CFG = TrainConfig(epochs=25, batch_size=8, patience=25)


@pytest.fixture(scope="module")
def windows():
    tr, va, _ = signal_dataset().split(seed=0)
    return tr.windows(24, 24), va.windows(24, 24)


def test_retrain_scores_the_signal_sites_best_and_caches_on_disk(windows, tmp_cache):
    train, val = windows
    scorer = RetrainScorer(train, val, "transformer", surrogate_params=SIGNAL_NET, train_config=CFG)
    good = Candidate.from_sites(scorer.pool, ["left_wrist", "right_knee"])
    bad = Candidate.from_sites(scorer.pool, ["pelvis", "head"])
    s_good, s_bad = scorer.score([good, bad])
    assert s_good["loc_rot_err"] < 0.5 * s_bad["loc_rot_err"]
    assert scorer.cost.trainings == 2 and scorer.cost.evaluations == 2
    assert len(list((tmp_cache / "retrain").glob("*.json"))) == 2
    again = RetrainScorer(train, val, "transformer", surrogate_params=SIGNAL_NET, train_config=CFG)
    assert again.score([good])[0] == s_good
    assert again.cost.trainings == 0  # read back from disk: nothing retrained
    other = RetrainScorer(
        train,
        val,
        "transformer",
        surrogate_params=SIGNAL_NET,
        train_config=TrainConfig(epochs=2),
    )
    assert other.key(good) != scorer.key(good)


def test_a_batch_stopped_part_way_keeps_the_trainings_that_finished(
    windows, tmp_cache, monkeypatch
):
    """The second of three trainings fails (a lost job): the first was stored as it came,
    so the rerun trains only the two that did not finish."""
    import placement.scorers.retrain as retrain

    train, val = windows
    real, calls = retrain._train_and_score, []

    def fails_second(*args):
        calls.append(args[4].pool.names)
        if len(calls) == 2:
            raise RuntimeError("the worker was lost")
        return real(*args)

    monkeypatch.setattr(retrain, "_train_and_score", fails_second)
    cfg = TrainConfig(epochs=1, batch_size=8)
    cands = [["left_wrist", "right_knee"], ["pelvis", "head"], ["left_wrist", "head"]]

    def scorer():
        return RetrainScorer(train, val, "transformer", surrogate_params=SIGNAL_NET,
                             train_config=cfg)  # fmt: skip

    first = scorer()
    with pytest.raises(RuntimeError, match="the worker was lost"):
        first.score([Candidate.from_sites(first.pool, c) for c in cands])
    assert len(list((tmp_cache / "retrain").glob("*.json"))) == 1  # the finished one
    again = scorer()
    again.score([Candidate.from_sites(again.pool, c) for c in cands])
    assert again.cost.trainings == 2 and len(calls) == 4  # the first one was not retrained


def test_retrain_in_parallel_processes_matches_serial(windows, tmp_path):
    train, val = windows
    cands = [["left_wrist", "right_knee"], ["pelvis", "head"], ["left_wrist", "head"]]
    results = {}
    for n_jobs in (1, 2):
        scorer = uncached(
            lambda n_jobs=n_jobs: RetrainScorer(
                train,
                val,
                "birnn",
                surrogate_params={"hidden": 16, "layers": 1},
                train_config=TrainConfig(epochs=2, batch_size=8),
                n_jobs=n_jobs,
            )
        )
        results[n_jobs] = scorer.score([Candidate.from_sites(scorer.pool, c) for c in cands])
        assert scorer.cost.trainings == 3
    for a, b in zip(results[1], results[2]):
        assert a["loc_rot_err"] == pytest.approx(b["loc_rot_err"], rel=1e-3)


@pytest.mark.slow
def test_backward_with_the_retrain_scorer(windows, tmp_cache):
    from strategies.greedy import ForwardStrategy

    train, val = windows
    scorer = RetrainScorer(train, val, "transformer", surrogate_params=SIGNAL_NET, train_config=CFG)
    sel = ForwardStrategy().select(scorer, 1, pool=["pelvis", "left_wrist", "head"])
    assert sel.sites == ("left_wrist",)
    assert sel.cost["trainings"] == 3 and sel.config["scorer"]["name"] == "retrain"


def test_prepare_with_retrain_scorer_trains_no_whole_pool_model(tmp_path):
    wb = prepare(
        {"source": signal_dataset(), "window": 24, "stride": 24},
        {"network": SIGNAL_NET},
        {"kind": "retrain", "options": {"epochs": 1}},
        compute={"cache_dir": tmp_path, "progress": False},
    )
    assert wb.surrogate is None and isinstance(wb.scorer, RetrainScorer)
    assert wb.config["scorer"]["train"]["epochs"] == 1
    with pytest.raises(ValueError, match="unknown scorer"):
        prepare(signal_dataset(), scorer="oracle", compute={"progress": False})


def test_random_site_masks_keep_at_least_one_site():
    import torch

    from surrogates.training import _random_site_mask

    gen = torch.Generator().manual_seed(0)
    mask = _random_site_mask(4000, 8, gen)
    assert mask.shape == (4000, 8) and mask.any(1).all()
    # keep probability ~ U(0.1, 1): mean 0.55, and both near-empty and full masks occur
    assert 0.5 < mask.float().mean() < 0.6
    assert (mask.sum(1) == 1).any() and (mask.sum(1) == 8).any()


def test_any_subset_surrogate_ranks_subsets(tmp_path):
    data = signal_dataset(("left_wrist", "right_knee", "head"), shares=(12, 8, 4))
    anys = prepare(
        {"source": data, "window": 24, "stride": 24},
        {"network": SIGNAL_NET, "any_subset": True,
         "train": {"epochs": 25, "batch_size": 8, "patience": 25}},
        compute={"cache_dir": "", "progress": False},
    )  # fmt: skip
    assert anys.scorer.surrogate_kind == "any-subset"
    assert anys.scorer.describe()["surrogate"] == "any-subset"
    assert anys.config["train"]["any_subset"] and anys.surrogate.any_subset
    pool = anys.scorer.pool
    errs = [
        anys.scorer.score_one(Candidate.from_sites(pool, c))["loc_rot_err"]
        for c in (
            ["left_wrist", "right_knee", "head"],
            ["left_wrist", "right_knee"],
            ["left_wrist"],
            ["head"],
            ["pelvis"],
        )
    ]
    assert errs == sorted(errs)
