"""The strategy contract, checked for every registered strategy (third-party ones too)."""

from __future__ import annotations

import pytest

from placement import registry
from placement.constraints import Constraints, Group
from placement.scorers import MaskedScorer
from strategies.base import Budget, BudgetExhausted, Strategy

STRATEGIES = registry.names("strategy")
K = 3
#: Small settings so the contract runs fast; unknown strategies use their defaults.
FAST = {
    "optuna": {"n_trials": 12},
    "shapley": {"n_samples": 3},
    "random": {"n_candidates": 10},
    "fixed": {"sites": ["pelvis", "head", "left_knee"]},
}


def make(name: str) -> Strategy:
    return registry.load("strategy", name)(**FAST.get(name, {}))


def fresh_scorer(wb) -> MaskedScorer:
    return MaskedScorer(wb.surrogate, wb.val)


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
    } <= set(STRATEGIES)


@pytest.mark.parametrize("name", STRATEGIES)
def test_describes_itself(name):
    cls = registry.load("strategy", name)
    assert issubclass(cls, Strategy) and cls.name == name
    assert cls.summary and cls.cost_hint


@pytest.mark.parametrize("name", STRATEGIES)
def test_returns_k_distinct_pool_sites_with_cost_and_trace(name, signal_workbench):
    scorer = fresh_scorer(signal_workbench)
    sel = make(name).select(scorer, K, seed=0)
    assert len(sel.sites) == K == len(set(sel.sites)) and set(sel.sites) <= set(sel.pool)
    assert sel.strategy == name and sel.seed == 0 and sel.k == K
    assert sel.score and sel.objective in sel.score
    for key in ("evaluations", "cache_hits", "trainings", "seconds"):
        assert key in sel.cost
    assert sel.cost["evaluations"] >= 1 and sel.cost["seconds"] > 0
    assert sel.trace and all(set(t["sites"]) <= set(sel.pool) for t in sel.trace)
    assert list(sel.sites) in [t["sites"] for t in sel.trace]
    assert sel.config["strategy"] == name and sel.config["k"] == K
    if sel.ranking is not None:  # every pool site, each once, best first
        assert sorted(sel.ranking) == sorted(sel.pool)
    if sel.importances is not None:
        assert set(sel.importances) <= set(sel.pool)


@pytest.mark.parametrize("name", STRATEGIES)
def test_same_seed_same_selection(name, signal_workbench):
    a = make(name).select(fresh_scorer(signal_workbench), K, seed=7)
    b = make(name).select(fresh_scorer(signal_workbench), K, seed=7)
    assert a.sites == b.sites and a.ranking == b.ranking
    assert [t["sites"] for t in a.trace] == [t["sites"] for t in b.trace]
    assert a.cost["evaluations"] == b.cost["evaluations"]


CONSTRAINTS = {
    "required": Constraints(required={"pelvis"}),
    "forbidden": Constraints(forbidden={"left_wrist", "right_knee"}),
    "group": Constraints(
        groups=[Group("legs", frozenset({"left_knee", "right_knee", "left_foot"}), min=2)]
    ),
    "group_max": Constraints(
        groups=[Group("arms", frozenset({"left_wrist", "right_wrist"}), max=0)]
    ),
    "cost": Constraints(site_cost={"left_wrist": 5.0, "right_knee": 5.0}, max_cost=7.0),
}


@pytest.mark.parametrize("kind", sorted(CONSTRAINTS))
@pytest.mark.parametrize("name", STRATEGIES)
def test_honours_or_refuses_each_constraint(name, kind, signal_workbench):
    c = CONSTRAINTS[kind]
    strategy = make(name)
    try:
        sel = strategy.select(fresh_scorer(signal_workbench), K, constraints=c, seed=0)
    except ValueError as exc:  # refusing is allowed, silently ignoring is not
        assert name == "fixed", f"{name} refused a satisfiable constraint: {exc}"
        assert "constraint" in str(exc)
        return
    from placement.candidates import Candidate

    cand = Candidate.from_sites(signal_workbench.scorer.pool, sel.sites)
    assert c.satisfied(cand), (name, kind, sel.sites, c.violations(cand))
    assert sel.config["constraints"] == c.to_dict()


@pytest.mark.parametrize("name", STRATEGIES)
def test_search_pool_is_respected(name, signal_workbench):
    pool = ["pelvis", "spine3", "head", "left_knee", "left_foot"]
    sel = make(name).select(fresh_scorer(signal_workbench), K, pool=pool, seed=0)
    assert set(sel.sites) <= set(pool) and sel.pool == tuple(pool)


@pytest.mark.parametrize("name", STRATEGIES)
def test_stays_within_its_budget(name, signal_workbench):
    budget = Budget(evaluations=6)
    try:
        sel = make(name).select(fresh_scorer(signal_workbench), K, budget=budget, seed=0)
    except (ValueError, BudgetExhausted) as exc:
        assert "budget" in str(exc).lower()  # e.g. exhaustive refuses a budget it cannot honour
        return
    assert sel.cost["evaluations"] <= 6
    assert sel.config["budget"] == {"evaluations": 6, "seconds": None}


@pytest.mark.parametrize("k", [0, 9, 2.5])
def test_k_out_of_range_is_refused(k, signal_workbench):
    with pytest.raises((ValueError, TypeError), match="k"):
        make("backward").select(fresh_scorer(signal_workbench), k)
