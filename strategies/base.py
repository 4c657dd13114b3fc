"""The strategy contract.

Every strategy receives a scorer, k, the candidate pool, constraints, a budget and a seed, and
returns a :class:`~placement.selection.Selection`.  Subclasses implement :meth:`Strategy.search`
against a :class:`SearchContext`, which evaluates candidates through the scorer, enforces the
budget, and records the trace, so no strategy can forget to count its cost.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any, ClassVar

import numpy as np
from tqdm.auto import tqdm

from placement.candidates import Candidate
from placement.constraints import Constraints
from placement.scorers import Scorer
from placement.selection import Selection
from placement.sites import SitePool


@dataclass(frozen=True)
class Budget:
    """Upper bounds on a search.  ``None`` means unbounded.

    Parameters
    ----------
    evaluations : int or None
        Scorer evaluations that compute (cache hits are free).
    seconds : float or None
        Wall-clock seconds.
    """

    evaluations: int | None = None
    seconds: float | None = None


class BudgetExhausted(RuntimeError):
    """Raised by :meth:`SearchContext.evaluate` when the next evaluation would overspend."""


@dataclass
class SearchResult:
    """What :meth:`Strategy.search` hands back."""

    candidate: Candidate
    importances: dict[str, float] | None = None
    ranking: list[str] | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    extra_cost: dict[str, float] = field(default_factory=dict)


class SearchContext:
    """A strategy's view of the problem: scorer, k, pool, constraints, budget, rng, trace."""

    def __init__(
        self,
        scorer: Scorer,
        k: int,
        pool: SitePool,
        constraints: Constraints,
        budget: Budget,
        seed: int,
        progress: bool = False,
    ):
        self.scorer = scorer
        self.k = k
        self.pool = pool
        self.constraints = constraints
        self.budget = budget
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self.trace: list[dict] = []
        self.start_cost = scorer.cost.copy()
        self.start_time = time.perf_counter()
        self.bar = tqdm(
            total=budget.evaluations, desc="search", unit="eval", disable=not progress, leave=False
        )

    # -- candidates -------------------------------------------------------------------------
    def candidate(self, sites: Iterable[str]) -> Candidate:
        """A candidate over the *scorer's* pool (the search pool may be a subset)."""
        return Candidate.from_sites(self.scorer.pool, list(sites))

    def feasible(self, candidate: Candidate) -> bool:
        return self.constraints.satisfied(candidate)

    # -- budget -----------------------------------------------------------------------------
    @property
    def evaluations_used(self) -> int:
        return self.scorer.cost.evaluations - self.start_cost.evaluations

    @property
    def seconds_used(self) -> float:
        return time.perf_counter() - self.start_time

    def remaining_evaluations(self) -> int | None:
        if self.budget.evaluations is None:
            return None
        return self.budget.evaluations - self.evaluations_used

    def can_evaluate(self, n: int = 1) -> bool:
        """Whether ``n`` more uncached evaluations fit, keeping one back for the final score."""
        left = self.remaining_evaluations()
        out_of_time = self.budget.seconds is not None and self.seconds_used >= self.budget.seconds
        return not out_of_time and (left is None or left - 1 >= n)

    # -- evaluation -------------------------------------------------------------------------
    def evaluate(self, candidates: Sequence[Candidate]) -> list[dict[str, float]]:
        """Score candidates (cached ones are free), record them in the trace.

        Raises
        ------
        BudgetExhausted
            When the uncached candidates would exceed the evaluation budget, or time is up.
        """
        candidates = list(candidates)
        new = {c.members for c in candidates if not self.scorer.cached(c)}
        if new and not self.can_evaluate(len(new)):
            raise BudgetExhausted(
                f"budget {self.budget} spent ({self.evaluations_used} evaluations, "
                f"{self.seconds_used:.1f} s)"
            )
        scores = self.scorer.score(candidates)
        self.bar.update(len(new))
        for c, s in zip(candidates, scores):
            self.trace.append({"sites": list(c.sites), "score": s})
        return scores

    def objective(self, candidates: Sequence[Candidate]) -> list[float]:
        """The scorer's objective for each candidate (lower is better)."""
        return [s[self.scorer.objective] for s in self.evaluate(candidates)]

    def evaluate_final(self, candidate: Candidate) -> dict[str, float]:
        """Score the returned placement (the evaluation the budget keeps back for it)."""
        score = self.scorer.score_one(candidate)
        if not any(t["sites"] == list(candidate.sites) for t in self.trace):
            self.trace.append({"sites": list(candidate.sites), "score": score})
        return score


