"""Selection: what a strategy returns."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from placement.core.io import atomic_write_text, json_default
from placement.core.metric_names import SUMMARY_METRICS
from placement.core.sites import site_list


@dataclass
class Selection:
    """The outcome of a placement search.

    Attributes
    ----------
    sites : tuple of str
        The chosen sites (``support_`` in sklearn's terms), pool order.
    k : int
    strategy : str
    pool : tuple of str
        Sites the search chose from.
    score : dict of str to float
        Scorer metrics of the chosen placement (see :data:`placement.metrics.METRICS`).
    objective : str
        The metric the search minimised.
    importances : dict of str to float or None
        Per-site importance where the strategy has one (higher = more useful).
    ranking : list of str or None
        All pool sites, most useful first, where the strategy has an order.
    trace : list of dict
        Every candidate the strategy evaluated, in order: ``{"sites": [...], "score": {...}}``.
        A search scores on its objective, so a scorer that computes metrics separately
        (:attr:`~placement.core.scoring.Scorer.partial_metrics`) leaves the objective alone in
        the scores of placements other than the returned one, which has every metric.
    cost : dict
        ``evaluations`` (scorer calls that computed), ``cache_hits``, ``trainings``, ``seconds``.
    seed : int
    config : dict
        Everything needed to reproduce the run.
    references : dict of str to dict
        Scores of reference placements (e.g. ``dip6``, ``all24``) under the same scorer.
    extra : dict
        Strategy-specific results (e.g. a Pareto front).
    verification : dict or None
        With ``select_sensors(verify=N)``: the successive-halving rungs, each verified
        placement's retrained test metrics with intervals, and the paired comparisons of the
        winner with the runner-up and the references (see :mod:`placement.evaluation.verify`).
    near_best : dict or None
        The placements of ``k`` sites the search scored that are not shown worse than the
        chosen one (paired intervals on the validation sequences), and the sites that are
        ``core`` (in every near-best placement) and ``interchangeable`` (with their
        ``alternatives``); ``tie`` says whether any runner-up is near-best (see
        :mod:`placement.evaluation.near_best`).  ``select_sensors`` fills it in.
    sensitivity : dict or None
        With ``select_sensors(surrogates=N)``: each site's share of the chosen and of the
        near-best placements over N surrogates trained with different seeds (see
        :func:`placement.evaluation.near_best.surrogate_sensitivity`).
    nested : list of dict or None
        With ``select_sensors(nested=True)``: the upgrade path of 1..k sensors, each step
        adding one site, with each step's loss against the best placement of that size (see
        :func:`placement.evaluation.nested.nested_path`).
    """

    sites: tuple[str, ...]
    k: int
    strategy: str
    pool: tuple[str, ...]
    score: dict[str, float]
    objective: str
    importances: dict[str, float] | None = None
    ranking: list[str] | None = None
    trace: list[dict] = field(default_factory=list)
    cost: dict[str, float] = field(default_factory=dict)
    seed: int = 0
    config: dict[str, Any] = field(default_factory=dict)
    references: dict[str, dict] = field(default_factory=dict)
    extra: dict[str, Any] = field(default_factory=dict)
    verification: dict[str, Any] | None = None
    nested: list[dict[str, Any]] | None = None
    near_best: dict[str, Any] | None = None
    sensitivity: dict[str, Any] | None = None

    @property
    def support_(self) -> tuple[str, ...]:
        return self.sites

    @property
    def ranking_(self) -> list[str] | None:
        return self.ranking

    def get_support(self) -> list[bool]:
        """Boolean mask over :attr:`pool`, as sklearn's ``get_support()``."""
        return [s in self.sites for s in self.pool]

    def to_frame(self):
        """One row per pool site: ``selected``, ``importance``, ``rank`` (1 = best)."""
        import pandas as pd

        rank = {s: i + 1 for i, s in enumerate(self.ranking or [])}
        rows = [
            {
                "site": s,
                "selected": s in self.sites,
                "importance": (self.importances or {}).get(s, float("nan")),
                "rank": rank.get(s, pd.NA),
            }
            for s in self.pool
        ]
        frame = pd.DataFrame(rows).set_index("site")
        if self.ranking:
            frame = frame.sort_values("rank")
        return frame

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["sites"] = list(self.sites)
        d["pool"] = list(self.pool)
        return d

    def to_json(self, **kwargs) -> str:
        return json.dumps(self.to_dict(), indent=kwargs.pop("indent", 2), default=json_default)

    def save(self, path: str | Path) -> Path:
        """Write as JSON (atomically: a partial file never replaces a good one)."""
        return atomic_write_text(path, self.to_json())

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Selection:
        d = dict(d)
        d["sites"] = tuple(d["sites"])
        d["pool"] = tuple(d["pool"])
        return cls(**d)

    @classmethod
    def load(cls, path: str | Path) -> Selection:
        return cls.from_dict(json.loads(Path(path).read_text()))

    def summary(self, metrics: Sequence[str] = SUMMARY_METRICS) -> str:
        """A short table: chosen sites and their score beside the references (with the
        objective first when it is a robust form, which no plain metric shows)."""
        if self.objective not in metrics and ":" in self.objective:
            metrics = (self.objective, *metrics)
        width = max(14, *(len(m) for m in metrics))
        rows = [("chosen", self.sites, self.score)]
        rows += [
            (name, tuple(r.get("sites", ())), r["score"]) for name, r in self.references.items()
        ]
        head = f"{'placement':<12} " + " ".join(f"{m:>{width}}" for m in metrics) + "  sites"
        lines = [head]
        for name, sites, score in rows:
            vals = " ".join(f"{score.get(m, float('nan')):>{width}.3f}" for m in metrics)
            lines.append(f"{name:<12} {vals}  {site_list(sites, self.pool)}")
        return "\n".join(lines)
