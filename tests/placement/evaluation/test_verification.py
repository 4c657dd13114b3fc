"""Verified placements: paired statistics, successive halving, the fine-tune scorer, and the
verification stage of select_sensors / the CLI (resumable)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from placement.api import select_sensors
from placement.cli import main
from placement.config import RunConfig
from placement.core.candidates import Candidate
from placement.core.errors import InputError
from placement.core.scoring import Scorer
from placement.core.sites import SMPL_SITES
from placement.evaluation.verify import Rung, successive_halving
from placement.scorers.finetune import FinetuneScorer
from placement.stats import PairedComparison, mean_interval, min_sequences, paired_difference
from placement.testing import check_scorer, signal_dataset
from surrogates.training import TrainConfig, train_surrogate
from tests.conftest import TINY_DATA, TINY_NET
from tests.helpers import uncached


def _paired(delta: float, n_seq=12, per_seq=8, n_seeds=3, seed=0):
    """Errors of two placements on the same windows: shared difficulty per window and seed,
    plus independent noise, and a true difference ``delta`` (a - b)."""
    rng = np.random.default_rng(seed)
    difficulty = rng.normal(10, 3, size=(n_seeds, n_seq * per_seq))
    b = difficulty + rng.normal(0, 0.5, size=difficulty.shape)
    a = difficulty + delta + rng.normal(0, 0.5, size=difficulty.shape)
    seqs = np.repeat([f"s{i}" for i in range(n_seq)], per_seq)
    return a, b, seqs


def test_paired_difference_finds_a_known_difference():
    a, b, seqs = _paired(-1.0)
    c = paired_difference(a, b, seqs)
    assert c.low < -1.0 < c.high and c.high < 0 and c.significant
    assert c.p_value < 0.01 and c.n_sequences == 12 and c.n_seeds == 3
    assert c.verdict("winner", "dip6", "°").startswith("winner beats dip6 by 1.0")
    # unpaired intervals of the two means overlap: pairing is what shows the difference
    ma, la, ha = mean_interval(a, seqs)
    mb, lb, hb = mean_interval(b, seqs)
    assert la < hb


def test_paired_difference_shows_no_difference_where_there_is_none():
    a, b, seqs = _paired(0.0, seed=3)
    c = paired_difference(a, b, seqs)
    assert c.low < 0 < c.high and not c.significant and c.p_value > 0.05
    assert "no difference shown" in c.verdict("winner", "dip6")


def test_the_interval_p_value_and_verdict_of_a_comparison_always_agree():
    """On 300 random paired data sets (3 to 30 sequences, exact and random sign flips, one to
    three seeds, differences from none to clear): the interval excludes 0 exactly when
    p <= 0.05, it holds the mean, and the verdict follows the interval."""
    rng = np.random.default_rng(11)
    shown = 0
    for _ in range(300):
        n_seq, per, n_seeds = (
            int(rng.integers(3, 31)),
            int(rng.integers(1, 5)),
            int(rng.integers(1, 4)),
        )
        seqs = np.repeat([f"s{i}" for i in range(n_seq)], per)
        b = rng.normal(10, 2, (n_seeds, len(seqs)))
        offset = rng.normal(0, 1, n_seq).repeat(per) * rng.uniform(0, 1)
        a = b + offset + rng.normal(rng.normal(0, 0.3), 0.5, b.shape)
        c = paired_difference(a, b, seqs, n_flips=2000)
        assert c.low <= c.mean <= c.high
        assert c.significant == (c.p_value <= 0.05), c
        assert ("no difference shown" in c.verdict("a", "b")) == (not c.significant)
        shown += c.significant
    assert 30 < shown < 270  # both kinds occurred


def test_five_sequences_can_show_no_difference_at_95_percent():
    """The smallest two-sided sign-flip p-value on five sequences is 2/32: a large, consistent
    difference is still not shown, by the interval as by the p-value."""
    a, b, seqs = _paired(-2.0, n_seq=5)
    c = paired_difference(a, b, seqs)
    assert c.p_value == pytest.approx(2 / 32) and not c.significant and not c.bounded
    assert "5 test sequences are too few for a 95% CI: it needs 6" in c.verdict("a", "b")
    assert c.to_dict()["low"] is None and PairedComparison.from_dict(c.to_dict()) == c
    assert paired_difference(a, b, seqs, level=0.9).significant  # 0.0625 <= 0.1


def test_paired_difference_resamples_sequences_not_windows():
    """Windows of one sequence share a sequence-level offset: clustering widens the interval
    (and raises p) against treating every window as independent."""
    rng = np.random.default_rng(1)
    seqs = np.repeat([f"s{i}" for i in range(6)], 50)
    offset = np.repeat(rng.normal(0, 1.0, 6), 50)
    a = 10 + offset + rng.normal(0, 0.1, 300)
    b = np.full(300, 10.0)
    clustered = paired_difference(a, b, seqs)
    naive = paired_difference(a, b)
    assert clustered.half_width > 3 * naive.half_width
    assert clustered.p_value > naive.p_value


def test_paired_difference_refuses_unpaired_input():
    with pytest.raises(InputError, match="paired"):
        paired_difference(np.ones((2, 5)), np.ones((3, 5)))


class NoisyScorer(Scorer):
    """Known true errors plus seeded noise whose size is the rung's fidelity."""

    name = "noisy"

    def __init__(self, truth, sd, seed):
        super().__init__(SMPL_SITES)
        self.truth, self.sd = truth, sd
        self.rng = np.random.default_rng(seed)

    def _evaluate(self, candidates):
        out = []
        for c in candidates:
            v = self.truth[c.members] + self.rng.normal(0, self.sd)
            out.append({"loc_rot_err": float(v)})
        return out


