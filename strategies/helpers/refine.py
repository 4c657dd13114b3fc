"""A final exchange stage any strategy can end with: :class:`Refined` wraps a strategy,
``refine = "swap"`` in a run file's ``[strategy]`` asks for it.

The exchange algorithm of optimal experimental design (Fedorov 1972): from the strategy's
placement, score every feasible single swap (one chosen site out, one unchosen site in),
move to the best if it lowers the objective, and repeat until no swap improves.  Each pass
scores at most k·(N − k) placements, far fewer when the scorer has seen them; it stops where
the budget does, keeping the best placement scored so far, so it never breaks a budget or a
constraint the search kept.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from placement.core.candidates import Candidate
from placement.core.errors import InputError
from strategies.base import BudgetExhausted, SearchContext, SearchResult, Strategy

#: the refinements :class:`Refined` (a run's ``strategy.refine``) may name
REFINEMENTS = ("swap",)


def check_refine(refine: object) -> None:
    """Refuse a ``refine`` that is not ``None`` or a known refinement."""
    if refine is not None and refine not in REFINEMENTS:
        raise InputError(
            f"refine must be None or one of {', '.join(map(repr, REFINEMENTS))}; got {refine!r}"
        )


class Refined(Strategy):
    """``strategy``'s search, then a refinement of its placement.

    The wrapped strategy keeps its identity: its name, requirements and parameters are the
    selection's, with ``refine`` added to the recorded parameters (so a refined run reruns
    from its record), and ``extra["refine"]`` reports the stage.

    Parameters
    ----------
    strategy : Strategy
    refine : "swap"
        Best single swaps (one chosen site out, one other in) until none improves, within
        the budget and the constraints.
    """

    def __init__(self, strategy: Strategy, refine: str = "swap"):
        self.strategy = strategy
        self.refine = refine

    # what the wrapped strategy is, it stays
    name = property(lambda self: self.strategy.name)  # type: ignore[assignment]
    summary = property(lambda self: self.strategy.summary)  # type: ignore[assignment]
    cost_hint = property(lambda self: self.strategy.cost_hint)  # type: ignore[assignment]
    requires = property(lambda self: self.strategy.requires)  # type: ignore[assignment]
    searches = property(lambda self: self.strategy.searches)  # type: ignore[assignment]
    recovers = property(lambda self: self.strategy.recovers)  # type: ignore[assignment]
    returns_evaluated = property(lambda self: self.strategy.returns_evaluated)  # type: ignore[assignment]

    def check_params(self) -> None:
        if not isinstance(self.strategy, Strategy):
            raise InputError(f"Refined wraps a Strategy; got {type(self.strategy).__name__}")
        check_refine(self.refine)
        if self.refine is None:
            raise InputError("Refined needs a refinement: refine='swap'")
        self.strategy.validate()

    def recorded_params(self) -> dict[str, Any]:
        return {**self.strategy.recorded_params(), "refine": self.refine}

    def search(self, ctx: SearchContext) -> SearchResult:
        return swap_refine(ctx, self.strategy.search(ctx))


def build_strategy(cls: type[Strategy], params: Mapping[str, Any] | None = None) -> Strategy:
    """``cls.from_params(params)``, wrapped in :class:`Refined` when ``params`` names a
    ``refine`` (``None``: not refined)."""
    params = dict(params or {})
    refine = params.pop("refine", None)
    check_refine(refine)
    strategy = cls.from_params(params)
    return Refined(strategy, refine) if refine is not None else strategy


#: candidates scored in one call (the masked scorer stacks them in one pass)
_CHUNK = 64


def _neighbours(ctx: SearchContext, current: Candidate, order: Sequence[str]) -> list[Candidate]:
    """Every feasible single swap of ``current``: weakest-ranked member out and best-ranked
    outsider in first, so a budget that ends mid-pass has tried the likeliest swaps."""
    rank = {s: i for i, s in enumerate(order)}
    members = sorted(current.sites, key=rank.get, reverse=True)
    return list(ctx.constraints.swaps(current, members, order))


def _score_within_budget(ctx: SearchContext, cands: list[Candidate]) -> tuple[list[float], bool]:
    """Objectives of the longest prefix of ``cands`` the budget allows, and whether it ran
    out before the end."""
    values: list[float] = []
    for i in range(0, len(cands), _CHUNK):
        chunk = cands[i : i + _CHUNK]
        try:
            values += ctx.objective(chunk)
        except BudgetExhausted:
            for cand in chunk:  # one at a time up to the last evaluation the budget allows
                try:
                    values += ctx.objective([cand])
                except BudgetExhausted:
                    return values, True
    return values, False


def swap_refine(ctx: SearchContext, result: SearchResult) -> SearchResult:
    """``result`` improved by best-improvement single swaps until none improves or the
    budget ends; ``extra["refine"]`` records the start, each swap and the cost."""
    c = ctx.constraints
    allowed = list(c.allowed(ctx.scorer.pool))
    ranked = [s for s in (result.ranking or []) if s in allowed]
    order = ranked + [s for s in allowed if s not in ranked]
    current, used = result.candidate, ctx.evaluations_used
    report: dict = {"method": "swap", "start": list(current.sites), "swaps": []}
    try:
        value = ctx.objective([current])[0]
    except BudgetExhausted:
        return _with_report(result, current, {**report, "budget_exhausted": True, "evaluations": 0})
    report["start_score"] = value
    exhausted = False
    while not exhausted:
        swaps = _neighbours(ctx, current, order)
        values, exhausted = _score_within_budget(ctx, swaps)
        if not values:
            break
        i = min(range(len(values)), key=values.__getitem__)
        if not values[i] < value:
            break
        (out,) = current.members - swaps[i].members
        (inn,) = swaps[i].members - current.members
        report["swaps"].append({"out": out, "in": inn, "score": values[i]})
        current, value = swaps[i], values[i]
    report.update(score=value, budget_exhausted=exhausted,
                  evaluations=ctx.evaluations_used - used)  # fmt: skip
    return _with_report(result, current, report)


def _with_report(result: SearchResult, cand: Candidate, report: dict) -> SearchResult:
    """The search's result with the refined placement; its ranking (if any) puts the refined
    sites first, each group in the search's order."""
    ranking = result.ranking
    if ranking is not None:
        ranking = [s for s in ranking if s in cand.members] + [
            s for s in ranking if s not in cand.members
        ]
    return SearchResult(
        cand, result.importances, ranking, {**result.extra, "refine": report}, result.extra_cost
    )
