"""A final exchange stage any strategy can end with (``refine="swap"``).

The exchange algorithm of optimal experimental design (Fedorov 1972): from the strategy's
placement, score every feasible single swap (one chosen site out, one unchosen site in),
move to the best if it lowers the objective, and repeat until no swap improves.  Each pass
scores at most k·(N − k) placements, far fewer when the scorer has seen them; it stops where
the budget does, keeping the best placement scored so far, so it never breaks a budget or a
constraint the search kept.
"""

from __future__ import annotations

from collections.abc import Sequence

from placement.core.candidates import Candidate

from .base import BudgetExhausted, SearchContext, SearchResult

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
