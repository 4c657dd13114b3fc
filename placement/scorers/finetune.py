"""The fine-tune scorer: a middle fidelity between masking and retraining.

An any-subset surrogate (trained with random site masks) is a weight-sharing "supernet" over
every placement.  For a candidate, a copy of it trains a few more epochs on the candidate's
sites only (the others zeroed, as the masking convention has it) and is scored on the
validation windows.  That costs a few epochs instead of a whole training, and it reads each
placement's real information content better than zeroing sites of a model that never trained
without them.  Metrics are cached on disk like the retrain scorer's.
"""

from __future__ import annotations

import copy
import hashlib
import json
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

from placement import runtime
from placement.compute import resolve_device
from placement.core.cache import resolve_cache_dir
from placement.core.candidates import Candidate
from placement.core.errors import InputError
from placement.core.io import atomic_write_text, content_hash, read_json
from placement.core.metric_names import EVERY_ROBUST
from placement.core.scoring import Scorer
from placement.data.windows import Windows
from placement.scorers import build
from placement.scorers.robust import robust_objective
from placement.scorers.setup import FromSetup
from placement.sections import DataConfig, ScorerConfig, SurrogateConfig
from surrogates.evaluation import evaluate
from surrogates.model import PoseSurrogate
from surrogates.training import TRAINING_VERSION, TrainConfig, fit


def _weights_hash(model: PoseSurrogate) -> str:
    h = hashlib.sha1()
    for t in model.state_dict().values():
        h.update(t.detach().cpu().numpy().tobytes())
    return h.hexdigest()[:16]


class FinetuneScorer(FromSetup, Scorer):
    """Score a candidate by fine-tuning a copy of an any-subset surrogate on its sites.

    Parameters
    ----------
    base : PoseSurrogate
        Trained with ``any_subset=True`` over the whole pool.
    train, val : Windows
        Whole-pool windows; absent sites are zeroed for each candidate.
    train_config : TrainConfig
        The fine-tuning budget (a few epochs; ``patience`` keeps the best epoch).
    objective : str
    base_key : str, optional
        Identifies the base model in cache keys (its training cache key); computed from its
        weights when omitted.

    Metrics are cached under ``CACHE/finetune`` of the cache in force where the scorer is
    made (:mod:`placement.runtime`; ``""``: nowhere).
    """

    name = "finetune"
    robust = EVERY_ROBUST

    def __init__(
        self,
        base: PoseSurrogate,
        train: Windows,
        val: Windows,
        *,
        train_config: TrainConfig = TrainConfig(epochs=2, patience=2),
        objective: str = "loc_rot_err",
        base_key: str | None = None,
    ):
        super().__init__(val.pool, objective, required_sites=val.required_sites)
        if not getattr(base, "any_subset", False):
            raise InputError(
                "the fine-tune scorer starts from an any-subset surrogate (trained with random "
                "site masks): train it with any_subset=True"
            )
        if train.pool != val.pool:
            raise InputError("train and validation windows must cover the same pool")
        self.base, self.train, self.val = base, train, val
        self.train_config = train_config
        root = resolve_cache_dir(runtime.current().cache_dir)  # the cache in force here
        self.cache_root = root / "finetune" if root is not None else None
        self._key = content_hash(
            {
                "base": base_key or _weights_hash(base),
                "data": [train.fingerprint(), val.fingerprint()],
                "train": train_config.key_fields(),
                "version": TRAINING_VERSION,
            }
        )
        self.training: dict[str, Any] = {}
        self._train_dev: Windows | None = None

    @classmethod
    def from_sections(
        cls, train: Windows, val: Windows, *, data: DataConfig, surrogate: SurrogateConfig,
        scorer: ScorerConfig, **train_options: Any,
    ) -> FinetuneScorer:  # fmt: skip
        """Train (or load) the any-subset supernet, then fine-tune per candidate
        (``train_options``: the fine-tuning TrainConfig, 2 epochs unless given), in the
        runtime in force."""
        base, info = build.whole_pool_surrogate(surrogate, train, val, any_subset=True)
        made = cls(
            base,
            train,
            build.scoring_windows(val, data),
            train_config=build.own_training(train_options, epochs=2, patience=2),
            objective=scorer.objective,
            base_key=info.get("key"),
        )
        made.training = info
        if not info.get("cached"):
            made.cost.trainings += 1
        return made

    def describe(self) -> dict:
        return {**super().describe(), "train": asdict(self.train_config), "base": self._key}

    def _train_on_device(self) -> Windows:
        """The training windows on the fine-tuning device, uploaded once for every candidate
        (masking a host copy per candidate would upload the whole set each time)."""
        if self._train_dev is None:
            self._train_dev = self.train.to(resolve_device(self.train_config.device))
        return self._train_dev

    def _path(self, candidate: Candidate) -> Path | None:
        if self.cache_root is None:
            return None
        return self.cache_root / f"{content_hash([self._key, list(candidate.sites)], 20)}.json"

    def _evaluate(self, candidates: Sequence[Candidate]) -> list[dict[str, float]]:
        out = []
        for c in candidates:
            path = self._path(c)
            record = read_json(path) if path is not None and path.exists() else None
            known = isinstance(record, dict) and isinstance(record.get("metrics"), dict)
            if known and self.objective in record["metrics"]:
                out.append(record["metrics"])
                continue
            model = copy.deepcopy(self.base)
            val = self.val.masked(c.sites)
            fit(model, self._train_on_device().masked(c.sites), val, self.train_config,
                progress=False)  # fmt: skip
            # on the device fit trained it on; every window weighs the same, as in masking
            metrics = evaluate(
                model, val, convention="per_window", precision=self.train_config.precision
            )
            if self.objective not in metrics:  # a robust objective
                sensors = [self.pool.index(s) for s in c.sites]
                metrics[self.objective] = robust_objective(model, val, self.objective, sensors)
            self.cost.trainings += 1
            if path is not None:
                atomic_write_text(path, json.dumps({"sites": list(c.sites), "metrics": metrics}))
            out.append(metrics)
        return out
