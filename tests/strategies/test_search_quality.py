"""Search quality on the interacting planted problem: Optuna's default finds the six, and the
swap refinement improves any start within its budget."""

from __future__ import annotations

import pytest

from placement.core.candidates import Candidate
from placement.core.errors import InputError
from placement.testing import DISTRACTORS, INTERACTING_SIGNAL, interacting_scorer
from strategies.base import Budget
from strategies.fixed import FixedStrategy
from strategies.helpers.refine import Refined
from strategies.optuna_search import OptunaStrategy
from tests.helpers import interrupt_after

SIX = frozenset(INTERACTING_SIGNAL)


def test_the_planted_six_are_a_strict_optimum_with_look_alike_neighbours():
    scorer = interacting_scorer()
    six = Candidate.from_sites(scorer.pool, INTERACTING_SIGNAL)
    best = scorer.objective_of(six)
    assert best < 1e-3
    site = INTERACTING_SIGNAL[0]
    decoy = scorer.objective_of(six.remove(site).add(DISTRACTORS[site]))
    noise = scorer.objective_of(six.remove(site).add("pelvis"))
    assert best + 1 < decoy < noise  # a look-alike costs less than a useless site


@pytest.mark.slow
def test_optuna_default_finds_the_interacting_six_in_most_seeds():
    found = []
    for seed in range(5):
        sel = OptunaStrategy().select(interacting_scorer(), 6, seed=seed)
        found.append(frozenset(sel.sites) == SIX)
        assert sel.cost["evaluations"] <= 60
    assert sum(found) >= 4, found


def test_the_subset_sampler_is_single_objective():
    with pytest.raises(InputError, match="single-objective"):
        OptunaStrategy.from_params({"sampler": "subset", "multi_objective": "count"})
    # the Pareto mode keeps NSGA-II by default
    assert OptunaStrategy(multi_objective="count").sampler_name == "nsgaii"


def test_swap_refinement_climbs_from_a_habit_to_the_six():
    sel = Refined(FixedStrategy("dip6")).select(interacting_scorer(), 6)
    report = sel.extra["refine"]
    assert frozenset(sel.sites) == SIX
    scores = [report["start_score"], *(s["score"] for s in report["swaps"])]
    assert scores == sorted(scores, reverse=True) and len(set(scores)) == len(scores)
    assert report["score"] == scores[-1] and not report["budget_exhausted"]
    placement = set(report["start"])
    for swap in report["swaps"]:  # each step one site out, one in
        assert swap["out"] in placement and swap["in"] not in placement
        placement = placement - {swap["out"]} | {swap["in"]}
    assert placement == SIX


def test_swap_refinement_stops_at_the_budget_with_the_best_so_far():
    scorer = interacting_scorer()
    sel = Refined(FixedStrategy("dip6")).select(scorer, 6, budget=Budget(evaluations=30))
    report = sel.extra["refine"]
    assert report["budget_exhausted"] and sel.cost["evaluations"] <= 30
    objective = scorer.objective
    assert sel.score[objective] == pytest.approx(min(t["score"][objective] for t in sel.trace))
    assert sel.score[objective] < report["start_score"]


def test_unknown_refinement_is_refused_naming_the_choices():
    with pytest.raises(InputError, match="refine must be None or one of 'swap'"):
        Refined(FixedStrategy("dip6"), "anneal").select(interacting_scorer(), 6)


@pytest.mark.slow
def test_the_subset_sampler_resumes_from_the_study_alone(tmp_path):
    """Interrupted after 20 trials, a journal study resumed by a fresh process-like strategy
    (a new sampler, nothing carried over but the journal) still finds the six."""
    journal = f"journal:{tmp_path / 'study.log'}"
    first = interacting_scorer()
    with pytest.raises(KeyboardInterrupt):
        OptunaStrategy(storage=journal, study_name="s", callbacks=[interrupt_after(20)]).select(
            first, 6
        )
    assert first.cost.evaluations == 20
    second = interacting_scorer()
    sel = OptunaStrategy(storage=journal, study_name="s").select(second, 6)
    assert frozenset(sel.sites) == SIX and sel.extra["n_complete"] <= 60
    assert second.cost.evaluations <= 60 - 20 + 1  # nothing finished was run again


def test_the_refinements_old_import_path_still_works_with_a_warning():
    import strategies.refine as old

    with pytest.warns(DeprecationWarning, match="strategies.helpers.refine.Refined"):
        assert old.Refined is Refined
    with pytest.raises(AttributeError):
        old.no_such_name  # noqa: B018
