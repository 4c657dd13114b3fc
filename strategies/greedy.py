"""Greedy backward elimination and forward selection over scorer evaluations."""

from __future__ import annotations

import math
from dataclasses import dataclass

from placement.core.candidates import Candidate
from placement.core.errors import InputError

from .base import BudgetExhausted, SearchContext, SearchResult, Strategy
from .helpers.screening import check_screen_params, screened_objective


class _Screened(Strategy):
    """What both greedy strategies share: the ``screen`` and ``screen_keep`` parameters."""

    screen: int | str | None
    screen_keep: int

    def check_params(self) -> None:
        check_screen_params(self.screen, self.screen_keep)

    def step_objective(self, ctx: SearchContext):
        """``(Screen or None, objective)`` of each step (:mod:`strategies.helpers.screening`)."""
        return screened_objective(ctx, self.screen, self.screen_keep)


@dataclass(eq=False, repr=False)
class BackwardStrategy(_Screened):
    """Greedy backward elimination: from every allowed site down to k.

    At each step every removable site is tried and the one whose removal hurts the objective
    least goes.  The elimination order is a full ranking: the k survivors are ranked by how
    much removing each from the final set would hurt (k more evaluations), then the eliminated
    sites, last removed first.  Importance is the objective increase the site's removal caused
    (or would cause, for survivors).

    If the budget runs out, the remaining surplus is removed by the last step's scores without
    evaluating, and ``extra["budget_exhausted"]`` is set.

    Parameters
    ----------
    rank_survivors : bool
        Rank the k survivors by the cost of removing each (k more evaluations).
    screen : int, "auto" or None
        Screen each step on a seeded subset of this many validation windows and score only the
        ``screen_keep`` best on all of them (:mod:`strategies.helpers.screening`; needs the masked
        scorer; ``"auto"``: a quarter of the windows where there are 256 or more).
        ``extra["screening"]`` reports the subset's standard error.
    screen_keep : int
    """

    name = "backward"
    summary = "greedy backward elimination from the whole pool; records the elimination order"
    cost_hint = "about (N^2 - k^2)/2 + k scorer evaluations for a pool of N"

    rank_survivors: bool = True
    screen: int | None = None
    screen_keep: int = 3

    def search(self, ctx: SearchContext) -> SearchResult:
        c = ctx.constraints
        screen, step_objective = self.step_objective(ctx)
        current = ctx.candidate(c.allowed(ctx.scorer.pool))
        importances: dict[str, float] = {}
        eliminated: list[str] = []
        exhausted = False
        last: dict[str, float] = {}
        while len(current) > ctx.k:
            options = [
                s
                for s in current.sites
                if s not in c.required
                and c.completable(
                    Candidate(current.pool, c.required), ctx.k, allowed=current.members - {s}
                )
            ]
            if not options:
                raise InputError(
                    f"backward elimination cannot reach a feasible placement under {c.describe()}"
                )
            try:
                base = ctx.objective([current])[0]
                scores = step_objective([current.remove(s) for s in options])
            except BudgetExhausted:
                exhausted = True
                break
            last = {s: v - base for s, v in zip(options, scores)}
            drop = min(options, key=last.get)
            importances[drop] = last[drop]
            eliminated.append(drop)
            current = current.remove(drop)
        if exhausted:
            # finish without evaluating: least harmful first by the last scores we have
            order = sorted(current.sites, key=lambda s: last.get(s, 0.0), reverse=True)
            done = c.complete(
                Candidate(current.pool, c.required), ctx.k, order, allowed=current.members
            )
            if done is None:
                raise InputError(
                    f"the budget ran out before backward elimination finished, and no feasible "
                    f"placement under {c.describe()} could be completed from the last scores; "
                    f"raise the budget"
                )
            eliminated += [s for s in order[::-1] if s not in done.members]
            current = done
        survivors = list(current.sites)
        # a site the scorer cannot do without (root-relative features' pelvis) has no
        # removal to score: it ranks first
        fixed = [s for s in survivors if s in ctx.scorer.required_sites]
        rankable = [s for s in survivors if s not in ctx.scorer.required_sites]
        if self.rank_survivors and len(rankable) > 1 and not exhausted:
            try:
                base = ctx.objective([current])[0]
                scores = ctx.objective([current.remove(s) for s in rankable])
                importances.update({s: v - base for s, v in zip(rankable, scores)})
                survivors = fixed + sorted(rankable, key=importances.get, reverse=True)
            except BudgetExhausted:
                exhausted = True
        ranking = survivors + eliminated[::-1]
        extra = {"elimination_order": eliminated, "budget_exhausted": exhausted}
        if screen:
            extra["screening"] = screen.report()
        return SearchResult(current, importances or None, ranking, extra=extra)


