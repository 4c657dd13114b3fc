"""Scorers turn candidates into metrics on a validation split, cached and with cost counted."""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import torch

from .candidates import Candidate
from .datasets import Windows
from .metrics import METRICS, pose_errors, truth_kinematics
from .sites import SitePool


@runtime_checkable
class PoseModel(Protocol):
    """What a scorer needs from a trained surrogate.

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
        return {
            "evaluations": self.evaluations - before.evaluations,
            "cache_hits": self.cache_hits - before.cache_hits,
            "trainings": self.trainings - before.trainings,
            "seconds": round(self.seconds - before.seconds, 4),
        }

    def copy(self) -> Cost:
        return Cost(self.evaluations, self.cache_hits, self.trainings, self.seconds)


class Scorer(ABC):
    """The scorer contract.

    ``score(candidates)`` returns one dict of metrics (:data:`placement.metrics.METRICS`) per
    candidate; lower is better for every metric.  Results are cached by candidate, so asking
    twice costs nothing; :attr:`cost` counts the work actually done.
    """

    #: short name used in configs and reports
    name: str = "scorer"

    def __init__(self, pool: SitePool, objective: str = "loc_rot_err"):
        if objective not in METRICS:
            raise ValueError(f"unknown objective {objective!r}; metrics: {', '.join(METRICS)}")
        self.pool = pool
        self.objective = objective
        self.cost = Cost()
        self._cache: dict[frozenset[str], dict[str, float]] = {}

    def score(self, candidates: Iterable[Candidate]) -> list[dict[str, float]]:
        """Metrics for each candidate, in order."""
        candidates = list(candidates)
        todo: list[Candidate] = []
        for c in candidates:
            if c.pool != self.pool:
                raise ValueError("candidate comes from a different site pool than the scorer's")
            if len(c) == 0:
                raise ValueError("cannot score an empty placement")
            if c.members in self._cache:
                self.cost.cache_hits += 1
            elif all(c.members != t.members for t in todo):
                todo.append(c)
        if todo:
            start = time.perf_counter()
            for c, result in zip(todo, self._evaluate(todo)):
                self._cache[c.members] = result
            self.cost.evaluations += len(todo)
            self.cost.seconds += time.perf_counter() - start
        return [dict(self._cache[c.members]) for c in candidates]

    def score_one(self, candidate: Candidate) -> dict[str, float]:
        return self.score([candidate])[0]

    def objective_of(self, candidate: Candidate) -> float:
        return self.score_one(candidate)[self.objective]

    def cached(self, candidate: Candidate) -> bool:
        return candidate.members in self._cache

    @abstractmethod
    def _evaluate(self, candidates: Sequence[Candidate]) -> list[dict[str, float]]:
        """Compute metrics for uncached, distinct candidates."""

    def describe(self) -> dict:
        return {"name": self.name, "objective": self.objective}


class MaskedScorer(Scorer):
    """One trained surrogate; a candidate's absent sites are replaced by the zero baseline.

    Parameters
    ----------
    model : PoseModel
        A surrogate trained on the full pool (or with random subsets: ``any_subset``).
    windows : Windows
        Validation windows; ``windows.pool`` must equal ``pool``.
    objective : str
        Metric to minimise.
    batch_size : int
        Windows per forward pass.
    """

    name = "masked"

    def __init__(
        self,
        model: PoseModel,
        windows: Windows,
        objective: str = "loc_rot_err",
        batch_size: int = 256,
    ):
        super().__init__(windows.pool, objective)
        self.model = model
        self.windows = windows
        self.batch_size = batch_size
        self._truth = None  # ground-truth kinematics, computed on first use

    @property
    def surrogate_kind(self) -> str:
        """``"any-subset"`` when the surrogate was trained with random site masks, else
        ``"full-pool"`` (masking then puts it out of distribution)."""
        return "any-subset" if getattr(self.model, "any_subset", False) else "full-pool"

    def masked_inputs(self, candidate: Candidate, x: torch.Tensor | None = None) -> torch.Tensor:
        """(N, W, S*12) features with the candidate's absent sites zeroed."""
        x = self.windows.x if x is None else x
        keep = torch.as_tensor(candidate.mask, dtype=x.dtype)
        return (x * keep[:, None]).flatten(-2)

    @torch.no_grad()
    def predict(self, candidate: Candidate) -> torch.Tensor:
        x = self.masked_inputs(candidate)
        out = [
            self.model.predict(x[i : i + self.batch_size])
            for i in range(0, len(x), self.batch_size)
        ]
        return torch.cat(out)

    def _evaluate(self, candidates):
        if self._truth is None:
            self._truth = truth_kinematics(self.windows.y)
        return [
            pose_errors(self.predict(c), None, truth=self._truth, fps=self.windows.fps)
            for c in candidates
        ]

    def describe(self) -> dict:
        return {
            **super().describe(),
            "surrogate": self.surrogate_kind,
            "windows": len(self.windows),
        }
