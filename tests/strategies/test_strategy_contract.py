"""The strategy contract, checked for every registered strategy (third-party ones too) with
the shipped checks of :mod:`placement.testing`: once on the exact oracle scorer, once on a
trained surrogate."""

from __future__ import annotations

import pytest

from placement.core import registry
from placement.scorers import MaskedScorer
from placement.testing import check_strategy, parametrize_with_checks

#: Small settings so the contract runs fast; unknown strategies use their defaults.
FAST = {
    "optuna": {"n_trials": 12},
    "shapley": {"n_samples": 3},
    "random": {"n_candidates": 10},
    "fixed": {"sites": ["pelvis", "head", "left_knee"]},
}


def test_every_builtin_is_registered():
    assert {
        "ablation",
        "backward",
        "forward",
        "shapley",
        "optuna",
        "exhaustive",
        "random",
        "fixed",
    } <= set(registry.names("strategy"))


@parametrize_with_checks("strategy")
def test_contract_on_the_oracle_scorer(name, check):
    check(name, FAST.get(name))


@parametrize_with_checks("strategy")
def test_contract_on_a_trained_surrogate(name, check, signal_workbench):
    wb = signal_workbench
    check(name, FAST.get(name), lambda: MaskedScorer(wb.surrogate, wb.val))


def test_check_strategy_catches_a_broken_strategy():
    """The shipped check must fail a strategy that ignores its constraints."""
    from strategies.base import SearchContext, SearchResult, Strategy

    class Careless(Strategy):
        name = "careless"
        summary = "takes the first k sites whatever the constraints"
        cost_hint = "1 evaluation"

        def search(self, ctx: SearchContext) -> SearchResult:
            return SearchResult(ctx.candidate(ctx.scorer.pool.names[: ctx.k]))

    with pytest.raises((AssertionError, RuntimeError)):
        check_strategy(Careless)


def test_exhaustive_finishes_on_a_budget_of_exactly_c_n_k(signal_workbench):
    from math import comb

    from strategies.base import Budget
    from strategies.exhaustive import ExhaustiveStrategy

    pool = ["pelvis", "head", "left_wrist", "right_knee", "left_foot"]
    scorer = MaskedScorer(signal_workbench.surrogate, signal_workbench.val)
    sel = ExhaustiveStrategy().select(
        scorer, 2, pool=pool, budget=Budget(evaluations=comb(5, 2)), seed=0
    )
    assert sel.cost["evaluations"] == comb(5, 2)
    assert set(sel.sites) == {"left_wrist", "right_knee"}