@pytest.mark.parametrize("seed", range(5))
def test_successive_halving_keeps_the_true_best(seed):
    names = SMPL_SITES.names
    cands = [Candidate(SMPL_SITES, frozenset(names[i : i + 3])) for i in range(0, 24, 3)]
    truth = {c.members: float(i) for i, c in enumerate(cands)}  # cands[0] is the best
    order = np.random.default_rng(seed).permutation(len(cands))
    rungs = [
        Rung("cheap", NoisyScorer(truth, 0.4, seed)),
        Rung("better", NoisyScorer(truth, 0.2, seed + 100)),
        Rung("exact", NoisyScorer(truth, 0.0, seed + 200)),
    ]
    survivors, history = successive_halving([cands[i] for i in order], rungs, eta=2)
    assert survivors[0] == cands[0] and survivors[1] == cands[1]
    assert [len(h["ranked"]) for h in history] == [8, 4, 2]
    assert [h["kept"] for h in history] == [4, 2, 2]


def test_finetune_scorer_keeps_the_scorer_contract(tmp_path):
    data = signal_dataset(n=30, t=12)
    w = data.windows(12, 12)
    base, info = train_surrogate(
        "transformer",
        w,
        w,
        any_subset=True,
        surrogate_params=TINY_NET["transformer"],
        train={"epochs": 1, "batch_size": 16},
        cache_dir=tmp_path,
        progress=False,
    )
    cfg = TrainConfig(epochs=1, batch_size=16)
    check_scorer(lambda: uncached(lambda: FinetuneScorer(base, w, w, train_config=cfg)))
    plain, _ = train_surrogate(
        "transformer",
        w,
        w,
        surrogate_params=TINY_NET["transformer"],
        train={"epochs": 1},
        cache_dir="",
        progress=False,
    )
    with pytest.raises(InputError, match="any-subset"):
        FinetuneScorer(plain, w, w)


VERIFY = {"n": 4, "finetune_epochs": 1, "retrain_epochs": 1, "seeds": [0, 1]}
SMALL_DATA = {"params": {**TINY_DATA, "n_subjects": 6}, "window": 32, "stride": 16}
SMALL_NET = {"network": TINY_NET["transformer"], "train": {"epochs": 2, "batch_size": 16}}


def small(tmp_path, **data):
    """select_sensors keywords of the small verification runs (``data``: DataConfig fields)."""
    return {
        "data": {**SMALL_DATA, **data},
        "surrogate": SMALL_NET,
        "compute": {"cache_dir": str(tmp_path), "progress": False},
    }