@dataclass(eq=False, repr=False)
class ForwardStrategy(_Screened):
    """Greedy forward selection: from the required sites (or none) up to k.

    At each step every feasible addition is tried and the best kept.  The order of addition is
    the ranking; importance is the objective decrease each addition brought (the first site's
    is measured against the worst single site).  If the budget runs out, the set is completed
    from the last step's scores without evaluating.

    Parameters
    ----------
    screen : int, "auto" or None
        As :class:`BackwardStrategy`'s: screen each step on a seeded subset of this many
        validation windows, score the ``screen_keep`` best on all of them (the last step at
        least :data:`~strategies.helpers.screening.FINAL_KEEP`).  ``"auto"`` (default): a quarter of
        the windows where the masked scorer holds 256 or more, else no screening; ``None``:
        every candidate on every window.
    screen_keep : int
    """

    name = "forward"
    summary = "greedy forward selection from the required sites up to k"
    importance_label = "importance (loss decrease when added)"
    cost_hint = "about k*N - k^2/2 scorer evaluations for a pool of N"

    screen: int | str | None = "auto"
    screen_keep: int = 3

    def search(self, ctx: SearchContext) -> SearchResult:
        c = ctx.constraints
        screen, step_objective = self.step_objective(ctx)
        pool = ctx.scorer.pool
        current = Candidate(pool, frozenset(c.required))
        order: list[str] = list(current.sites)
        importances: dict[str, float] = {}
        prev: float | None = ctx.objective([current])[0] if len(current) else None
        last: dict[str, float] = {}
        exhausted = False
        while len(current) < ctx.k:
            options = [
                s
                for s in c.allowed(pool)
                if s not in current.members and c.completable(current.add(s), ctx.k)
            ]
            if not options:
                raise InputError(
                    f"forward selection cannot extend {list(current.sites)} under {c.describe()}"
                )
            try:
                scores = step_objective([current.add(s) for s in options])
            except BudgetExhausted:
                exhausted = True
                break
            last = dict(zip(options, scores))
            best = min(options, key=last.get)
            reference = prev if prev is not None else max(v for v in scores if v < math.inf)
            importances[best] = reference - last[best]
            prev = last[best]
            order.append(best)
            current = current.add(best)
        if exhausted:
            pref = sorted(last, key=last.get) if last else list(c.allowed(pool))
            done = c.complete(current, ctx.k, pref)
            if done is None:
                raise InputError(
                    f"the budget ran out before forward selection finished, and no feasible "
                    f"placement under {c.describe()} could be completed; raise the budget"
                )
            order += [s for s in pref if s in done.members and s not in order]
            current = done
        # the sites never added follow, best of the last round first
        rest = sorted((s for s in last if s not in order), key=last.get)
        rest += [s for s in c.allowed(pool) if s not in order and s not in rest]
        extra = {"budget_exhausted": exhausted, "added_order": order}
        if screen:
            extra["screening"] = screen.report()
        return SearchResult(current, importances or None, order + rest, extra=extra)