class Strategy(ABC):
    """Base class of every placement search.

    Class attributes
    ----------------
    name : str
        Registry name.
    summary : str
        One line for ``imuopt strategies``.
    cost_hint : str
        What a run costs, in scorer evaluations or forward passes.
    """

    name: ClassVar[str] = ""
    summary: ClassVar[str] = ""
    cost_hint: ClassVar[str] = ""

    def get_params(self) -> dict[str, Any]:
        """Constructor parameters (sklearn style), recorded in the Selection's config."""
        return {k: v for k, v in vars(self).items() if not k.startswith("_")}

    def select(
        self,
        scorer: Scorer,
        k: int,
        *,
        pool: SitePool | Sequence[str] | None = None,
        constraints: Constraints | None = None,
        budget: Budget | None = None,
        seed: int = 0,
        progress: bool = False,
    ) -> Selection:
        """Choose ``k`` sites from ``pool``.

        Parameters
        ----------
        scorer : Scorer
        k : int
            Number of sensors, 1 <= k <= len(pool).
        pool : SitePool or sequence of str, optional
            Sites to choose from; the scorer's whole pool by default.
        constraints : Constraints, optional
        budget : Budget, optional
            One evaluation is kept back for scoring the returned placement.
        seed : int
        progress : bool
            Show a tqdm bar of scorer evaluations.

        Returns
        -------
        Selection
        """
        if pool is None:
            pool = scorer.pool
        elif not isinstance(pool, SitePool):
            pool = scorer.pool.subset(scorer.pool.resolve(pool))
        for name in pool.names:
            scorer.pool.index(name)
        constraints = constraints or Constraints()
        budget = budget or Budget()
        check_k(k, len(pool))
        constraints.check_feasible(pool, k)
        # sites outside the search pool are never chosen: they are forbidden for the search
        outside = set(scorer.pool.names) - set(pool.names)
        inner = Constraints(
            constraints.required,
            constraints.forbidden | outside,
            constraints.groups,
            constraints.site_cost,
            constraints.max_cost,
        )
        ctx = SearchContext(scorer, k, pool, inner, budget, seed, progress)
        try:
            result = self.search(ctx)
        finally:
            ctx.bar.close()
        cand = result.candidate
        if len(cand) != k or not inner.satisfied(cand):
            raise RuntimeError(
                f"strategy {self.name!r} returned an invalid placement {list(cand.sites)}: "
                f"{'; '.join(inner.violations(cand)) or f'{len(cand)} sites, k={k}'}"
            )
        score = ctx.evaluate_final(cand)
        cost = scorer.cost.since(ctx.start_cost)
        cost["seconds"] = round(ctx.seconds_used, 4)
        cost.update(result.extra_cost)
        return Selection(
            sites=cand.sites,
            k=k,
            strategy=self.name,
            pool=pool.names,
            score=score,
            objective=scorer.objective,
            importances=result.importances,
            ranking=result.ranking,
            trace=ctx.trace,
            cost=cost,
            seed=seed,
            config={
                "strategy": self.name,
                "params": self.get_params(),
                "k": k,
                "pool": list(pool.names),
                "constraints": constraints.to_dict(),
                "budget": asdict(budget),
                "scorer": scorer.describe(),
                "seed": seed,
            },
            extra=result.extra,
        )

    @abstractmethod
    def search(self, ctx: SearchContext) -> SearchResult:
        """Find a k-site candidate that satisfies ``ctx.constraints``."""


def check_k(k: int, n_pool: int) -> None:
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)):
        raise TypeError(f"k must be an integer; got {k!r}")
    if not 1 <= k <= n_pool:
        raise ValueError(f"k={k} is out of range: choose 1 <= k <= {n_pool} (the pool size)")


def choose_from_ranking(ctx: SearchContext, ranking: Sequence[str]) -> Candidate:
    """The best k sites of ``ranking`` that, together, satisfy the constraints."""
    start = Candidate(ctx.scorer.pool, frozenset(ctx.constraints.required))
    cand = ctx.constraints.complete(start, ctx.k, list(ranking))
    if cand is None:
        raise ValueError(f"no feasible placement under {ctx.constraints.describe()}")
    return cand
