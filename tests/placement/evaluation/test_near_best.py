"""An answer a user can trust: the same sites whatever the machine's load, and the near-ties,
core and interchangeable sites said with every selection."""

from __future__ import annotations

import numpy as np
import pytest

from placement import compute
from placement.api import select_sensors
from placement.core.candidates import Candidate
from placement.core.scoring import Scorer
from placement.core.selection import Selection
from placement.core.sites import SMPL_SITES
from placement.evaluation.near_best import describe_sites, near_best, near_best_summary, site_shares
from placement.metrics import METRICS
from surrogates.training import TrainConfig
from tests.conftest import TINY_NET, TINY_TRAIN

POOL = SMPL_SITES.subset(["pelvis", "head", "left_wrist", "right_wrist", "left_knee"])


class WindowScorer(Scorer):
    """Per-window errors given by a table: placement -> (N,) errors over 8 sequences of 5
    windows, so the paired comparisons' answers are known."""

    name = "window-table"

    def __init__(self, table):
        super().__init__(POOL)
        self.table = {frozenset(k): np.asarray(v, dtype=float) for k, v in table.items()}

    def _evaluate(self, candidates):
        return [{m: float(self.table[c.members].mean()) for m in METRICS} for c in candidates]

    def window_errors(self, candidates):
        return [self.table[c.members] for c in candidates]

    @property
    def window_sequences(self):
        return np.repeat([f"s{i}" for i in range(8)], 5)


def _selection(scorer: Scorer, chosen, others) -> Selection:
    trace = [{"sites": list(Candidate.from_sites(POOL, p).sites),
              "score": scorer.score_one(Candidate.from_sites(POOL, p))}
             for p in [chosen, *others]]  # fmt: skip
    return Selection(
        sites=Candidate.from_sites(POOL, chosen).sites, k=len(chosen), strategy="table",
        pool=POOL.names, score=scorer.score_one(Candidate.from_sites(POOL, chosen)),
        objective="loc_rot_err", trace=trace,
    )  # fmt: skip


def test_a_runner_up_inside_the_noise_is_near_best_and_a_worse_one_is_not():
    rng = np.random.default_rng(0)
    base = 10 + rng.normal(0, 1, 40)
    a = ("pelvis", "head", "left_wrist")
    tied = ("pelvis", "head", "right_wrist")  # the same errors but for small noise
    worse = ("pelvis", "head", "left_knee")  # 1 degree worse on every window
    scorer = WindowScorer(
        {a: base, tied: base + rng.normal(0, 0.05, 40), worse: base + 1.0 + rng.normal(0, 0.05, 40),
         ("pelvis", "head"): base + 2}
    )  # fmt: skip
    sel = _selection(scorer, a, [tied, worse, ("pelvis", "head")])  # a 2-site one is ignored
    result = near_best(sel, scorer)
    assert result["evaluated"] == 2
    by_sites = {frozenset(c["sites"]): c for c in result["compared"]}
    assert by_sites[frozenset(tied)]["near"] and not by_sites[frozenset(worse)]["near"]
    assert by_sites[frozenset(worse)]["difference"]["low"] > 0.9  # worse - chosen ~ +1
    assert result["tie"] and result["n_sequences"] == 8
    assert result["core"] == ["pelvis", "head"]
    assert result["interchangeable"] == ["left_wrist"] and result["alternatives"] == ["right_wrist"]
    text = near_best_summary(result, 3)
    assert "core sites (in every near-best placement): pelvis, head" in text
    assert "left_wrist (or instead right_wrist)" in text and "tie: 1 other placement" in text


def test_a_clear_winner_is_no_tie_and_every_chosen_site_is_core():
    base = np.linspace(5, 15, 40)
    a, b = ("pelvis", "left_wrist"), ("pelvis", "right_wrist")
    scorer = WindowScorer({a: base, b: base + 0.5})
    result = near_best(_selection(scorer, a, [b]), scorer)
    assert not result["tie"] and result["core"] == ["pelvis", "left_wrist"]
    assert result["interchangeable"] == [] and result["placements"] == [list(a)]
    # the terminal summary of a decisive answer: no near-best, the runner-up shown worse
    text = near_best_summary(result, 2)
    assert text.startswith("near-best: 0 of the 1 other placements") and "  worse +0.500" in text
    assert "interchangeable: none" in text


def test_a_search_that_scored_no_other_placement_says_so():
    scorer = WindowScorer({("pelvis",): np.ones(40)})
    result = near_best(_selection(scorer, ("pelvis",), []), scorer)
    assert not result["tie"] and not result["compared"] and "no other placement" in result["note"]
    assert "no other placement" in near_best_summary(result, 1)


def test_site_groups_and_shares():
    pool = ["a", "b", "c", "d", "e"]
    parts = describe_sites([["a", "b", "c"], ["a", "b", "d"], ["a", "b", "e"], ["a", "d", "c"]],
                           pool)  # fmt: skip
    assert parts == {"core": ["a"], "interchangeable": ["b", "c"], "alternatives": ["d", "e"]}
    shares = site_shares([["a", "b"], ["a", "c"]], pool)
    assert shares == {"a": 1.0, "b": 0.5, "c": 0.5, "d": 0.0, "e": 0.0}


