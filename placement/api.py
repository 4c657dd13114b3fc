"""The public API: ``select_sensors(k, strategy)`` and the pieces it is made of.

This module and the CLI are the composition root: they find strategies and surrogates by
name through :mod:`placement.registry`, importing them only when asked.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from . import registry
from .candidates import Candidate
from .constraints import Constraints
from .datasets import PoseDataset, Windows
from .scorers import MaskedScorer, Scorer
from .selection import Selection

#: The built-in dataset's default size: about 3.5 minutes of motion per subject.
DEFAULT_SYNTHETIC = {"n_subjects": 10, "trials": 2, "duration": 6.0}


def load_dataset(
    spec: str | PoseDataset, *, seed: int = 0, body: str | None = None, **params: Any
) -> PoseDataset:
    """A dataset from a spec string or an existing :class:`PoseDataset`.

    ``"synthetic"``
        the built-in activities (:func:`placement.synthetic.synthetic_dataset`; ``params`` go
        to it);
    ``"amass:PATH"``
        AMASS sequences (:func:`placement.amass.amass_dataset`), on SMPL bodies when ``body``
        is ``"smpl:MODEL_PATH"``, else on the built-in skeleton;
    ``"dip:PATH"``, ``"totalcapture:PATH"``
        real IMU recordings (:mod:`placement.realimu`);
    ``"deepmimic"``
        the 15 mocap clips shipped with pybullet (:mod:`placement.deepmimic`).
    """
    if isinstance(spec, PoseDataset):
        return spec
    kind, _, path = spec.partition(":")
    if kind == "synthetic":
        from .synthetic import synthetic_dataset

        return synthetic_dataset(**{**DEFAULT_SYNTHETIC, **params}, seed=seed)
    if kind == "amass" and path:
        from .amass import amass_dataset

        return amass_dataset(path, body=parse_body(body), **params)
    if kind == "dip" and path:
        from .realimu import dip_imu_dataset

        return dip_imu_dataset(path, **params)
    if kind == "totalcapture" and path:
        from .realimu import totalcapture_dataset

        return totalcapture_dataset(path, **params)
    if kind == "deepmimic":
        from .deepmimic import deepmimic_dataset

        return deepmimic_dataset(**params)
    raise ValueError(
        f"unknown dataset {spec!r}; use 'synthetic', 'amass:PATH', 'dip:PATH', "
        f"'totalcapture:PATH', 'deepmimic', or pass a PoseDataset"
    )


def parse_body(spec: str | None) -> str | None:
    """``None``/``"skeleton"`` -> None (built-in skeleton); ``"smpl:PATH"`` -> PATH."""
    if spec in (None, "", "skeleton"):
        return None
    kind, _, path = spec.partition(":")
    if kind != "smpl":
        raise ValueError(f"unknown body {spec!r}; use 'skeleton' or 'smpl:PATH'")
    from .smpl import find_model_file

    return str(find_model_file(path or None))


def evaluate(surrogate: Any, windows: Windows, batch_size: int = 256) -> dict[str, float]:
    """Metrics of a trained surrogate on windows over the same pool (e.g. real IMUs)."""
    import torch

    from .metrics import pose_errors

    with torch.no_grad():
        x = windows.flat
        pred = torch.cat(
            [surrogate.predict(x[i : i + batch_size]) for i in range(0, len(x), batch_size)]
        )
    return pose_errors(pred, windows.y, fps=windows.fps)


@dataclass
class Workbench:
    """Everything the main path builds before a strategy runs: data, surrogate, scorer."""

    dataset: PoseDataset
    train: Windows
    val: Windows
    test: Windows
    surrogate: Any
    scorer: Scorer
    training: dict[str, Any]
    config: dict[str, Any] = field(default_factory=dict)


def prepare(
    dataset: str | PoseDataset = "synthetic",
    surrogate: str = "transformer",
    *,
    seed: int = 0,
    size: str = "small",
    any_subset: bool = False,
    window: int = 64,
    stride: int = 32,
    normalization: str = "global",
    objective: str = "loc_rot_err",
    scorer: str = "masked",
    train: Mapping[str, Any] | None = None,
    retrain: Mapping[str, Any] | None = None,
    surrogate_params: Mapping[str, Any] | None = None,
    dataset_params: Mapping[str, Any] | None = None,
    body: str | None = None,
    cache_dir: str | Path | None = None,
    progress: bool = True,
) -> Workbench:
    """Load data, split by subject, cut windows, train (or load) a surrogate, build a scorer.

    Parameters
    ----------
    dataset : str or PoseDataset
        ``"synthetic"`` or your own :class:`PoseDataset` (e.g. from
        :func:`placement.datasets.from_arrays`).
    surrogate : str
        A registered surrogate (``"transformer"``, ``"birnn"``).
    seed : int
        Seeds data generation, the split and training.
    size : str
        Surrogate preset: ``"small"`` (CPU-friendly) or ``"paper"``.
    any_subset : bool
        Train with random site masks so the masked scorer is in distribution for any subset.
    window, stride : int
        Window length and stride in frames (60 Hz).
    normalization : {"global", "root_relative"}
    objective : str
        Metric the scorer minimises.
    scorer : {"masked", "retrain"}
        ``"masked"``: one surrogate trained on the whole pool, absent sites zeroed (cheap).
        ``"retrain"``: a fresh surrogate per candidate, trained on only its sites (slow; the
        ground truth).  No whole-pool surrogate is trained then.
    train : mapping, optional
        Fields of :class:`surrogates.training.TrainConfig` for the whole-pool surrogate.
    retrain : mapping, optional
        For ``scorer="retrain"``: TrainConfig fields of each candidate's training (default
        5 epochs) and ``n_jobs``.
    surrogate_params, dataset_params : mapping, optional
        Passed to the surrogate constructor and the dataset loader.
    body : str, optional
        ``"skeleton"`` (default) or ``"smpl:PATH"`` for datasets synthesised on bodies (AMASS).
    cache_dir : path, optional
        Trained-model cache (default ``$IMUOPT_CACHE`` or ``~/.cache/imuoptimize``);
        ``""`` disables it.
    progress : bool
    """
    from surrogates.training import TrainConfig, train_cached

    if scorer not in ("masked", "retrain"):
        raise ValueError(f"unknown scorer {scorer!r}; use 'masked' or 'retrain'")
    data = load_dataset(dataset, seed=seed, body=body, **dict(dataset_params or {}))
    tr, va, te = (
        data.split_by_subjects(data.preferred_split)
        if data.preferred_split
        else data.split(seed=seed)
    )
    kw = {"normalization": normalization}
    train_w, val_w = tr.windows(window, stride, **kw), va.windows(window, stride, **kw)
    test_w = te.windows(window, stride, **kw)
    from surrogates.model import build_surrogate

    registry.load("surrogate", surrogate)  # fail early on an unknown name
    tcfg = TrainConfig(**{"seed": seed, "any_subset": any_subset, **dict(train or {})})
    if scorer == "masked":
        model = build_surrogate(
            surrogate,
            len(data.pool),
            seed=seed,
            size=size,
            any_subset=any_subset,
            **dict(surrogate_params or {}),
        )
        model, info = train_cached(
            model, train_w, val_w, tcfg, cache_dir=cache_dir, progress=progress
        )
        the_scorer: Scorer = MaskedScorer(model, val_w, objective=objective)
        if not info.get("cached"):
            the_scorer.cost.trainings += 1
    elif scorer == "retrain":
        from surrogates.retrain import RetrainScorer

        opts = {"epochs": 5, "seed": seed, **dict(retrain or {})}
        n_jobs = opts.pop("n_jobs", 1)
        model, info = None, {}
        the_scorer = RetrainScorer(
            train_w,
            val_w,
            surrogate,
            size=size,
            surrogate_params=surrogate_params,
            train_config=TrainConfig(**opts),
            objective=objective,
            cache_dir=cache_dir,
            n_jobs=n_jobs,
        )
    else:
        raise AssertionError(scorer)
    config = {
        "dataset": dataset if isinstance(dataset, str) else dataset.name,
        "dataset_params": dict(dataset_params or {}),
        "body": body or "skeleton",
        "surrogate": surrogate,
        "size": size,
        "any_subset": any_subset,
        "surrogate_config": model.config if model is not None else None,
        "train": asdict(tcfg),
        "window": window,
        "stride": stride,
        "normalization": normalization,
        "objective": objective,
        "seed": seed,
        "split_subjects": {"train": tr.subjects, "val": va.subjects, "test": te.subjects},
    }
    config["scorer"] = the_scorer.describe()
    return Workbench(data, train_w, val_w, test_w, model, the_scorer, info, config)


def select_sensors(
    k: int,
    strategy: str = "ablation",
    *,
    dataset: str | PoseDataset = "synthetic",
    surrogate: str = "transformer",
    seed: int = 0,
    pool: Sequence[str] | None = None,
    constraints: Constraints | Mapping | None = None,
    budget: Any = None,
    strategy_params: Mapping[str, Any] | None = None,
    references: Sequence[str] = ("dip6", "all"),
    workbench: Workbench | None = None,
    **prepare_kwargs: Any,
) -> Selection:
    """Choose ``k`` sensor sites with a search strategy.

    Parameters
    ----------
    k : int
        Number of sensors (1 <= k <= pool size).
    strategy : str
        A registered strategy (``imuopt strategies`` lists them).
    dataset, surrogate, seed, **prepare_kwargs
        See :func:`prepare`.
    pool : sequence of str, optional
        Candidate sites (a subset of the dataset's); all by default.
    constraints : Constraints or dict, optional
    budget : strategies.Budget or dict, optional
    strategy_params : mapping, optional
        Constructor arguments of the strategy.
    references : sequence of str
        Presets scored beside the choice, with the same scorer; ``"all"`` is the whole pool
        (reported as ``all24`` for the SMPL joints, ``all17`` for DIP-IMU's sensors).
    workbench : Workbench, optional
        Reuse data, surrogate and scorer from :func:`prepare` instead of building them.

    Returns
    -------
    Selection
        ``sites``, ``score``, ``importances``/``ranking`` where the strategy has them,
        ``references``, ``cost``, ``seed`` and the full ``config``.

    Examples
    --------
    >>> sel = select_sensors(6, "ablation")          # doctest: +SKIP
    >>> sel.sites                                     # doctest: +SKIP
    """
    from strategies.base import Budget, check_k

    start = time.perf_counter()
    strategy_cls = registry.load("strategy", strategy)
    check_k(k, _pool_size(workbench, dataset, pool))  # before any training
    wb = workbench or prepare(dataset, surrogate, seed=seed, **prepare_kwargs)
    if isinstance(constraints, Mapping):
        constraints = Constraints.from_dict(constraints)
    if isinstance(budget, Mapping):
        budget = Budget(**budget)
    strat = strategy_cls(**dict(strategy_params or {}))
    sel = strat.select(
        wb.scorer,
        k,
        pool=pool,
        constraints=constraints,
        budget=budget,
        seed=seed,
        progress=prepare_kwargs.get("progress", True),
    )
    pool_ = wb.scorer.pool
    named = {**pool_.named_presets(), f"all{len(pool_)}": pool_.names}
    for name in references:
        name = f"all{len(pool_)}" if name == "all" else name
        if name in named:
            cand = Candidate.from_sites(pool_, named[name])
            sel.references[name] = {"sites": list(cand.sites), "score": wb.scorer.score_one(cand)}
    sel.config.update({"main": wb.config, "surrogate_training": _training_summary(wb.training)})
    sel.cost["total_seconds"] = round(time.perf_counter() - start, 3)
    return sel


def _pool_size(workbench: Workbench | None, dataset, pool) -> int:
    if pool is not None:
        return len(pool)
    if workbench is not None:
        return len(workbench.scorer.pool)
    if isinstance(dataset, PoseDataset):
        return len(dataset.pool)
    from .sites import SMPL_SITES

    return len(SMPL_SITES)


def _training_summary(info: Mapping[str, Any]) -> dict[str, Any]:
    hist = info.get("history", [])
    best = info.get("best_epoch", -1)
    return {
        "cached": info.get("cached", False),
        "epochs": len(hist),
        "best_epoch": best,
        "train_loss": hist[best]["train_loss"] if hist else None,
        "val_loss": info.get("best_val_loss"),
        "seconds": info.get("seconds"),
    }
