"""Random feasible k-subsets: the baseline every search must beat."""

from __future__ import annotations

from dataclasses import dataclass

from placement.core.candidates import Candidate
from placement.core.errors import InputError

from .base import BudgetExhausted, SearchContext, SearchResult, Strategy, check_positive_int

#: placements drawn and scored together
_BATCH = 64


@dataclass(eq=False, repr=False)
class RandomStrategy(Strategy):
    """Score distinct random feasible k-subsets; return the best.

    Parameters
    ----------
    n_candidates : int
        How many to score (fewer if the budget or the number of feasible subsets is smaller).
    """

    name = "random"
    summary = "distinct random feasible k-subsets under the same budget: the baseline"
    cost_hint = "n_candidates scorer evaluations"
    recovers = False  # a baseline: it promises nothing on a planted problem

    n_candidates: int = 50

    def check_params(self) -> None:
        check_positive_int(self.n_candidates, "n_candidates")

    def search(self, ctx: SearchContext) -> SearchResult:
        c = ctx.constraints
        allowed = list(c.allowed(ctx.scorer.pool))
        start = Candidate(ctx.scorer.pool, frozenset(c.required))
        seen: set[frozenset[str]] = set()
        best, best_value = None, float("inf")
        first = None
        misses = 0
        done = False
        while not done and len(seen) < self.n_candidates and misses < 50 * self.n_candidates:
            # draw a batch of new placements, then score them together (the masked scorer
            # stacks them in one pass); draws and answer are those of one-at-a-time scoring
            room = self.n_candidates - len(seen)
            left = ctx.remaining_evaluations()
            size = max(1, min(_BATCH, room, left if left is not None else room))
            batch: list[Candidate] = []
            drawn: set[frozenset[str]] = set()
            while len(batch) < size and misses < 50 * self.n_candidates:
                order = [allowed[i] for i in ctx.rng.permutation(len(allowed))]
                cand = c.complete(start, ctx.k, order)
                if cand is None:
                    raise InputError(f"no feasible placement under {c.describe()}")
                first = first or cand
                if cand.members in seen or cand.members in drawn:
                    misses += 1
                    continue
                drawn.add(cand.members)
                batch.append(cand)
            if not batch:
                break
            try:
                values = ctx.objective(batch)
            except BudgetExhausted:
                break
            for cand, value in zip(batch, values):
                seen.add(cand.members)
                if value < best_value:
                    best, best_value = cand, value
            done = not ctx.can_evaluate()
        if best is None:
            # the budget allowed no search evaluation: the first draw is the answer, and the
            # evaluation held back for the final score scores it
            best = first
        return SearchResult(best, extra={"n_candidates": len(seen)})