def test_the_masked_scorer_keeps_the_best_window_errors_bit_for_bit(transformer_workbench):
    scorer = transformer_workbench.scorer
    scorer.clear_cache()
    pool = scorer.pool
    cands = [Candidate.from_sites(pool, pool.names[i : i + 3]) for i in range(6)]
    scorer.keep_window_errors = 4
    try:
        scores = scorer.score(cands, metrics=(scorer.objective,))
        assert len(scorer._window_errors) == 4  # the best 4 of each placement size
        scorer.score([Candidate.from_sites(pool, pool.names[:5])], metrics=(scorer.objective,))
        assert len(scorer._window_errors) == 5
        best = sorted(range(6), key=lambda i: scores[i][scorer.objective])[:4]
        kept = scorer.window_errors([cands[i] for i in best])
        assert scorer.window_rescores == 0  # read, not scored again
        fresh = [row[scorer.objective] for row in scorer.per_window([cands[i] for i in best])]
        for k, f in zip(kept, fresh):
            np.testing.assert_array_equal(k, f)
        for i, errors in zip(best, kept):
            assert errors.mean() == pytest.approx(scores[i][scorer.objective], rel=1e-12)
        worst = max(range(6), key=lambda i: scores[i][scorer.objective])
        scorer.window_errors([cands[worst]])
        assert scorer.window_rescores == 1  # dropped from the kept ones: scored again
    finally:
        del scorer.keep_window_errors
        scorer.clear_cache()


def test_every_selection_carries_its_near_best_placements(transformer_workbench):
    sel = select_sensors(3, "forward", workbench=transformer_workbench)
    nb = sel.near_best
    assert nb["evaluated"] > 1 and nb["compared"] and nb["rescored"] == 0
    assert nb["placements"][0] == list(sel.sites)
    assert set(nb["core"]) | set(nb["interchangeable"]) == set(sel.sites)
    for c in nb["compared"]:
        assert len(c["sites"]) == 3 and c["sites"] != list(sel.sites)
    assert sel.cost["near_best_seconds"] >= 0
    assert Selection.from_dict(sel.to_dict()).near_best == nb  # saved and loaded whole


# -- reproducible whatever the load ----------------------------------------------------------


def _select_under_load(free: float, monkeypatch, tiny_dataset, cache):
    monkeypatch.setattr(compute, "free_cores", lambda sample_s=0.2: free)
    return select_sensors(
        3, "forward",
        data={"source": tiny_dataset, "window": 32, "stride": 16},
        surrogate={"network": TINY_NET["transformer"], "train": TINY_TRAIN},
        compute={"cache_dir": str(cache), "progress": False, "device": "cpu"},
    )  # fmt: skip


def test_the_default_threads_give_the_same_answer_whatever_the_load(
    monkeypatch, tiny_dataset, tmp_path
):
    monkeypatch.delenv(compute.THREADS_ENV, raising=False)
    busy = _select_under_load(0.6, monkeypatch, tiny_dataset, tmp_path / "busy")
    idle = _select_under_load(2.0, monkeypatch, tiny_dataset, tmp_path / "idle")
    assert busy.sites == idle.sites and busy.score == idle.score
    assert busy.trace == idle.trace
    busy_t, idle_t = busy.config["surrogate_training"], idle.config["surrogate_training"]
    assert not busy_t["cached"] and not idle_t["cached"]  # each trained its own surrogate
    assert busy_t["key"] == idle_t["key"] and busy_t["key"] is not None
    assert busy_t["threads"] == idle_t["threads"] == compute.usable_cores()
    assert busy.config["resolved"]["host"]["threads_setting"] == "auto"


def test_free_threads_follow_the_load_and_join_the_cache_key(monkeypatch):
    monkeypatch.delenv(compute.THREADS_ENV, raising=False)
    monkeypatch.setattr(compute, "usable_cores", lambda: 4)
    keys = {}
    for free in (0.6, 3.7):
        monkeypatch.setattr(compute, "free_cores", lambda sample_s=0.2, f=free: f)
        assert compute.resolve_threads("auto") == 4  # auto never reads the load
        keys[free] = TrainConfig(threads="free", device="cpu").key_fields()["threads"]
    assert keys == {0.6: 1, 3.7: 4}
    with compute.command_threads("free") as n:  # one reading per command, kept inside it
        monkeypatch.setattr(compute, "free_cores", lambda sample_s=0.2: 0.6)
        with compute.command_threads("free") as inner:
            assert inner == n == 4


def test_the_search_repeats_on_other_surrogates(transformer_workbench):
    sel = select_sensors(3, "forward", workbench=transformer_workbench, surrogates=2)
    sens = sel.sensitivity
    assert sens["n"] == 2 and len(sens["surrogates"]) == 2
    first, second = sens["surrogates"]
    assert first["sites"] == list(sel.sites) and second["seed"] == first["seed"] + 1
    assert set(sens["chosen"]) == set(sel.pool)
    for site in sel.pool:
        expected = sum(site in r["sites"] for r in sens["surrogates"]) / 2
        assert sens["chosen"][site] == expected
    assert all(0 <= v <= 1 for v in sens["near_best"].values())
    assert set(sens["core"]) <= set(first["core"]) & set(second["core"])
    trained_here = not transformer_workbench.training.get("cached", False)
    assert sel.cost["trainings"] == trained_here + (not second["cached"])
