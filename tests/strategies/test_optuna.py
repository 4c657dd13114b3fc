"""Optuna: warm start, duplicates, resumable and shared journal studies, Pareto mode."""

from __future__ import annotations

import multiprocessing
from pathlib import Path

import optuna
import pytest

from placement.scorers import MaskedScorer
from strategies.optuna_search import OptunaStrategy
from tests.helpers import SIGNAL_POOL, AdditiveScorer, interrupt_after, shared_study_worker

ROOT = Path(__file__).resolve().parents[2]


def test_additive_optimum_and_warm_start():
    scorer = AdditiveScorer()
    sel = OptunaStrategy(n_trials=15, warm_start=(["pelvis", "spine3"],)).select(scorer, 2)
    best_two = sorted(scorer.weights, key=scorer.weights.get)[-2:]
    assert set(sel.sites) == set(best_two)
    assert sel.trace[0]["sites"] == ["pelvis", "spine3"]  # the enqueued trial ran first
    assert sel.cost["evaluations"] == 15


def test_every_scored_trial_is_a_new_placement(signal_workbench):
    scorer = MaskedScorer(signal_workbench.surrogate, signal_workbench.val)
    sel = OptunaStrategy(n_trials=12).select(scorer, 3, seed=2)
    placements = [frozenset(t["sites"]) for t in sel.trace]
    assert len(placements) == len(set(placements)) == 12 == sel.cost["evaluations"]
    assert sel.extra["n_complete"] == 12 and sel.extra["n_trials"] >= 12


def test_interrupted_study_resumes_from_its_journal(tmp_path):
    journal = f"journal:{tmp_path / 'study.log'}"
    first = AdditiveScorer()
    with pytest.raises(KeyboardInterrupt):
        OptunaStrategy(
            n_trials=10, storage=journal, study_name="s", callbacks=[interrupt_after(4)]
        ).select(first, 2)
    assert first.cost.evaluations == 4
    before = optuna.load_study(study_name="s", storage=_storage(tmp_path)).trials
    done_before = [t for t in before if t.state == optuna.trial.TrialState.COMPLETE]

    second = AdditiveScorer()
    sel = OptunaStrategy(n_trials=10, storage=journal, study_name="s").select(second, 2)
    assert sel.extra["n_complete"] == 10
    assert second.cost.evaluations == 10 - 4  # nothing finished was run again
    after = optuna.load_study(study_name="s", storage=_storage(tmp_path)).trials
    for old, new in zip(done_before, after):
        assert old.params == new.params and old.values == new.values


def _storage(tmp_path):
    from strategies.optuna_search import make_storage

    return make_storage(f"journal:{tmp_path / 'study.log'}")


@pytest.mark.integration
def test_two_processes_share_one_journal_study(tmp_path):
    """Two worker processes share one journal study.  A barrier makes them evaluate their
    first trials in lock-step, so they interleave by construction, not by sleeping."""
    journal = f"journal:{tmp_path / 'study.log'}"
    ctx = multiprocessing.get_context("spawn")
    barrier = ctx.Barrier(2)
    procs = [ctx.Process(target=shared_study_worker, args=(journal, w, barrier)) for w in range(2)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(timeout=240)
    assert [p.exitcode for p in procs] == [0, 0]
    study = optuna.load_study(study_name="shared", storage=_storage(tmp_path))
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    workers = {t.user_attrs["worker"] for t in done}
    assert len(workers) == 2  # both processes contributed trials
    by_placement: dict[frozenset, list] = {}
    for t in done:
        by_placement.setdefault(frozenset(t.user_attrs["sites"]), []).append(t.user_attrs["worker"])
    # the shared target; when it is reached each worker finishes at most the trial it has in
    # flight.  How often the two race to the same placement depends on the interleaving, so
    # the total is not bounded here; what is: no worker repeats a placement it has seen.
    assert 20 <= len(by_placement) <= 20 + len(procs)
    assert all(len(w) == len(set(w)) for w in by_placement.values())


def test_rdb_storage_url(tmp_path):
    url = f"sqlite:///{tmp_path / 'study.db'}"
    sel = OptunaStrategy(n_trials=6, storage=url, study_name="db").select(AdditiveScorer(), 2)
    again = OptunaStrategy(n_trials=6, storage=url, study_name="db").select(AdditiveScorer(), 2)
    assert again.cost["evaluations"] <= 1  # the study was complete: only the final score
    assert again.sites == sel.sites


def test_pareto_front_of_error_against_sensor_count():
    weights = {s: float(i + 1) for i, s in enumerate(SIGNAL_POOL)}
    sel = OptunaStrategy(n_trials=40, multi_objective="count").select(AdditiveScorer(weights), 3)
    front = sel.extra["pareto_front"]
    assert len(sel.sites) == 3
    counts = [p["count"] for p in front]
    assert counts == sorted(counts) and set(counts) <= {1, 2, 3}
    errors = [p["error"] for p in front]
    assert errors == sorted(errors, reverse=True)  # more sensors, lower error, non-dominated
    costly = OptunaStrategy(n_trials=20, multi_objective="cost").select(AdditiveScorer(weights), 2)
    assert all("cost" in p for p in costly.extra["pareto_front"])


def test_unknown_sampler():
    with pytest.raises(ValueError, match="unknown sampler"):
        OptunaStrategy.from_params({"sampler": "annealing"})
