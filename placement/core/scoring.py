"""The scorer contract: candidates in, metrics out, cached by candidate, cost counted.

Implementations live in :mod:`placement.scorers` (``masked``, ``retrain``); this module holds
only what every scorer and every strategy agree on, so the core stays free of model code.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections.abc import Collection, Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

from placement.core.candidates import Candidate
from placement.core.errors import InputError
from placement.core.metric_names import METRICS, check_objective
from placement.core.sites import SitePool

if TYPE_CHECKING:  # pragma: no cover
    import torch


@runtime_checkable
class PoseModel(Protocol):
    """What a model scorer needs from a trained surrogate.

    Absent sites are given as zeros in their 12 features (the masking convention).
    """

    any_subset: bool

    def predict(self, x: torch.Tensor) -> torch.Tensor:
        """(B, T, S*12) features -> (B, T, 24, 3, 3) local rotations."""

    def loss_per_example(self, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        """(B, T, S*12), (B, T, 24, 3, 3) -> (B,) training criterion per example."""


@dataclass
class Cost:
    """What a scorer has spent."""

    evaluations: int = 0
    cache_hits: int = 0
    trainings: int = 0
    seconds: float = 0.0

    def as_dict(self) -> dict[str, float]:
        return {
            "evaluations": self.evaluations,
            "cache_hits": self.cache_hits,
            "trainings": self.trainings,
            "seconds": round(self.seconds, 4),
        }

    def since(self, before: Cost) -> dict[str, float]:
        now, then = self.as_dict(), before.as_dict()
        return {k: round(now[k] - then[k], 4) if k == "seconds" else now[k] - then[k] for k in now}

    def copy(self) -> Cost:
        return Cost(self.evaluations, self.cache_hits, self.trainings, self.seconds)


class Scorer(ABC):
    """The scorer contract.

    ``score(candidates)`` returns one dict of metrics (:data:`~placement.core.metric_names.METRICS`)
    per candidate; lower is better for every metric.  Results are cached by candidate, so
    asking twice costs nothing; :attr:`cost` counts the work actually done.

    Parameters
    ----------
    pool : SitePool
        The sites candidates are drawn from.
    objective : str
        The metric searches minimise.
    required_sites : iterable of str
        Sites every candidate must hold, because the scorer's data cannot represent a
        placement without them (root-relative features need the pelvis sensor).  Strategies
        add them to the required sites of every search.
    """

    #: short name used in configs and reports
    name: str = "scorer"
    #: robust objective kinds it computes, or ``"all"`` (every registered one,
    #: :func:`~placement.core.metric_names.robust_kinds`)
    robust: frozenset[str] | str = frozenset()
    #: whether :meth:`_evaluate_some` computes a subset of the metrics for less than all
    partial_metrics: bool = False

    def __init__(
        self,
        pool: SitePool,
        objective: str = "loc_rot_err",
        *,
        required_sites: Iterable[str] = (),
    ):
        check_objective(objective, self.robust)
        self.pool = pool
        self.objective = objective
        self.required_sites = frozenset(required_sites)
        unknown = sorted(self.required_sites - set(pool.names))
        if unknown:
            raise InputError(f"required sites {unknown} are not in the scorer's pool")
        self.cost = Cost()
        #: placements :meth:`window_errors` had to score again (their means were known)
        self.window_rescores = 0
        self._cache: dict[frozenset[str], dict[str, float]] = {}
        self._complete: set[frozenset[str]] = set()  # cached with every metric

    def score(
        self, candidates: Iterable[Candidate], *, metrics: Collection[str] | None = None
    ) -> list[dict[str, float]]:
        """Metrics for each candidate, in order.

        Parameters
        ----------
        candidates : iterable of Candidate
        metrics : collection of str, optional
            The metrics needed (default: every one).  Searches ask for their objective alone;
            a scorer that can compute a subset cheaply (:attr:`partial_metrics`) then computes
            only that, and a later request completes the cached dict without counting a new
            evaluation.  Each returned dict holds at least the metrics asked for.
        """
        candidates = list(candidates)
        wanted = set(METRICS) if metrics is None else set(metrics)
        todo: list[Candidate] = []
        for c in candidates:
            if c.pool != self.pool:
                raise InputError("candidate comes from a different site pool than the scorer's")
            if len(c) == 0:
                raise InputError("cannot score an empty placement")
            missing = sorted(self.required_sites - set(c.sites))
            if missing:
                raise InputError(
                    f"this scorer needs {missing} in every placement ({list(c.sites)} lacks "
                    f"them): its data cannot represent a placement without them (root-relative "
                    f"features are relative to the pelvis sensor); add them, or score on "
                    f"normalization='global' windows"
                )
            have = self._cache.get(c.members)
            if have is not None and (
                c.members in self._complete or (metrics is not None and wanted <= have.keys())
            ):
                self.cost.cache_hits += 1
            elif all(c.members != t.members for t in todo):
                todo.append(c)
        if todo:
            start = time.perf_counter()
            subset = None if metrics is None or not self.partial_metrics else tuple(wanted)
            results = self._evaluate(todo) if subset is None else self._evaluate_some(todo, subset)
            for c, result in zip(todo, results):
                self.cost.evaluations += c.members not in self._cache
                self._cache[c.members] = {**self._cache.get(c.members, {}), **result}
                if subset is None:
                    self._complete.add(c.members)
            self.cost.seconds += time.perf_counter() - start
        return [dict(self._cache[c.members]) for c in candidates]

    def score_one(self, candidate: Candidate) -> dict[str, float]:
        return self.score([candidate])[0]

    def objective_of(self, candidate: Candidate) -> float:
        return self.score_one(candidate)[self.objective]

    def cached(self, candidate: Candidate) -> bool:
        return candidate.members in self._cache

    def clear_cache(self) -> None:
        """Forget every score (benchmarks use it so each run pays for its evaluations)."""
        self._cache.clear()
        self._complete.clear()

    @abstractmethod
    def _evaluate(self, candidates: Sequence[Candidate]) -> list[dict[str, float]]:
        """Compute every metric for uncached, distinct candidates."""

    def _evaluate_some(
        self, candidates: Sequence[Candidate], metrics: tuple[str, ...]
    ) -> list[dict[str, float]]:
        """Compute at least ``metrics`` (metric names or the objective) for distinct
        candidates; called instead of :meth:`_evaluate` when :attr:`partial_metrics`."""
        return self._evaluate(candidates)

    def window_errors(self, candidates: Sequence[Candidate]) -> list[Any] | None:
        """The objective per validation window, ``(N,)`` arrays whose mean is the objective,
        one per candidate; ``None`` when this scorer has no per-window errors (the near-best
        analysis, :mod:`placement.evaluation.near_best`, then says so).  Windows are labelled by
        :attr:`window_sequences`."""
        return None

    @property
    def window_sequences(self) -> Any:
        """The sequence (subject/activity) of each window :meth:`window_errors` covers,
        shape (N,), or ``None``."""
        return None

    def describe(self) -> dict[str, Any]:
        out: dict[str, Any] = {"name": self.name, "objective": self.objective}
        if self.required_sites:
            out["required_sites"] = sorted(self.required_sites)
        return out


class ModelScorer(Scorer):
    """A scorer that evaluates one trained model on fixed windows.

    Strategies that look inside the model (Captum attribution) declare that they need one
    (``Strategy.requires``).  Subclasses set :attr:`model` (a :class:`PoseModel`) and
    :attr:`windows` (``placement.data.Windows`` over :attr:`pool`).
    """

    model: PoseModel
    windows: Any
