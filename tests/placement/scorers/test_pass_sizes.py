"""Candidates per metrics pass, chosen on the host: the tuner's plan and choice (driven with
given timings, never the clock), the cache that keeps it, and scores that do not depend on it."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from placement.core.candidates import Candidate
from placement.runtime import Runtime
from placement.scorers import MaskedScorer, pass_sizes
from placement.scorers.pass_sizes import PassSizeTuner, candidate_sizes
from tests.helpers import uncached

#: seconds per candidate by pass size: 2 is fastest
COST = {1: 3.0, 2: 1.0, 4: 2.0}


@pytest.fixture(autouse=True)
def fresh_tuners(monkeypatch):
    monkeypatch.setattr(pass_sizes, "_TUNERS", {})


def drive(tuner: PassSizeTuner, cost=COST) -> list[int]:
    """Run passes as the scorer does until the tuner chooses; the sizes it asked for."""
    asked = []
    while tuner.chosen_ is None:
        size = tuner.next_size()
        asked.append(size)
        tuner.record(size, size, cost[size] * size)
    return asked


def test_each_size_is_timed_in_turn_and_the_fastest_is_kept():
    tuner = PassSizeTuner({"w": 1}, [1, 2, 4], rounds=3)
    asked = drive(tuner)
    # an untimed warm-up, then three rounds, each in a rotated order
    assert asked == [1, 1, 2, 4, 2, 4, 1, 4, 1, 2]
    assert tuner.chosen_ == 2 and tuner.next_size() == 2
    assert {s: len(v) for s, v in tuner.seconds_.items()} == {1: 3, 2: 3, 4: 3}
    assert tuner.seconds_[4] == [2.0, 2.0, 2.0]  # per candidate


def test_a_tie_goes_to_the_smaller_pass():
    tuner = PassSizeTuner({"w": 1}, [1, 2, 4], rounds=1)
    drive(tuner, {1: 1.0, 2: 1.0, 4: 1.0})
    assert tuner.chosen_ == 1


def test_a_gain_inside_the_margin_keeps_one_by_one():
    tuner = PassSizeTuner({"w": 1}, [1, 2, 4], rounds=1)
    drive(tuner, {1: 1.0, 2: 1.0 - pass_sizes.MARGIN / 2, 4: 1.0})
    assert tuner.chosen_ == 1
    tuner = PassSizeTuner({"w": 1}, [1, 2, 4], rounds=1)
    drive(tuner, {1: 1.0, 2: 1.0 - 2 * pass_sizes.MARGIN, 4: 1.0})
    assert tuner.chosen_ == 2


def test_short_and_unplanned_passes_are_not_counted():
    tuner = PassSizeTuner({"w": 1}, [1, 2], rounds=1)
    tuner.record(1, 1, 9.0)  # the warm-up
    assert tuner.next_size() == 1
    tuner.record(2, 2, 9.0)  # not the planned size
    tuner.record(1, 0, 9.0)  # a short last pass
    assert tuner.seconds_ == {1: [], 2: []} and tuner.next_size() == 1
    tuner.record(1, 1, 5.0)
    assert tuner.seconds_[1] == [5.0] and tuner.next_size() == 2


def test_one_size_leaves_nothing_to_tune():
    assert candidate_sizes(5000, Runtime()) == [1]
    assert PassSizeTuner({"w": 1}, [1]).chosen_ == 1


def test_the_sizes_tried_keep_a_pass_within_its_bound():
    # a runtime made without resolve: this machine need not have the GPU it names
    cpu, gpu = Runtime(), Runtime(device=torch.device("cuda"))
    assert candidate_sizes(520, cpu) == [1, 2, 4]  # 8 x 520 > 4,096 windows
    assert candidate_sizes(260, cpu) == [1, 2, 4, 8]
    assert candidate_sizes(256, gpu) == [1, 2, 4, 8, 16, 32]  # 8,192 on an accelerator
    assert max(candidate_sizes(100, cpu)) * 100 <= pass_sizes.CPU_MAX_WINDOWS


def test_the_choice_is_kept_in_the_cache_for_the_next_run(tmp_path):
    path = tmp_path / pass_sizes.FILE
    drive(PassSizeTuner({"w": 1}, [1, 2, 4], path))
    entry = next(iter(json.loads(path.read_text()).values()))
    assert entry["candidates_per_pass"] == 2 and entry["workload"] == {"w": 1}
    assert entry["seconds_per_candidate"] == {"1": 3.0, "2": 1.0, "4": 2.0}
    assert PassSizeTuner({"w": 1}, [1, 2, 4], path).chosen_ == 2  # no passes needed
    assert PassSizeTuner({"w": 2}, [1, 2, 4], path).chosen_ is None  # another workload
    assert PassSizeTuner({"w": 1}, [1], path).chosen_ == 1
    assert PassSizeTuner({"w": 1}, [1, 4], path).chosen_ is None  # 2 no longer fits
    drive(PassSizeTuner({"w": 2}, [1, 2, 4], path), {1: 1.0, 2: 2.0, 4: 3.0})
    assert len(json.loads(path.read_text())) == 2  # both kept


def test_a_corrupt_cache_file_is_measured_again_and_replaced(tmp_path):
    path = tmp_path / pass_sizes.FILE
    path.write_text('{"trunc')
    tuner = PassSizeTuner({"w": 1}, [1, 2, 4], path)
    assert tuner.chosen_ is None
    drive(tuner)
    assert PassSizeTuner({"w": 1}, [1, 2, 4], path).chosen_ == 2


class _Passes(MaskedScorer):
    """Notes how many windows each forward stream holds (one per metrics pass)."""

    def _predict(self, x):
        self.passes.append(x.shape[0])
        return super()._predict(x)


def _candidates(pool, n: int) -> list[Candidate]:
    rng = np.random.default_rng(0)
    return [Candidate.from_sites(pool, rng.choice(pool.names, 5, replace=False)) for _ in range(n)]


def test_scores_do_not_depend_on_the_pass_size(workbench):
    """The tuning passes (1, 1, 2, 4, 8, 16, ... candidates) give exactly one by one's scores,
    with every metric and with the objective alone, for both architectures."""
    wb = workbench
    cands = _candidates(wb.scorer.pool, 40)
    one = MaskedScorer(wb.surrogate, wb.val, device="cpu", windows_per_pass=1)
    tuned = uncached(lambda: _Passes(wb.surrogate, wb.val, device="cpu"))
    tuned.passes = []
    n = len(wb.val)
    for metrics in (None, (wb.scorer.objective,)):
        expected = one.per_window(cands, metrics)
        got = tuned.per_window(cands, metrics)
        for a, b in zip(expected, got):
            assert a.keys() == b.keys()
            for k in a:
                np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    assert {p // n for p in tuned.passes} >= {1, 2, 4, 8, 16}  # stacked passes were run
    kinds = {tuned.pass_tuner(None).key, tuned.pass_tuner((wb.scorer.objective,)).key}
    assert len(kinds) == 2  # every metric and the objective alone are tuned apart


def test_the_scorer_runs_the_size_chosen_and_finds_it_in_the_cache(
    transformer_workbench, tmp_cache
):
    wb = transformer_workbench
    n = len(wb.val)
    scorer = _Passes(wb.surrogate, wb.val, device="cpu")
    tuner = scorer.pass_tuner()
    drive(tuner, {s: 1.0 / s if s <= 4 else 1.0 for s in tuner.sizes})  # 4 fastest
    assert tuner.chosen_ == 4
    scorer.passes = []
    scorer.score(_candidates(wb.scorer.pool, 10))
    assert [p // n for p in scorer.passes] == [4, 4, 2]
    pass_sizes._TUNERS.clear()  # as a new process would start
    again = MaskedScorer(wb.surrogate, wb.val, device="cpu")
    assert again.pass_tuner().chosen_ == 4
    fixed = _Passes(wb.surrogate, wb.val, device="cpu", windows_per_pass=3 * n)
    fixed.passes = []
    fixed.score(_candidates(wb.scorer.pool, 4))
    assert [p // n for p in fixed.passes] == [3, 1]  # a size given is a size kept
