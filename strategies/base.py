"""The strategy contract.

Every strategy receives a scorer, k, the candidate pool, constraints, a budget and a seed, and
returns a :class:`~placement.core.selection.Selection`.  Subclasses implement
:meth:`Strategy.search` against a :class:`SearchContext`, which evaluates candidates through
the scorer, enforces the budget, and records the trace, so no strategy can forget to count its cost.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any, ClassVar

import numpy as np
from sklearn.base import BaseEstimator
from tqdm.auto import tqdm

from placement import runtime
from placement.core.candidates import Candidate
from placement.core.constraints import Constraints
from placement.core.errors import IncompatibleError, InputError
from placement.core.scoring import Scorer
from placement.core.selection import Selection
from placement.core.sites import SitePool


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

    def __post_init__(self) -> None:
        e, t = self.evaluations, self.seconds
        if e is not None and (isinstance(e, bool) or not isinstance(e, (int, np.integer)) or e < 1):
            raise InputError(
                f"budget evaluations must be a positive integer (or None for no limit); got {e!r}"
            )
        if t is not None and (isinstance(t, bool) or not isinstance(t, (int, float)) or t <= 0):
            raise InputError(f"budget seconds must be a positive number (or None); got {t!r}")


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


@dataclass(eq=False)
class SearchContext:
    """A strategy's view of the problem: scorer, k, pool, constraints, budget, rng, trace.

    ``reserve`` evaluations are kept back for scoring the returned placement.  The rest is
    set when the search starts: the seeded ``rng``, the ``trace`` of scored candidates, the
    scorer's cost and the clock at the start, and whether the search shows bars (the
    setting in force, :mod:`placement.runtime`).
    """

    scorer: Scorer
    k: int
    pool: SitePool
    constraints: Constraints
    budget: Budget
    seed: int
    reserve: int = 1
    rng: np.random.Generator = field(init=False, repr=False)
    trace: list[dict] = field(init=False, repr=False, default_factory=list)
    start_cost: Any = field(init=False, repr=False)
    start_time: float = field(init=False, repr=False)
    progress: bool = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.rng = np.random.default_rng(self.seed)
        self.start_cost = self.scorer.cost.copy()
        self.start_time = time.perf_counter()
        self.progress = runtime.bars()
        self._bar: tqdm | None = None

    @property
    def bar(self) -> tqdm:
        """The bar over scorer evaluations, opened on first use (so a strategy that counts
        other work, such as forward passes, shows its own bar instead of a stalled one)."""
        if self._bar is None:
            total = self.budget.evaluations
            self._bar = tqdm(
                total=total, desc="search", unit="eval", disable=not self.progress, leave=False
            )
        return self._bar

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()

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
        """Whether ``n`` more uncached evaluations fit, keeping :attr:`reserve` back for the
        final score."""
        left = self.remaining_evaluations()
        out_of_time = self.budget.seconds is not None and self.seconds_used >= self.budget.seconds
        return not out_of_time and (left is None or left - self.reserve >= n)

    # -- evaluation -------------------------------------------------------------------------
    def evaluate(self, candidates: Sequence[Candidate]) -> list[dict[str, float]]:
        """Score candidates on the objective (cached ones are free), record them in the trace.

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
        # a search compares objectives: scorers that can skip the other metrics do
        # (evaluate_final scores the returned placement with every metric)
        scores = self.scorer.score(candidates, metrics=(self.scorer.objective,))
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
        for t in self.trace:
            if t["sites"] == list(candidate.sites):
                t["score"] = score  # every metric, where the search's pass had the objective
                break
        else:
            self.trace.append({"sites": list(candidate.sites), "score": score})
        return score


