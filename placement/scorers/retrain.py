"""The retrain scorer: a fresh surrogate per candidate, trained on only its sites.

Slow, but the ground truth the cheap masked scorer approximates.  Each candidate's metrics are
cached on disk keyed by candidate, data and configuration, so an interrupted search loses
nothing and a repeated one costs nothing; candidates train in parallel processes (``n_jobs``).
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np

from placement import runtime
from placement.core import registry
from placement.core.cache import resolve_cache_dir
from placement.core.candidates import Candidate
from placement.core.errors import InputError
from placement.core.io import atomic_write_text, content_hash, read_json
from placement.core.metric_names import EVERY_ROBUST
from placement.core.scoring import Scorer
from placement.data.windows import Windows
from placement.metrics import per_window_errors
from placement.scorers import build
from placement.scorers.robust import robust_objective
from placement.scorers.setup import FromSetup
from placement.sections import DataConfig, ScorerConfig, SurrogateConfig
from surrogates.evaluation import evaluate, predict_batched
from surrogates.model import build_surrogate
from surrogates.training import TRAINING_VERSION, TrainConfig, fit, torch_threads


def _train_and_score(
    arch: str,
    size: str,
    params: dict,
    config: TrainConfig,
    train: Windows,
    val: Windows,
    threads: int | None,
    holdout: Windows | None,
    objective: str | None,
    sites: Sequence[str],
) -> tuple[dict[str, float], dict[str, list[float]] | None]:
    """Train one candidate's surrogate on its ``sites`` and score it on ``val`` (and, window
    by window, on ``holdout``); ``threads`` is set only in a worker process (``None`` in the
    caller's own process, whose setting is left alone).  Also returns the thread count
    training used.  The windows are the whole pool's (the jobs share one copy of them), and
    each job takes its candidate's sites where it runs.
    """
    train, val = train.with_sites(sites), val.with_sites(sites)
    holdout = holdout.with_sites(sites) if holdout is not None else None
    if threads is not None:
        # the worker's share, not "auto": that reads $IMUOPT_THREADS, which the command set
        # to every core, so each worker would take them all
        config = replace(config, threads=threads)
    with torch_threads(threads):
        model = build_surrogate(arch, len(train.pool), seed=config.seed, size=size, **params)
        info = fit(model, train, val, config, progress=False)
        errors = None
        if holdout is not None:
            pred = predict_batched(model, holdout.flat)
            per = per_window_errors(pred, holdout.y.to(pred.device), fps=holdout.fps)
            errors = {k: v.tolist() for k, v in per.items()}
        # a search objective weighs every window the same, as the masked scorer does
        metrics = evaluate(model, val, convention="per_window", precision=config.precision)
        if objective is not None and objective not in metrics:  # a robust objective
            metrics[objective] = robust_objective(model, val, objective, range(len(val.pool)))
        return metrics, errors, info["threads"]


def _spread_over_gpus(
    specs: Sequence[tuple[Candidate, TrainConfig, Windows | None]],
) -> list[tuple[Candidate, TrainConfig, Windows | None]]:
    """With several CUDA GPUs and a device of ``"auto"`` or ``"cuda"`` (no index), give the
    trainings to the GPUs in turn, so that one worker per GPU runs them side by side."""
    import torch

    count = torch.cuda.device_count() if torch.cuda.is_available() else 0
    if count < 2:
        return list(specs)
    out = []
    for i, (c, config, holdout) in enumerate(specs):
        if config.device in ("auto", "cuda"):
            config = replace(config, device=f"cuda:{i % count}")
        out.append((c, config, holdout))
    return out


def gpu_lanes(devices: Sequence[str]) -> dict[str, list[int]] | None:
    """The trainings of each GPU (indices into ``devices``, in order) when they are spread
    over several, else ``None``: one worker per GPU then runs its lane, so no two trainings
    share a GPU while another idles (a shared pool would hand tasks to whichever worker is
    free)."""
    if len(set(devices)) < 2 or not all(str(d).startswith("cuda:") for d in devices):
        return None
    lanes: dict[str, list[int]] = {}
    for i, d in enumerate(devices):
        lanes.setdefault(str(d), []).append(i)
    return lanes


def _train_lane(jobs: Sequence[tuple]) -> list[tuple]:
    """A worker's trainings, all on one GPU (their training configurations name it), made
    current so that every allocation and library handle lands there."""
    import torch

    (device,) = {job[3].device for job in jobs}  # job[3]: the TrainConfig
    torch.cuda.set_device(torch.device(device))
    return [_train_and_score(*job) for job in jobs]


class RetrainScorer(FromSetup, Scorer):
    """Score a candidate by training a fresh surrogate on only its sites.

    Parameters
    ----------
    train, val : Windows
        Training and validation windows over the full pool.
    arch : str
        Registered surrogate (``"transformer"``, ``"birnn"``).
    size : str
        Surrogate preset.
    surrogate_params : mapping, optional
        Network overrides.
    train_config : TrainConfig
        The same fixed training budget for every candidate.
    objective : str
    n_jobs : int
        Candidates trained in parallel processes.
    holdout : Windows, optional
        Held-out windows each trained model is also scored on, window by window, and cached
        as :meth:`per_window` would for the training seed (never used to rank: the
        verification's final comparison reads them instead of training the model again).

    Where metrics are cached (``CACHE/retrain``; a cache of ``""``: nowhere) and where the
    trainings run (:mod:`placement.executors`: ``"local"``, ``"dask://HOST:PORT"``,
    ``"submitit:FOLDER"``) are the cache and executor in force where the scorer is made
    (:mod:`placement.runtime`; a run's ``compute`` section).
    """

    name = "retrain"
    robust = EVERY_ROBUST

    def __init__(
        self,
        train: Windows,
        val: Windows,
        arch: str = "transformer",
        *,
        size: str = "small",
        surrogate_params: Mapping[str, Any] | None = None,
        train_config: TrainConfig = TrainConfig(epochs=5),
        objective: str = "loc_rot_err",
        n_jobs: int = 1,
        holdout: Windows | None = None,
    ):
        from placement.executors import check_executor

        super().__init__(val.pool, objective, required_sites=val.required_sites)
        if train.pool != val.pool:
            raise InputError("train and validation windows must cover the same pool")
        if isinstance(n_jobs, bool) or not isinstance(n_jobs, int) or n_jobs < 1:
            raise InputError(f"n_jobs must be a positive integer; got {n_jobs!r}")
        self.train, self.val = train, val
        self.arch, self.size = arch, size
        self.surrogate_params = dict(surrogate_params or {})
        self.train_config = train_config
        self.n_jobs = n_jobs
        here = runtime.current()  # the cache and executor in force where it is made
        self.executor = check_executor(here.executor)
        self.holdout = holdout
        #: torch threads each training of this scorer used, in order
        self.threads_used: list[int] = []
        root = resolve_cache_dir(here.cache_dir)
        self.cache_root = root / "retrain" if root is not None else None
        registry.load("surrogate", arch)  # fail early on an unknown name
        self._data_key = content_hash([train.fingerprint(), val.fingerprint()])

    @classmethod
    def from_sections(
        cls, train: Windows, val: Windows, *, data: DataConfig, surrogate: SurrogateConfig,
        scorer: ScorerConfig, n_jobs: int = 1, holdout: Windows | None = None,
        **train_options: Any,
    ) -> RetrainScorer:  # fmt: skip
        """From the main path's windows, in the runtime in force (its cache, executor,
        device, precision and training seed); ``train_options`` are each candidate's
        :class:`TrainConfig` fields (5 epochs unless given)."""
        return cls(
            train,
            build.scoring_windows(val, data),
            surrogate.architecture,
            size=surrogate.size,
            surrogate_params=dict(surrogate.network),
            train_config=build.own_training(train_options, epochs=5),
            objective=scorer.objective,
            n_jobs=n_jobs,
            holdout=holdout,
        )

    def describe(self) -> dict:
        return {
            **super().describe(),
            "arch": self.arch,
            "size": self.size,
            "surrogate_params": self.surrogate_params,
            "train": asdict(self.train_config),
        }

    def key(self, candidate: Candidate) -> str:
        from placement.executors import job_threads

        threads = job_threads(self.executor, self.n_jobs)
        train = self.train_config
        if threads is not None:
            train = replace(train, threads=threads)
        payload = {
            "sites": list(candidate.sites),
            "data": self._data_key,
            "arch": self.arch,
            "size": self.size,
            "params": self.surrogate_params,
            "train": train.key_fields(),
            "version": TRAINING_VERSION,
        }
        return content_hash(payload, 20)

    def _path(self, candidate: Candidate) -> Path | None:
        return None if self.cache_root is None else self.cache_root / f"{self.key(candidate)}.json"

    def _cached_metrics(self, candidate: Candidate) -> dict[str, float] | None:
        path = self._path(candidate)
        if path is None or not path.exists():
            return None
        record = read_json(path)
        if not isinstance(record, dict) or not isinstance(record.get("metrics"), dict):
            path.unlink(missing_ok=True)  # truncated or foreign: retrain rather than fail
            return None
        if self.objective not in record["metrics"]:
            return None  # trained for another (robust) objective: its value was not computed
        return record["metrics"]

    def _evaluate(self, candidates: Sequence[Candidate]) -> list[dict[str, float]]:
        results: dict[int, dict[str, float]] = {}
        todo = []
        for i, c in enumerate(candidates):
            cached = self._cached_metrics(c)
            if cached is not None:
                results[i] = cached
            else:
                todo.append(i)
        outs = self._train_many([(candidates[i], self.train_config, self.holdout) for i in todo])
        for i, (metrics, errors) in zip(todo, outs):
            results[i] = metrics
            self.cost.trainings += 1
            path = self._path(candidates[i])
            if path is not None:
                record = {"sites": list(candidates[i].sites), "metrics": metrics}
                atomic_write_text(path, json.dumps(record))
            if errors is not None:
                self._save_errors(candidates[i], self.train_config.seed, self.holdout, errors)
        return [results[i] for i in range(len(candidates))]

    def per_window(
        self,
        candidates: Sequence[Candidate],
        windows: Windows,
        seeds: Sequence[int],
    ) -> list[dict[str, np.ndarray]]:
        """Each candidate retrained once per seed and scored window by window.

        Parameters
        ----------
        candidates : sequence of Candidate
        windows : Windows
            Held-out windows over the scorer's pool (e.g. the test split).
        seeds : sequence of int
            Training seeds (initialisation and data order).

        Returns
        -------
        list of dict
            Per candidate, metric -> array of shape (len(seeds), len(windows)).  Every
            (candidate, seed) is cached on disk, so a resumed verification retrains nothing
            it finished.
        """
        if windows.pool != self.pool:
            raise InputError("the evaluation windows must cover the scorer's pool")
        jobs, results = [], {}
        for ci, c in enumerate(candidates):
            for si, seed in enumerate(seeds):
                path = self._path_for(c, seed, windows)
                record = read_json(path) if path is not None and path.exists() else None
                if isinstance(record, dict) and isinstance(record.get("errors"), dict):
                    results[ci, si] = record["errors"]
                else:
                    jobs.append((ci, si, seed))
        outs = self._train_many(
            [
                (candidates[ci], replace(self.train_config, seed=seed), windows)
                for ci, _, seed in jobs
            ]
        )
        for (ci, si, seed), (_, errors) in zip(jobs, outs):
            results[ci, si] = errors
            self.cost.trainings += 1
            self._save_errors(candidates[ci], seed, windows, errors)
        out = []
        for ci in range(len(candidates)):
            metrics = results[ci, 0].keys()
            out.append(
                {m: np.array([results[ci, si][m] for si in range(len(seeds))]) for m in metrics}
            )
        return out

    def _train_many(
        self,
        specs: Sequence[tuple[Candidate, TrainConfig, Windows | None]],
    ) -> Iterator[tuple[dict[str, float], dict[str, list[float]] | None]]:
        """Train one surrogate per (candidate, config, holdout): on the scorer's executor,
        in ``n_jobs`` local worker processes (threads split between them) or, for one job or
        ``n_jobs=1``, here.  Yields each result in the specs' order as it comes, so the
        callers store it at once: a run stopped part way keeps the trainings that finished."""
        from tqdm.auto import tqdm

        from placement import runtime
        from placement.executors import is_local, job_threads, run_jobs

        specs = _spread_over_gpus(specs)
        n_jobs = max(self.n_jobs, len({config.device for _, config, _ in specs}))
        local = is_local(self.executor)
        parallel = n_jobs > 1 and len(specs) > 1
        threads = job_threads(self.executor, n_jobs)
        common = (self.arch, self.size, self.surrogate_params)
        # every job gets the whole windows (sent or stored once, run_jobs) and takes its
        # candidate's sites where it runs
        args = [
            (*common, config, self.train, self.val, threads, holdout, self.objective,
             list(c.sites))
            for c, config, holdout in specs
        ]  # fmt: skip
        lanes = gpu_lanes([config.device for _, config, _ in specs]) if parallel else None
        if not local:
            outs = run_jobs(_train_and_score, args, executor=self.executor)
        elif lanes is not None:
            from joblib import Parallel, delayed

            ran = Parallel(n_jobs=len(lanes), backend="loky")(
                delayed(_train_lane)([args[i] for i in idx]) for idx in lanes.values()
            )
            outs = [None] * len(args)
            for idx, results in zip(lanes.values(), ran):
                for i, out in zip(idx, results):
                    outs[i] = out
        elif parallel:
            outs = run_jobs(_train_and_score, args, n_jobs=n_jobs)
        else:
            bar = tqdm(args, desc="retrain", disable=not runtime.bars(), leave=False)
            outs = (_train_and_score(*a) for a in bar)
        for metrics, errors, used in outs:
            self.threads_used.append(used)
            yield metrics, errors

    def _save_errors(self, candidate: Candidate, seed: int, windows: Windows, errors) -> None:
        path = self._path_for(candidate, seed, windows)
        if path is not None:
            record = {"sites": list(candidate.sites), "seed": seed, "errors": errors}
            atomic_write_text(path, json.dumps(record))

    def _path_for(self, candidate: Candidate, seed: int, windows: Windows) -> Path | None:
        if self.cache_root is None:
            return None
        key = content_hash([self.key(candidate), seed, windows.fingerprint()], 20)
        return self.cache_root / "per-window" / f"{key}.json"
