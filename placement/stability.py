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
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from placement import runtime
from placement.core import registry
from placement.core.errors import InputError
from placement.data.windows import Windows
from placement.scorers import MaskedScorer
from strategies.refine import build_strategy
from surrogates.evaluation import model_device
from surrogates.training import TrainConfig, train_surrogate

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


def _one_resample(b: int, k: int, strategy: str, train: Windows, val: Windows, options: dict):
    """Resample ``b``'s placement: a surrogate trained on the b-th bootstrap of the training
    subjects, searched with the masked scorer (a module-level function: executors pickle it)."""
    o, seed = options, options["seed"] + b
    model, _ = train_surrogate(
        o["surrogate"], bootstrap_subjects(train, seed), val, size=o["size"],
        any_subset=o["any_subset"], surrogate_params=o["surrogate_params"],
        train=o["train_config"], seed=seed, cache_dir=o["cache_dir"], progress=False,
    )  # fmt: skip
    sel = build_strategy(registry.load("strategy", strategy), o["strategy_params"]).select(
        MaskedScorer(model, val, device=model_device(model)), k, pool=o["pool"],
        constraints=o["constraints"], seed=seed,
    )  # fmt: skip
    return list(sel.sites)


def selection_stability(
    k: int,
    strategy: str,
    train: Windows,
    val: Windows,
    *,
    surrogate: str = "transformer",
    resamples: int = 10,
    threshold: float = 0.8,
    seed: int = 0,
    strategy_params: Mapping[str, Any] | None = None,
    size: str = "small",
    any_subset: bool = False,
    surrogate_params: Mapping[str, Any] | None = None,
    train_config: Mapping[str, Any] | None = None,
    pool: Sequence[str] | None = None,
    constraints: Any = None,
    cache_dir: Any = None,
    progress: bool | None = None,
    executor: str = "local",
) -> StabilityResult:
    """Re-run a selection on ``resamples`` bootstrap resamples of the training subjects.

    Each resample trains its own surrogate (seed ``seed + b``; cached like any training) and
    searches with the masked scorer on the fixed validation windows.

    Parameters
    ----------
    k, strategy, strategy_params, pool, constraints
        The selection to repeat.
    train, val : Windows
        The main path's training and validation windows.
    resamples : int
        B, at least 2.
    threshold : float
        Selection frequency that makes a site *core*.
    seed : int
    surrogate, size, any_subset, surrogate_params, train_config, cache_dir
        How each resample's surrogate is trained (see :func:`surrogates.training.train_surrogate`);
        it scores where it trained (``train_config["device"]``, ``"auto"`` unless given).
    progress : bool, optional
        A bar over the resamples (default: the setting in force, :mod:`placement.runtime`).
    executor : str
        Where the resamples run (:mod:`placement.executors`: ``local``, ``dask://HOST:PORT``,
        ``submitit:FOLDER``); each is one job, and the answer is the same wherever they run.

    Returns
    -------
    StabilityResult
    """
    from placement.executors import check_executor, run_jobs

    if isinstance(resamples, bool) or not isinstance(resamples, int) or resamples < 2:
        raise InputError(f"resamples must be an integer >= 2; got {resamples!r}")
    if not 0 < threshold <= 1:
        raise InputError(f"threshold must lie in (0, 1]; got {threshold}")
    TrainConfig.from_dict(train_config, seed=seed)  # a missing device, before the first training
    check_executor(executor)
    cls = registry.load("strategy", strategy)
    build_strategy(cls, strategy_params)  # refuse bad parameters before the first training
    options = {
        "seed": seed, "surrogate": surrogate, "size": size, "any_subset": any_subset,
        "surrogate_params": surrogate_params, "train_config": train_config,
        "cache_dir": cache_dir, "strategy_params": strategy_params,
        "pool": pool, "constraints": constraints,
    }  # fmt: skip
    jobs = [(b, k, strategy, train, val, options) for b in range(resamples)]
    found = run_jobs(_one_resample, jobs, executor=executor)
    chosen = list(tqdm(found, total=resamples, desc="stability", disable=not runtime.bars(progress),
                       leave=False))  # fmt: skip
    names = val.pool.names if pool is None else tuple(pool)
    config = {
        "k": k, "strategy": strategy, "strategy_params": dict(strategy_params or {}),
        "resamples": resamples, "seed": seed, "surrogate": surrogate, "size": size,
        "train": dict(train_config or {}),
    }  # fmt: skip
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
