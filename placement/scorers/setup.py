"""What a scorer plug-in is built from: the main path's windows and surrogate settings."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from placement.data.windows import Windows


@dataclass
class ScorerSetup:
    """Everything :func:`placement.api.prepare` hands a scorer plug-in's ``from_setup``.

    Parameters
    ----------
    train, val : Windows
        Training and validation windows over the whole pool.
    arch : str
        Registered surrogate name.
    size : str
        Surrogate preset (``"small"``, ``"paper"``).
    any_subset : bool
        Train with random site masks.
    surrogate_params : dict
        Network overrides.
    train_config : dict
        :class:`surrogates.training.TrainConfig` fields of the whole-pool surrogate.
    objective : str
    seed : int
    cache_dir : path or None
        ``None``: the default cache; ``""``: none.
    progress : bool
    device : str
        ``"auto"`` or a torch device, for training and scoring.
    precision : {"fp32", "bf16", "fp16"}
        Precision of the scorer's forward passes (:class:`~placement.scorers.MaskedScorer`).
    sensors : sensor spec, optional
        The sensors candidates are scored on (profile names, per site allowed;
        :mod:`placement.body.sensor_profiles`): the validation windows get ``draws`` draws of
        their error model.  ``None``: ideal signals.  Training uses ideal signals unless
        ``train_config["sensors"]`` says otherwise ("trained ideal / tested real").
    draws : int
        Error-model draws of the validation windows.
    executor : str
        Where batches of trainings run (:mod:`placement.executors`).
    """

    train: Windows
    val: Windows
    arch: str = "transformer"
    size: str = "small"
    any_subset: bool = False
    surrogate_params: dict[str, Any] = field(default_factory=dict)
    train_config: dict[str, Any] = field(default_factory=dict)
    objective: str = "loc_rot_err"
    seed: int = 0
    cache_dir: str | Path | None = None
    progress: bool = True
    device: str = "auto"
    precision: str = "fp32"
    sensors: Any = None
    draws: int = 1
    executor: str = "local"

    def scoring_windows(self) -> Windows:
        """The validation windows as the scorer sees them: with ``draws`` error-model draws
        of ``sensors`` (seeded by the setup's seed), or as they are when ``sensors`` is None.

        Drawn once per setup: every scorer built from it (verification builds several) scores
        the same readings."""
        if self.sensors is None:
            return self.val
        key = (repr(self.sensors), self.draws, self.seed, id(self.val))
        cached = self.__dict__.get("_scoring")
        if cached is None or cached[0] != key:
            cached = (key, self.val.with_errors(self.sensors, self.draws, self.seed))
            self.__dict__["_scoring"] = cached
        return cached[1]

    def train_surrogate(self, any_subset: bool | None = None) -> tuple[Any, dict[str, Any]]:
        """Train (or load from the cache) the whole-pool surrogate these settings describe;
        ``any_subset`` overrides the setup's (the fine-tune scorer needs a supernet)."""
        from surrogates.training import train_surrogate

        return train_surrogate(
            self.arch,
            self.train,
            self.val,
            size=self.size,
            any_subset=self.any_subset if any_subset is None else any_subset,
            surrogate_params=self.surrogate_params,
            train=self.train_config,
            seed=self.seed,
            cache_dir=self.cache_dir,
            progress=self.progress,
            device=self.device,
        )