class Strategy(BaseEstimator, ABC):
    """Base class of every placement search.

    Parameters are scikit-learn style: every ``__init__`` argument is stored unchanged under
    its own name, so :meth:`get_params`, :meth:`set_params` and :func:`sklearn.base.clone`
    work; derived values are computed in :meth:`search`, and :meth:`check_params` validates.
    The shipped strategies declare their parameters as fields of a
    ``@dataclass(eq=False, repr=False)`` (the ``__init__`` it writes stores each unchanged;
    equality and the printed form stay scikit-learn's).

    Class attributes
    ----------------
    name : str
        Registry name.
    summary : str
        One line for ``imuopt strategies``.
    cost_hint : str
        What a run costs, in scorer evaluations or forward passes.
    importance_label : str
        What the strategy's ``importances`` measure, as the importance chart's axis says it.
    requires : type
        The scorer class the strategy needs (:class:`~placement.core.scoring.ModelScorer`
        for strategies that look inside the surrogate).
    returns_evaluated : bool
        Whether the returned placement is always one the search scored: then no evaluation
        is kept back for the final score, and a budget of exactly the search's size suffices.
    searches : bool
        ``False`` for a strategy that returns a given placement (``fixed``): it may refuse
        constraints its placement breaks, where a search must honour them.
    recovers : bool
        Whether the strategy, at its defaults, promises to find a planted optimum (the
        shipped recovery check holds it to that); ``False`` only for a baseline (``random``).
    """

    name: ClassVar[str] = ""
    summary: ClassVar[str] = ""
    cost_hint: ClassVar[str] = ""
    importance_label: ClassVar[str] = "importance (loss increase when removed)"
    requires: ClassVar[type] = Scorer
    returns_evaluated: ClassVar[bool] = False
    searches: ClassVar[bool] = True
    recovers: ClassVar[bool] = True

    def check_params(self) -> None:
        """Raise :class:`InputError` for a parameter of the wrong type or range (called
        before any work; strategies override it for their own parameters)."""

    def validate(self) -> None:
        """:meth:`check_params`: what callers run before any training."""
        self.check_params()

    @classmethod
    def from_params(cls, params: dict[str, Any] | None = None) -> Strategy:
        """Construct and validate, with a clear error for unknown parameter names."""
        params = dict(params or {})
        known = cls._get_param_names()
        unknown = sorted(set(params) - set(known))
        if unknown:
            raise InputError(
                f"unknown parameters {unknown} for strategy {cls.name!r}; it takes "
                f"{', '.join(known) or 'none'}"
            )
        strategy = cls(**params)
        strategy.validate()
        return strategy

    def recorded_params(self) -> dict[str, Any]:
        """:meth:`get_params` made JSON-friendly (callables by name), for results."""
        params = self.get_params(deep=False)
        return {k: _recordable(v) for k, v in params.items()}

    def select(
        self,
        scorer: Scorer,
        k: int,
        *,
        pool: SitePool | Sequence[str] | None = None,
        constraints: Constraints | None = None,
        budget: Budget | None = None,
        seed: int = 0,
        progress: bool | None = None,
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
            One evaluation is kept back for scoring the returned placement (none when the
            strategy ``returns_evaluated``).
        seed : int
            A non-negative integer.
        progress : bool, optional
            Show a tqdm bar of scorer evaluations (or of the strategy's own work); default:
            the setting in force (:mod:`placement.runtime`).

        Returns
        -------
        Selection
        """
        if not isinstance(scorer, self.requires):
            raise IncompatibleError(
                f"the {self.name} strategy needs a {self.requires.__name__} (got "
                f"{type(scorer).__name__}): use scorer='masked'"
            )
        self.validate()
        check_seed(seed)
        pool = search_pool(scorer.pool, pool)
        constraints = with_required_sites(constraints or Constraints(), scorer.required_sites)
        budget = budget or Budget()
        check_k(k, len(pool))
        inner = constraints_for_pool(constraints, scorer.pool, pool)
        inner.check_feasible(scorer.pool, k)
        reserve = 0 if self.returns_evaluated else 1
        with runtime.settings(progress=progress):
            ctx = SearchContext(scorer, k, pool, inner, budget, seed, reserve=reserve)
            try:
                result = self._checked_search(ctx)
            finally:
                ctx.close()
        return self._selection(ctx, result, constraints)

    def _checked_search(self, ctx: SearchContext) -> SearchResult:
        """The search's result, checked to be a valid placement."""
        result = self.search(ctx)
        cand = result.candidate
        if len(cand) != ctx.k or not ctx.constraints.satisfied(cand):
            raise RuntimeError(
                f"strategy {self.name!r} returned an invalid placement {list(cand.sites)}: "
                f"{'; '.join(ctx.constraints.violations(cand)) or f'{len(cand)} sites, k={ctx.k}'}"
            )
        return result

    def _selection(
        self, ctx: SearchContext, result: SearchResult, constraints: Constraints
    ) -> Selection:
        """The returned placement scored with every metric, with its cost, trace and the
        config that reruns it (``constraints``: the user's, with the scorer's required sites)."""
        cand, scorer = result.candidate, ctx.scorer
        score = ctx.evaluate_final(cand)
        cost = scorer.cost.since(ctx.start_cost)
        cost["seconds"] = round(ctx.seconds_used, 4)
        cost.update(result.extra_cost)
        return Selection(
            sites=cand.sites,
            k=ctx.k,
            strategy=self.name,
            pool=ctx.pool.names,
            score=score,
            objective=scorer.objective,
            importances=result.importances,
            ranking=result.ranking,
            trace=ctx.trace,
            cost=cost,
            seed=ctx.seed,
            config={
                "strategy": self.name,
                "params": self.recorded_params(),
                "progress": ctx.progress,
                "k": ctx.k,
                "pool": list(ctx.pool.names),
                "constraints": constraints.to_dict(),
                "budget": asdict(ctx.budget),
                "scorer": scorer.describe(),
                "seed": ctx.seed,
            },
            extra=result.extra,
        )

    @abstractmethod
    def search(self, ctx: SearchContext) -> SearchResult:
        """Find a k-site candidate that satisfies ``ctx.constraints``."""


def check_k(k: int, n_pool: int) -> None:
    """Refuse a ``k`` that is not an integer in ``1..n_pool``."""
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)):
        raise IncompatibleError(f"k must be an integer; got {k!r}")
    if not 1 <= k <= n_pool:
        raise InputError(f"k={k} is out of range: choose 1 <= k <= {n_pool} (the pool size)")


