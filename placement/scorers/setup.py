"""What a scorer plug-in is built from: the main path's windows and the run's sections."""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Any

from placement.data.windows import Windows
from placement.runtime import Runtime
from placement.sections import ComputeConfig, DataConfig, ScorerConfig, SurrogateConfig

#: the flat names of earlier versions -> where the sections hold them
_MOVED = {
    "arch": ("surrogate", "architecture"),
    "size": ("surrogate", "size"),
    "any_subset": ("surrogate", "any_subset"),
    "surrogate_params": ("surrogate", "network"),
    "cache_dir": ("compute", "cache_dir"),
    "progress": ("compute", "progress"),
    "precision": ("compute", "precision"),
    "executor": ("compute", "executor"),
    "sensors": ("data", "sensors"),
    "draws": ("data", "draws"),
}


@dataclass
class ScorerSetup:
    """Everything :func:`placement.run.api.prepare` hands a scorer plug-in's ``from_setup``: the
    windows and the run's sections, as the run file gives them.

    Parameters
    ----------
    train, val : Windows
        Training and validation windows over the whole pool.
    data : DataConfig
        ``sensors`` and ``draws``: the sensors candidates are scored on
        (:mod:`placement.body.sensor_profiles`; the validation windows get ``draws`` draws
        of their error model; ``None``: ideal signals).  Training uses ideal signals unless
        the surrogate's ``train.sensors`` says otherwise ("trained ideal / tested real").
    surrogate : SurrogateConfig
        The whole-pool surrogate: architecture, preset, any-subset training, network
        overrides and training options.
    scorer : ScorerConfig
        ``objective``: what the scorer minimises.
    compute : ComputeConfig
        Device, precision, cache, progress bars and executor (resolved by :attr:`runtime`).
    seed : int
        Seeds the surrogate's training and the error-model draws.

    Notes
    -----
    The flat attributes of earlier versions (``setup.arch``, ``setup.objective``,
    ``setup.cache_dir``, ...) still read, with a :class:`DeprecationWarning` naming the
    section field that holds each.
    """

    train: Windows
    val: Windows
    data: DataConfig = field(default_factory=DataConfig)
    surrogate: SurrogateConfig = field(default_factory=SurrogateConfig)
    scorer: ScorerConfig = field(default_factory=ScorerConfig)
    compute: ComputeConfig = field(default_factory=ComputeConfig)
    seed: int = 0

    def __getattr__(self, name: str) -> Any:
        if name not in _MOVED:  # (also what pickle and copy probe for)
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        part, attr = _MOVED[name]
        warnings.warn(
            f"ScorerSetup.{name} is ScorerSetup.{part}.{attr}", DeprecationWarning, stacklevel=2
        )
        return getattr(getattr(self, part), attr)

    @property
    def runtime(self) -> Runtime:
        """The compute section resolved on this machine (once per section)."""
        cached = self.__dict__.get("_runtime")
        if cached is None or cached[0] is not self.compute:
            cached = (self.compute, self.compute.resolve())
            self.__dict__["_runtime"] = cached
        return cached[1]

    @property
    def device(self) -> str:
        """The resolved device's name (``"cpu"``, ``"cuda"``)."""
        return str(self.runtime.device)

    @property
    def objective(self) -> str:
        """The scorer's objective (``scorer.objective``)."""
        return self.scorer.objective

    @property
    def train_config(self) -> dict[str, Any]:
        """:class:`~surrogates.training.TrainConfig` fields of the whole-pool surrogate: the
        surrogate's ``train`` at the run's precision."""
        return {"precision": self.compute.precision, **self.surrogate.train}

    def training(self, options: dict[str, Any], **defaults: Any):
        """The :class:`~surrogates.training.TrainConfig` of a scorer's own trainings (one per
        candidate, or a fine-tuning): ``options`` over ``defaults``, with the setup's seed,
        device and precision."""
        from surrogates.training import TrainConfig

        return TrainConfig.from_dict(
            options, **defaults, seed=self.seed, device=self.device,
            precision=self.compute.precision,
        )  # fmt: skip

    def masked_options(self) -> dict[str, Any]:
        """The keyword arguments of a :class:`~placement.scorers.MaskedScorer` over these
        settings: objective, device and precision (make it inside ``runtime.using(setup.runtime)``
        for the cache of its pass sizes)."""
        return {"objective": self.objective, "device": self.device,
                "precision": self.compute.precision}  # fmt: skip

    def scoring_windows(self) -> Windows:
        """The validation windows as the scorer sees them: with ``data.draws`` error-model
        draws of ``data.sensors`` (seeded by the setup's seed), or as they are without sensors.

        Drawn once per setup: every scorer built from it (verification builds several) scores
        the same readings."""
        sensors, draws = self.data.sensors, self.data.draws
        if sensors is None:
            return self.val
        key = (repr(sensors), draws, self.seed, id(self.val))
        cached = self.__dict__.get("_scoring")
        if cached is None or cached[0] != key:
            cached = (key, self.val.with_errors(sensors, draws, self.seed))
            self.__dict__["_scoring"] = cached
        return cached[1]

    def train_surrogate(self, any_subset: bool | None = None) -> tuple[Any, dict[str, Any]]:
        """Train (or load from the cache) the whole-pool surrogate these settings describe;
        ``any_subset`` overrides the section's (the fine-tune scorer needs a supernet)."""
        from surrogates.training import train_surrogate

        s = self.surrogate
        return train_surrogate(
            s.architecture,
            self.train,
            self.val,
            size=s.size,
            any_subset=s.any_subset if any_subset is None else any_subset,
            surrogate_params=dict(s.network),
            train={**self.train_config, "device": self.device},
            seed=self.seed,
            cache_dir=self.compute.cache_dir,
            progress=self.compute.progress,
        )
