"""The retrain scorer: a fresh surrogate per candidate, trained on only its sites.

Slow, but the ground truth the cheap masked scorer approximates.  Each candidate's metrics are
cached on disk keyed by candidate, data and configuration, so an interrupted search loses
nothing and a repeated one costs nothing; candidates train in parallel processes (``n_jobs``).
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import torch

from placement import registry
from placement.cache import default_cache_dir
from placement.candidates import Candidate
from placement.datasets import Windows
from placement.metrics import pose_errors
from placement.scorers import Scorer

from .model import build_surrogate
from .training import TRAINING_VERSION, TrainConfig, fit


def _train_and_score(
    arch: str,
    size: str,
    params: dict,
    config: TrainConfig,
    train: Windows,
    val: Windows,
    threads: int,
) -> dict[str, float]:
    torch.set_num_threads(threads)
    model = build_surrogate(arch, len(train.pool), seed=config.seed, size=size, **params)
    fit(model, train, val, config, progress=False)
    with torch.no_grad():
        pred = torch.cat([model.predict(val.flat[i : i + 256]) for i in range(0, len(val), 256)])
    return pose_errors(pred, val.y, fps=val.fps)


class RetrainScorer(Scorer):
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
    cache_dir : path, optional
        Where metrics are cached (``$IMUOPT_CACHE/retrain`` by default); ``""`` disables it.
    n_jobs : int
        Candidates trained in parallel processes.
    """

    name = "retrain"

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
        cache_dir: str | Path | None = None,
        n_jobs: int = 1,
    ):
        super().__init__(val.pool, objective)
        if train.pool != val.pool:
            raise ValueError("train and validation windows must cover the same pool")
        self.train, self.val = train, val
        self.arch, self.size = arch, size
        self.surrogate_params = dict(surrogate_params or {})
        self.train_config = train_config
        self.n_jobs = max(1, int(n_jobs))
        self.cache_root = (
            None if cache_dir == "" else Path(cache_dir or default_cache_dir()) / "retrain"
        )
        registry.load("surrogate", arch)  # fail early on an unknown name
        self._data_key = hashlib.sha1(
            (train.fingerprint() + val.fingerprint()).encode()
        ).hexdigest()[:16]

    def describe(self) -> dict:
        return {
            **super().describe(),
            "arch": self.arch,
            "size": self.size,
            "surrogate_params": self.surrogate_params,
            "train": asdict(self.train_config),
        }

    def key(self, candidate: Candidate) -> str:
        payload = {
            "sites": list(candidate.sites),
            "data": self._data_key,
            "arch": self.arch,
            "size": self.size,
            "params": self.surrogate_params,
            "train": asdict(self.train_config) | {"threads": None},
            "version": TRAINING_VERSION,
        }
        return hashlib.sha1(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:20]

    def _path(self, candidate: Candidate) -> Path | None:
        return None if self.cache_root is None else self.cache_root / f"{self.key(candidate)}.json"

    def _evaluate(self, candidates: Sequence[Candidate]) -> list[dict[str, float]]:
        results: dict[int, dict[str, float]] = {}
        todo = []
        for i, c in enumerate(candidates):
            path = self._path(c)
            if path is not None and path.exists():
                results[i] = json.loads(path.read_text())["metrics"]
            else:
                todo.append(i)
        threads = max(1, (os.cpu_count() or 1) // self.n_jobs)
        jobs = [
            (
                self.arch,
                self.size,
                self.surrogate_params,
                replace(self.train_config, threads=None),
                self.train.with_sites(candidates[i].sites),
                self.val.with_sites(candidates[i].sites),
                threads,
            )
            for i in todo
        ]
        if self.n_jobs > 1 and len(jobs) > 1:
            from joblib import Parallel, delayed

            outs = Parallel(n_jobs=self.n_jobs, backend="loky")(
                delayed(_train_and_score)(*job) for job in jobs
            )
        else:
            outs = [_train_and_score(*job) for job in jobs]
        for i, metrics in zip(todo, outs):
            results[i] = metrics
            self.cost.trainings += 1
            path = self._path(candidates[i])
            if path is not None:
                path.parent.mkdir(parents=True, exist_ok=True)
                tmp = path.with_suffix(f".{os.getpid()}.tmp")
                tmp.write_text(json.dumps({"sites": list(candidates[i].sites), "metrics": metrics}))
                tmp.replace(path)
        return [results[i] for i in range(len(candidates))]
