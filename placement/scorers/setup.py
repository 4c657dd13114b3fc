"""The earlier scorer contract, kept for plug-ins written to it: ``from_setup(setup,
**options)`` with a :class:`ScorerSetup` holding the windows, the sections and the seed.

Scorers are now built from the sections in the runtime in force
(:mod:`placement.scorers.build`); the earlier contract still works, with a
:class:`DeprecationWarning`."""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Any

from placement import runtime
from placement.data.windows import Windows
from placement.runtime import Runtime
from placement.scorers import build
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
    """What a scorer plug-in's ``from_setup`` was handed before scorers were built from the
    sections (:func:`placement.scorers.kinds.build_scorer`); making one warns.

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
    Its methods are :mod:`placement.scorers.build`'s functions inside :attr:`runtime`.  The
    flat attributes of earlier versions (``setup.arch``, ``setup.objective``,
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

    def __post_init__(self) -> None:
        warnings.warn(
            "ScorerSetup is deprecated: a scorer is built from the sections in the runtime in "
            "force, cls.from_sections(train, val, data=, surrogate=, scorer=) or "
            "placement.scorers.kinds.build_scorer (placement.runtime: device, cache, seeds)",
            DeprecationWarning,
            stacklevel=3,
        )

    @classmethod
    def in_runtime(cls, train, val, data, surrogate, scorer, rt: Runtime) -> ScorerSetup:
        """The setup of an earlier plug-in built in the runtime ``rt``: its compute section
        and seed are the runtime's."""
        compute = ComputeConfig(
            device=str(rt.device), precision=rt.precision, threads=rt.threads,
            cache_dir=rt.cache_dir, progress=rt.progress, executor=rt.executor,
        )  # fmt: skip
        return cls(train, val, data, surrogate, scorer, compute, rt.seeds.seed)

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
        """The compute section resolved on this machine, with the seed's streams (once per
        section)."""
        cached = self.__dict__.get("_runtime")
        if cached is None or cached[0] != (self.compute, self.seed):
            cached = ((self.compute, self.seed), self.compute.resolve(seed=self.seed))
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
        """:func:`placement.scorers.build.own_training` in this setup's runtime."""
        with runtime.using(self.runtime):
            return build.own_training(options, **defaults)

    def masked_options(self) -> dict[str, Any]:
        """The keyword arguments of a :class:`~placement.scorers.MaskedScorer` over these
        settings: objective, device and precision."""
        return {"objective": self.objective, "device": self.device,
                "precision": self.compute.precision}  # fmt: skip

    def scoring_windows(self) -> Windows:
        """:func:`placement.scorers.build.scoring_windows` in this setup's runtime."""
        with runtime.using(self.runtime):
            return build.scoring_windows(self.val, self.data)

    def train_surrogate(self, any_subset: bool | None = None) -> tuple[Any, dict[str, Any]]:
        """:func:`placement.scorers.build.whole_pool_surrogate` in this setup's runtime."""
        with runtime.using(self.runtime):
            return build.whole_pool_surrogate(
                self.surrogate, self.train, self.val, any_subset=any_subset
            )


class FromSetup:
    """The earlier ``from_setup`` builder on a scorer that has ``from_sections``."""

    @classmethod
    def from_setup(cls, setup: ScorerSetup, **options: Any):
        """``from_sections`` on the setup's windows and sections, in its runtime
        (deprecated)."""
        warnings.warn(
            f"{cls.__name__}.from_setup(setup) is {cls.__name__}.from_sections(train, val, "
            f"data=, surrogate=, scorer=) in the runtime in force (placement.runtime)",
            DeprecationWarning,
            stacklevel=2,
        )
        with runtime.using(setup.runtime):
            return cls.from_sections(
                setup.train, setup.val, data=setup.data, surrogate=setup.surrogate,
                scorer=setup.scorer, **options,
            )  # fmt: skip