def check_positive_int(value: Any, name: str) -> None:
    """Refuse a strategy parameter that is not a positive integer, naming it."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise InputError(f"{name} must be a positive integer; got {value!r}")


def check_seed(seed: int) -> None:
    """Refuse a seed that is not a non-negative integer (numpy's generators need one)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"seed must be a non-negative integer; got {seed!r}")


def search_pool(full: SitePool, pool: SitePool | Sequence[str] | None) -> SitePool:
    """The pool a search chooses from: all of ``full``, or the named subset of it (unknown
    and duplicate names raise)."""
    if pool is None:
        return full
    if isinstance(pool, SitePool):
        for name in pool.names:
            full.index(name)
        return pool
    if isinstance(pool, str):
        pool = [pool]
    return full.subset(full.resolve(list(pool)))


def with_required_sites(constraints: Constraints, sites: Iterable[str]) -> Constraints:
    """The user's constraints with the sites a scorer needs in every placement
    (:attr:`Scorer.required_sites`, e.g. the pelvis for root-relative features) required."""
    needed = frozenset(sites) - constraints.required
    if not needed:
        return constraints
    clash = sorted(needed & constraints.forbidden)
    if clash:
        raise InputError(
            f"sites {clash} are forbidden, but the scorer needs them in every placement "
            f"(Scorer.required_sites; root-relative features are relative to the pelvis "
            f"sensor): allow them, or score on normalization='global' windows"
        )
    return replace(constraints, required=constraints.required | needed)


def constraints_for_pool(constraints: Constraints, full: SitePool, pool: SitePool) -> Constraints:
    """The constraints a search runs under: the user's, with the sites outside the search
    pool forbidden.  Names are checked against the whole pool first, so a required site left
    out of the search pool is reported as such rather than as an unknown site."""
    constraints.check_names(full)
    missing = sorted(constraints.required - set(pool.names))
    if missing:
        raise InputError(
            f"required sites {missing} are not in the search pool {list(pool.names)}; add them "
            f"to the pool (--pool) or drop them from the required sites"
        )
    outside = set(full.names) - set(pool.names)
    return Constraints(
        constraints.required,
        constraints.forbidden | outside,
        constraints.groups,
        constraints.site_cost,
        constraints.max_cost,
    )


def _recordable(value: Any) -> Any:
    if callable(value):
        return getattr(value, "__name__", type(value).__name__)
    if isinstance(value, (list, tuple)):
        return [_recordable(v) for v in value]
    return value


def choose_from_ranking(ctx: SearchContext, ranking: Sequence[str]) -> Candidate:
    """The best k sites of ``ranking`` that, together, satisfy the constraints."""
    start = Candidate(ctx.scorer.pool, frozenset(ctx.constraints.required))
    cand = ctx.constraints.complete(start, ctx.k, list(ranking))
    if cand is None:
        raise InputError(f"no feasible placement under {ctx.constraints.describe()}")
    return cand