@pytest.mark.slow
def test_verified_selection_records_statistics_and_resumes(tmp_path):
    first = select_sensors(3, "forward", verify=VERIFY, **small(tmp_path))
    v = first.verification
    assert list(first.sites) == v["winner"] and v["runner_up"] and v["winner"] != v["runner_up"]
    assert [r["rung"] for r in v["rungs"]] == ["finetune", "retrain"]
    assert [len(r["ranked"]) for r in v["rungs"]] == [4, 2]
    assert set(v["placements"]) == {"winner", "runner_up", "dip6", "all24"}
    for label, comp in v["comparisons"].items():
        c = comp["loc_rot_err"]
        if c["n_sequences"] < min_sequences():  # too few for a bounded 95 % interval
            assert c["low"] is None and c["high"] is None and not c["significant"]
        else:
            assert c["low"] <= c["mean"] <= c["high"]
        assert 0 < c["p_value"] <= 1 and c["n_seeds"] == 2, label
    # supernet 1 + fine-tune 4 + retrain rung 2 + final: the rung's seed-0 models are reused,
    # so winner and runner-up train once more (seed 1) and each reference twice
    assert v["cost"]["trainings"] == 1 + 4 + 2 + (2 + 2 * 2)
    saved = json.loads(first.to_json())
    assert saved["verification"]["comparisons"]["dip6"]["loc_rot_err"]["n_seeds"] == 2
    # a second run finds every fine-tune, retrain and per-seed result on disk
    again = select_sensors(3, "forward", verify=VERIFY, **small(tmp_path))
    assert again.verification["cost"]["trainings"] == 0
    assert again.verification["comparisons"] == v["comparisons"]


def test_verify_is_checked_before_training(tmp_path):
    with pytest.raises(InputError, match="n >= 2"):
        select_sensors(3, "forward", verify=1, **small(tmp_path))
    with pytest.raises(InputError, match="verify.rounds: unknown field"):
        select_sensors(3, "forward", verify={"rounds": 2}, **small(tmp_path))
    with pytest.raises(InputError, match="held-out test subjects"):
        select_sensors(3, "forward", verify=4, **small(tmp_path, split=(0.2, 0.0)))
    assert not (tmp_path / "surrogates").exists()


@pytest.mark.slow
def test_verify_from_the_command_line(tmp_path, capsys):
    from tests.placement.test_cli import TINY

    rc = main(
        [
            "select",
            "--k",
            "2",
            "--strategy",
            "ablation",
            "--verify",
            "3",
            "--set",
            "verify=" + json.dumps({"finetune_epochs": 1, "retrain_epochs": 1, "seeds": [0, 1]}),
            "--out",
            str(tmp_path),
            "--cache-dir",
            str(tmp_path / "cache"),
            *TINY,
        ]
    )
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "verification: 2 retraining seeds" in out and "winner" in out and "dip6" in out
    assert (
        ("beats dip6" in out)
        or ("no difference shown between winner and dip6" in out)
        or ("worse than dip6" in out)
    )
    saved = json.loads(next(tmp_path.glob("selection-*.json")).read_text())
    assert saved["verification"]["winner"] == saved["sites"]


def test_stability_where_two_sites_carry_the_pose():
    from placement.evaluation.stability import selection_stability
    from tests.conftest import SIGNAL_NET, SIGNAL_TRAIN

    train_w, val_w, _, _ = signal_dataset().split_windows(24, 24, seed=0)
    run = {
        "problem": {"k": 2},
        "strategy": {"name": "forward"},
        "surrogate": {"network": SIGNAL_NET, "train": SIGNAL_TRAIN},
        "compute": {"cache_dir": ""},
    }
    with pytest.raises(InputError, match="selection_stability takes a RunConfig"):
        selection_stability(run, train_w, val_w, resamples=3)
    res = selection_stability(RunConfig.from_dict(run), train_w, val_w, resamples=3)
    assert res.frequencies["left_wrist"] == res.frequencies["right_knee"] == 1.0
    assert sorted(res.core) == ["left_wrist", "right_knee"] and res.stable
    assert sum(res.frequencies.values()) == pytest.approx(2.0)
    assert "the same placement every time" in res.summary()
    recorded = res.config["run"]  # the run once, as a selection records it
    assert recorded["problem"]["k"] == 2 and recorded["surrogate"]["network"] == SIGNAL_NET
    assert (res.config["resamples"], res.config["threshold"]) == (3, 0.8)


