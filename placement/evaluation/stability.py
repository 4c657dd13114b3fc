"""Selection stability: does the chosen placement survive a different sample of people?

The selection is re-run on B bootstrap resamples of the training subjects (subjects drawn with
replacement; a fresh surrogate trained on each resample with its own seed), with validation
subjects held fixed.  Each site's selection frequency says how much of the answer is the data
and how much is the draw: sites chosen in at least ``threshold`` of the resamples are the
*core*; a placement whose most frequent form wins only some of the resamples flips with the
sample and is reported as such.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np
from tqdm.auto import tqdm

from placement import runtime
from placement.core.constraints import Constraints
from placement.core.errors import InputError
from placement.data.windows import Windows
from placement.scorers import MaskedScorer
from placement.sections import DataConfig

if TYPE_CHECKING:  # the run's type, one floor up: a run is handed down, never built here
    from placement.run.config import RunConfig

__all__ = ["StabilityResult", "bootstrap_subjects", "selection_stability"]


@dataclass
class StabilityResult:
    """Selection frequencies over bootstrap resamples of the training subjects.

    Attributes
    ----------
    frequencies : dict of str to float
        Per pool site, the share of resamples whose placement holds it (0..1).
    core : list of str
        Sites with frequency >= ``threshold``, most frequent first.
    placements : list of list of str
        The placement chosen on each resample.
    modal : list of str
        The most frequent placement; ``modal_share`` of the resamples chose it.
    stable : bool
        Whether every resample chose the same placement.
    config : dict
    """

    frequencies: dict[str, float]
    core: list[str]
    placements: list[list[str]]
    modal: list[str]
    modal_share: float
    threshold: float
    config: dict[str, Any] = field(default_factory=dict)

    @property
    def stable(self) -> bool:
        return self.modal_share == 1.0

    def to_dict(self) -> dict[str, Any]:
        return {**asdict(self), "stable": self.stable}

    def summary(self) -> str:
        b = len(self.placements)
        head = f"selection stability over {b} bootstrap resamples of the training subjects: " + (
            "the same placement every time"
            if self.stable
            else f"the placement flips with the resample (its most frequent form won "
            f"{self.modal_share:.0%} of them)"
        )
        core = ", ".join(self.core) or "none"
        lines = [head, f"core sites (chosen in >= {self.threshold:.0%}): {core}"]
        for site, f in sorted(self.frequencies.items(), key=lambda kv: -kv[1]):
            if f > 0:
                lines.append(f"  {site:<16} {f:5.0%}")
        return "\n".join(lines)


def bootstrap_subjects(windows: Windows, seed: int) -> Windows:
    """Windows of as many subjects as ``windows`` holds, drawn with replacement (a subject
    drawn twice contributes its windows twice)."""
    subjects = np.unique(windows.subjects)
    drawn = np.random.default_rng(seed).choice(subjects, len(subjects), replace=True)
    idx = np.concatenate([np.nonzero(windows.subjects == s)[0] for s in drawn])
    return windows.select(idx)


def _one_resample(b: int, run: RunConfig, train: Windows, val: Windows) -> list[str]:
    """Resample ``b``'s placement: a surrogate trained on the b-th bootstrap of the training
    subjects, searched with the masked scorer (a module-level function: executors pickle it)."""
    from placement.scorers.build import whole_pool_surrogate

    problem = run.problem
    rt = run.compute.resolve(seed=problem.seed)  # the run's device and cache, in this process
    rt = replace(rt, progress=False, seeds=rt.seeds.resample(b))
    with runtime.using(rt):
        seeds = rt.seeds
        model, _ = whole_pool_surrogate(run.surrogate, bootstrap_subjects(train, seeds.data), val)
        scorer = MaskedScorer.in_runtime(model, val, objective=run.scorer.objective)
        sel = run.strategy_instance().select(
            scorer, problem.k, pool=problem.pool,
            constraints=Constraints.from_dict(problem.constraints), seed=seeds.search,
        )  # fmt: skip
    return list(sel.sites)


def selection_stability(
    run: RunConfig,
    train: Windows,
    val: Windows,
    *,
    resamples: int = 10,
    threshold: float = 0.8,
    progress: bool | None = None,
) -> StabilityResult:
    """Re-run a run's selection on ``resamples`` bootstrap resamples of the training subjects.

    Each resample trains its own surrogate (the seed streams of ``problem.seed + b``,
    :meth:`Seeds.resample <placement.runtime.Seeds.resample>`; cached like any training) and
    searches with the masked scorer on the fixed validation windows.

    Parameters
    ----------
    run : RunConfig
        The selection to repeat (``RunConfig.from_dict`` makes one from a mapping; or call
        :func:`placement.api.stability`, which takes sections): its ``problem`` (k, pool,
        constraints, seed), ``strategy``, ``surrogate`` (how each resample's surrogate is
        trained) and ``compute`` (where: the device, the cache, the executor each resample is
        one job of; the answer is the same wherever they run).
    train, val : Windows
        The main path's training and validation windows.
    resamples : int
        B, at least 2.
    threshold : float
        Selection frequency that makes a site *core*.
    progress : bool, optional
        A bar over the resamples (default: the setting in force, :mod:`placement.runtime`).

    Returns
    -------
    StabilityResult
        Its ``config`` records the run (``RunConfig.to_dict()``), ``resamples`` and
        ``threshold``.
    """
    from placement.executors import run_jobs

    if isinstance(run, Mapping):
        raise InputError(
            "selection_stability takes a RunConfig: make one from a mapping with "
            "placement.config.RunConfig.from_dict(...), or call placement.api.stability"
        )
    if isinstance(resamples, bool) or not isinstance(resamples, int) or resamples < 2:
        raise InputError(f"resamples must be an integer >= 2; got {resamples!r}")
    if not 0 < threshold <= 1:
        raise InputError(f"threshold must lie in (0, 1]; got {threshold}")
    run.compute.resolve()  # a missing device, before the first training
    # each job carries what its search needs, not the data it was split from (the windows go
    # with it, stored once where the executor shares them)
    job = replace(run, data=DataConfig())
    jobs = [(b, job, train, val) for b in range(resamples)]
    found = run_jobs(_one_resample, jobs, executor=run.compute.executor)
    chosen = list(tqdm(found, total=resamples, desc="stability", disable=not runtime.bars(progress),
                       leave=False))  # fmt: skip
    pool = run.problem.pool
    names = val.pool.names if pool is None else tuple(pool)
    config = {"run": run.to_dict(), "resamples": resamples, "threshold": threshold}
    return _summarise(chosen, names, threshold, config)


def _summarise(
    chosen: list[list[str]], names: Sequence[str], threshold: float, config: dict
) -> StabilityResult:
    """Selection frequencies, core sites and the modal placement of the resamples' choices."""
    counts = Counter(s for placement in chosen for s in placement)
    frequencies = {s: counts.get(s, 0) / len(chosen) for s in names}
    core = sorted(
        (s for s, f in frequencies.items() if f >= threshold), key=lambda s: -frequencies[s]
    )
    modal, n_modal = Counter(tuple(p) for p in chosen).most_common(1)[0]
    return StabilityResult(
        frequencies, core, chosen, list(modal), n_modal / len(chosen), threshold, config
    )
