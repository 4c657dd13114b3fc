"""Strategies find known answers."""

from __future__ import annotations

import itertools

import pytest

from placement.core import registry
from placement.core.candidates import Candidate
from placement.scorers import MaskedScorer

SIGNAL = {"left_wrist", "right_knee"}
SEARCHES = {
    "ablation": {},
    "shapley": {"n_samples": 5},
    "backward": {},
    "forward": {},
    "exhaustive": {},
    "random": {"n_candidates": 28},  # every 2-subset of 8: the baseline, given all it needs
    "optuna": {"n_trials": 20, "warm_start": ()},  # 20 of the 28 placements
}


@pytest.mark.parametrize("name", sorted(SEARCHES))
def test_finds_the_sites_that_carry_the_signal(name, signal_workbench):
    scorer = MaskedScorer(signal_workbench.surrogate, signal_workbench.val)
    sel = registry.load("strategy", name)(**SEARCHES[name]).select(scorer, 2, seed=0)
    assert set(sel.sites) == SIGNAL, (name, sel.sites)


def _brute_force(scorer, k):
    cands = [
        Candidate(scorer.pool, frozenset(c)) for c in itertools.combinations(scorer.pool.names, k)
    ]
    values = [s[scorer.objective] for s in scorer.score(cands)]
    return cands[min(range(len(cands)), key=values.__getitem__)]


@pytest.mark.parametrize("k", [1, 2, 3])
def test_exhaustive_is_the_true_optimum_and_greedy_agrees_when_exact(k, nested_workbench):
    """12/8/4 joints hang on left_wrist/right_knee/head: the optimum is nested in k, so
    greedy forward and backward are exact and must agree with exhaustive search."""
    scorer = MaskedScorer(nested_workbench.surrogate, nested_workbench.val)
    best = _brute_force(scorer, k)
    assert best.members == set(["left_wrist", "right_knee", "head"][:k])
    for name in ("exhaustive", "backward", "forward"):
        sel = registry.load("strategy", name)().select(scorer, k)
        assert set(sel.sites) == best.members, (name, k, sel.sites)


def test_exhaustive_refuses_huge_pools(transformer_workbench):
    with pytest.raises(ValueError, match=r"C\(24, 6\) = 134,596"):
        registry.load("strategy", "exhaustive")().select(transformer_workbench.scorer, 6)


def test_backward_records_a_full_elimination_order(nested_workbench):
    sel = registry.load("strategy", "backward")().select(nested_workbench.scorer, 3)
    order = sel.extra["elimination_order"]
    assert len(order) == 8 - 3 and set(order).isdisjoint(sel.sites)
    assert sel.ranking[:3] == ["left_wrist", "right_knee", "head"]
    assert sel.ranking[3:] == order[::-1]
    # the ranking follows the importances of the survivors
    assert sel.importances["left_wrist"] > sel.importances["right_knee"] > sel.importances["head"]


def test_shapley_values_sum_to_the_total_effect(signal_workbench):
    """Shapley efficiency: values sum to loss(no sites) - loss(all sites)."""
    import torch

    wb = signal_workbench
    sel = registry.load("strategy", "shapley")(n_samples=4).select(wb.scorer, 2, seed=0)
    with torch.no_grad():
        full = wb.surrogate.loss_per_example(wb.val.flat, wb.val.y).mean()
        empty = wb.surrogate.loss_per_example(torch.zeros_like(wb.val.flat), wb.val.y).mean()
    assert sum(sel.importances.values()) == pytest.approx(float(empty - full), rel=1e-4)


def test_random_baseline_samples_distinct_candidates(signal_workbench):
    scorer = MaskedScorer(signal_workbench.surrogate, signal_workbench.val)
    sel = registry.load("strategy", "random")(n_candidates=15).select(scorer, 3, seed=1)
    sets = [frozenset(t["sites"]) for t in sel.trace]
    assert len(set(sets)) == 15 and sel.cost["evaluations"] == 15