def test_bootstrap_resamples_subjects_not_windows():
    from placement.evaluation.stability import bootstrap_subjects

    w = signal_dataset(n=30, t=12).windows(12, 12)
    b = bootstrap_subjects(w, seed=1)
    per_subject = {s: int((w.subjects == s).sum()) for s in np.unique(w.subjects)}
    drawn = {s: int((b.subjects == s).sum()) for s in np.unique(b.subjects)}
    assert all(n % per_subject[s] == 0 for s, n in drawn.items())  # whole subjects only
    assert len(b) == sum(drawn.values()) and len(drawn) < len(per_subject)  # some drawn twice


def test_stability_from_the_command_line(tmp_path, capsys):
    from tests.placement.test_cli import TINY

    args = [a for a in TINY if a != "--quiet"]
    rc = main(
        [
            "stability",
            "--k",
            "2",
            "--strategy",
            "ablation",
            "--resamples",
            "2",
            "--out",
            str(tmp_path),
            "--cache-dir",
            str(tmp_path / "cache"),
            "--quiet",
            "--device",
            "cpu",
            *args,
        ]
    )
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "selection stability over 2 bootstrap resamples" in out and "core sites" in out
    saved = json.loads(next(tmp_path.glob("stability-*.json")).read_text())
    assert len(saved["placements"]) == 2 and set(saved["frequencies"]) == set(SMPL_SITES.names)
    assert next(tmp_path.glob("stability-*.png")).read_bytes()[:4] == b"\x89PNG"


@pytest.mark.slow
def test_verification_on_real_sensors_with_a_robust_objective(tmp_path):
    sel = select_sensors(
        2,
        "forward",
        verify={**VERIFY, "n": 3},
        scorer={"objective": "drop_mean:loc_rot_err"},
        **small(tmp_path, sensors="watch"),
    )
    v = sel.verification
    # the rungs rank by the robust objective; the test windows carry the same sensors
    assert v["test"]["sensors"] == "watch" and v["test"]["draws"] == 1
    assert all("drop_mean:loc_rot_err" in r["score"] for rung in v["rungs"] for r in rung["ranked"])
    assert v["comparisons"]["dip6"]["loc_rot_err"]["n_seeds"] == 2


def test_a_runner_up_better_on_the_test_subjects_is_said_plainly():
    from placement.evaluation.verify import verification_table

    a, b, seqs = _paired(0.5)  # the winner 0.5 worse than the runner-up on the test subjects
    comp = paired_difference(a, b, seqs)
    m = {"mean": 10.0, "low": 9.0, "high": 11.0}
    verification = {
        "objective": "loc_rot_err",
        "config": {"seeds": [0, 1, 2], "retrain_epochs": 3},
        "test": {"subjects": ["s1", "s2"], "sequences": 12, "windows": 96},
        "placements": {"winner": {"metrics": {"loc_rot_err": m}, "sites": ["head"]},
                       "runner_up": {"metrics": {"loc_rot_err": m}, "sites": ["pelvis"]}},
        "comparisons": {"runner_up": {"loc_rot_err": comp.to_dict()}},
    }  # fmt: skip
    text = verification_table(verification)
    assert "winner is worse than runner_up by 0.47" in text
    assert "the runner-up did better on the test subjects" in text
    assert "test set is not used to pick" in text and "not compared" not in text
    verification["config"]["references_skipped"] = ["dip6"]
    assert "not compared: dip6 (the pool lacks its sites)" in verification_table(verification)


def test_a_reference_the_pool_cannot_hold_is_named_as_not_compared():
    """dip6 needs its six joints: on a pool without them the final round leaves it out, and
    the verification says so instead of dropping the row silently."""
    from placement.evaluation.verify import _final_placements

    pool = SMPL_SITES.subset(["pelvis", "left_wrist", "right_wrist", "head", "left_hip"])
    winner = Candidate.from_sites(pool, ["pelvis", "head"])
    final, skipped = _final_placements(pool, winner, None, ["dip6", "all"])
    assert list(final) == ["winner", "all5"] and skipped == ["dip6"]
    full, none = _final_placements(SMPL_SITES, Candidate.from_sites(SMPL_SITES, ["head"]),
                                   None, ["dip6"])  # fmt: skip
    assert "dip6" in full and none == []
