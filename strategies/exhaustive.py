"""Every feasible k-subset: the true optimum of the scorer, for small pools."""

from __future__ import annotations

from dataclasses import dataclass
from math import comb

from placement.core.constraints import feasible_subsets
from placement.core.errors import InputError

from .base import SearchContext, SearchResult, Strategy, check_positive_int


@dataclass(eq=False, repr=False)
class ExhaustiveStrategy(Strategy):
    """Score every feasible k-subset and return the best.

    Parameters
    ----------
    max_candidates : int
        Refuse (with an error naming the count) when the pool has more k-subsets than this.
    batch : int
        Candidates per scorer call.
        (It cannot improve an exhaustive answer; accepted so every strategy takes it.)
    """

    name = "exhaustive"
    summary = "every feasible k-subset: the scorer's true optimum, for small pools"
    cost_hint = "C(N, k) scorer evaluations (refused above max_candidates)"
    returns_evaluated = True  # the winner is always among the scored: no evaluation held back

    max_candidates: int = 5000
    batch: int = 64

    def check_params(self) -> None:
        check_positive_int(self.max_candidates, "max_candidates")
        check_positive_int(self.batch, "batch")

    def search(self, ctx: SearchContext) -> SearchResult:
        n = len(ctx.constraints.allowed(ctx.scorer.pool))
        total = comb(n, ctx.k)
        if total > self.max_candidates:
            raise InputError(
                f"exhaustive search over C({n}, {ctx.k}) = {total:,} placements exceeds "
                f"max_candidates={self.max_candidates:,}; shrink the pool, forbid sites, or use "
                f"a search strategy (backward, optuna)"
            )
        left = ctx.remaining_evaluations()
        if left is not None and total > left:
            raise InputError(
                f"exhaustive search needs up to {total} evaluations but the budget allows {left}; "
                f"raise the budget to {total} or shrink the pool"
            )
        best, best_value = None, float("inf")
        batch = []
        for cand in feasible_subsets(ctx.scorer.pool, ctx.k, ctx.constraints):
            batch.append(cand)
            if len(batch) == self.batch:
                best, best_value = self._take(ctx, batch, best, best_value)
                batch = []
        if batch:
            best, best_value = self._take(ctx, batch, best, best_value)
        if best is None:
            raise InputError(f"no k={ctx.k} placement satisfies {ctx.constraints.describe()}")
        return SearchResult(best, extra={"n_candidates": total})

    @staticmethod
    def _take(ctx, batch, best, best_value):
        for cand, value in zip(batch, ctx.objective(batch)):
            if value < best_value:
                best, best_value = cand, value
        return best, best_value
