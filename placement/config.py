"""Typed run configurations: what a run is made of, validated in one place.

A run is a :class:`RunConfig` of seven sections, each a frozen dataclass whose fields are
documented on it and whose ``__post_init__`` checks every value that can be checked without
the data: a wrong value is refused with its field path and the fix
(``data.params.n_subjectz: unknown field; did you mean n_subjects?``) before anything is
synthesised, loaded or trained.  What needs the data (site names against the dataset's pool, k
against its size) is checked right after loading, before training
(:func:`placement.api.run`).

Plain mappings are accepted wherever a section is expected (:meth:`RunConfig.from_dict`,
``select_sensors(data={...})``) and validated the same way; unknown keys are never ignored.
A run file is TOML with one table per section (``imuopt config`` prints the defaults).

TOML has no null: a field whose value is ``None`` is left out of a written run file, and a
field left out takes its default.
"""

from __future__ import annotations

import difflib
import inspect
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import MISSING, asdict, dataclass, field, fields, is_dataclass, replace
from pathlib import Path
from typing import Any, ClassVar

from placement.core.errors import ConfigError, InputError
from placement.runtime import Runtime

#: TrainConfig fields another section owns: set there, not in ``surrogate.train``.
_TRAIN_OWNED = {
    "seed": "problem.seed",
    "device": "compute.device",
    "any_subset": "surrogate.any_subset",
    "threads": "compute.threads",
}


def unknown_field(path: str, key: str, known: Sequence[str]) -> ConfigError:
    close = difflib.get_close_matches(key, list(known), n=1)
    hint = f"did you mean {close[0]}?" if close else f"known: {', '.join(known) or 'none'}"
    return ConfigError(f"{path}.{key}" if path else key, f"unknown field; {hint}")


def _reraise(path: str, exc: Exception):
    """An existing check's message, prefixed by the field it concerns."""
    msg = exc.args[0] if exc.args else str(exc)
    raise ConfigError(path, str(msg)) from None


def _positive_int(path: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ConfigError(path, f"must be a positive integer; got {value!r}")


def _non_negative_int(path: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ConfigError(path, f"must be a non-negative integer; got {value!r}")


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _names(value: Any) -> bool:
    """Whether ``value`` is a list of names (not one string)."""
    return (
        isinstance(value, Sequence)
        and not isinstance(value, str)
        and all(isinstance(v, str) for v in value)
    )


def _choice(path: str, value: Any, choices: Sequence[str]) -> None:
    if value not in choices:
        raise ConfigError(path, f"must be one of {', '.join(choices)}; got {value!r}")


def _mapping(path: str, value: Any) -> dict[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise ConfigError(path, f"must be a table of named values; got {value!r}")
    return dict(value)


def _set(obj: Any, name: str, value: Any) -> None:
    object.__setattr__(obj, name, value)  # normalising a frozen dataclass's own field


def _check_against_signature(path: str, params: Mapping[str, Any], func, skip=()) -> None:
    """Refuse keys ``func`` does not take, and values whose type differs from the default's."""
    sig = inspect.signature(func)
    if any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values()):
        return
    known = [
        n
        for n, p in sig.parameters.items()
        if n not in skip and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
    ]
    for key, value in params.items():
        if key not in known:
            raise unknown_field(path, key, known)
        default = sig.parameters[key].default
        _like_default(f"{path}.{key}", value, default)


def _like_default(path: str, value: Any, default: Any) -> None:
    """A value of the default's kind (an int where the default is an int, ...)."""
    if default is inspect.Parameter.empty or default is None or value is None:
        return
    if isinstance(default, bool):
        ok, kind = isinstance(value, bool), "true or false"
    elif isinstance(default, int):
        ok, kind = isinstance(value, int) and not isinstance(value, bool), "an integer"
    elif isinstance(default, float):
        ok, kind = _is_number(value), "a number"
    elif isinstance(default, str):
        ok, kind = isinstance(value, str), "a string"
    else:
        return
    if not ok:
        raise ConfigError(path, f"must be {kind} (the default is {default!r}); got {value!r}")


@dataclass(frozen=True)
class DataConfig:
    """Where the motion comes from and how it is cut into windows.

    Parameters
    ----------
    source : str or PoseDataset
        ``"synthetic"`` (the built-in activities), ``"amass:PATH"``, ``"dip:PATH"``,
        ``"totalcapture:PATH"``, ``"deepmimic"``, another registered source, or a
        :class:`~placement.data.datasets.PoseDataset` of your own (API only).
    params : dict
        Keyword arguments of the source's loader (``{"n_subjects": 4}`` for the synthetic
        data; see ``docs/data.md``).
    body : str
        ``"skeleton"`` (the built-in body) or ``"smpl:PATH"`` (an SMPL model file, for AMASS).
    window, stride : int
        Window length and stride in frames (60 Hz).
    val_stride : int, optional
        Frames between the starts of the validation windows, which the search scores every
        candidate on and training stops early by.  Default: the window length, so that each
        validation frame is scored once (windows half-overlapping, as the training ones are,
        would score each twice for the same answer at twice the cost).
    split : (float, float)
        Fractions of subjects held out for validation and test, when the source prescribes
        no split of its own; they sum to less than 1 (the rest trains).
    split_by : {"subject", "time"}
        Hold out whole subjects (default), or split every recording in time (its first
        frames train, its last ones test): for captures of one subject, whose errors then
        measure new motion of the same person.
    normalization : {"global", "root_relative"}
        Input features: the paper's global frame, or TransPose's relative to the pelvis
        sensor (every placement then holds the pelvis).
    sensors : str or dict, optional
        Score on real sensors' readings: a profile (``"xsens"``, ``"watch"``,
        ``"phone_pocket"``, ``"earbud"``), ``"xsens,left_wrist=watch"`` per site, or
        :class:`~placement.body.sensor_errors.ErrorModel` fields.  ``None``: ideal signals.
    draws : int
        Error-model draws of the validation windows (needs ``sensors``).
    window_store : str, optional
        A scratch folder for the windows' frames: training streams memory-mapped batches, and
        jobs on other processes or machines read the frames from it (a folder they all see).
    """

    SECTION: ClassVar[str] = "data"

    source: Any = "synthetic"
    params: dict[str, Any] = field(default_factory=dict)
    body: str = "skeleton"
    window: int = 64
    stride: int = 32
    split: tuple[float, float] = (0.2, 0.2)
    split_by: str = "subject"
    val_stride: int | None = None
    normalization: str = "global"
    sensors: Any = None
    draws: int = 1
    window_store: str | None = None

    def __post_init__(self) -> None:
        from placement.data.datasets import PoseDataset

        _set(self, "params", _mapping("data.params", self.params))
        if isinstance(self.source, PoseDataset):
            if self.params:
                raise ConfigError("data.params", "a dataset passed as a PoseDataset takes none")
        else:
            self._check_source()
        self._check_body()
        _positive_int("data.window", self.window)
        _positive_int("data.stride", self.stride)
        if self.val_stride is not None:
            _positive_int("data.val_stride", self.val_stride)
        self._check_split()
        _choice("data.split_by", self.split_by, ("subject", "time"))
        _choice("data.normalization", self.normalization, ("global", "root_relative"))
        if self.sensors is not None:
            from placement.body.sensor_profiles import check_sensor_spec

            try:
                check_sensor_spec(self.sensors)
            except (InputError, KeyError, TypeError) as exc:
                _reraise("data.sensors", exc)
        _positive_int("data.draws", self.draws)
        if self.draws > 1 and self.sensors is None:
            raise ConfigError(
                "data.draws",
                f"{self.draws} draws of sensor errors need data.sensors (--sensors PROFILE); "
                f"name the sensors or drop the draws",
            )
        if self.window_store is not None:
            store = Path(self.window_store)
            if store.exists() and not store.is_dir():
                raise ConfigError(
                    "data.window_store", f"{str(store)!r} is a file; name a folder for the windows"
                )
            _set(self, "window_store", str(store))

    @property
    def validation_stride(self) -> int:
        """Frames between the starts of the validation windows: ``val_stride``, else the
        window length."""
        return self.val_stride or self.window

    def _check_source(self) -> None:
        from placement.data.sources import dataset_source

        if not isinstance(self.source, str):
            raise ConfigError(
                "data.source", f"must be a dataset spec or a PoseDataset; got {self.source!r}"
            )
        try:
            loader, path = dataset_source(self.source)
        except InputError as exc:
            _reraise("data.source", exc)
        if path and not Path(path).exists():
            raise ConfigError(
                "data.source", f"{path!r} does not exist; point {self.source!r} at your copy"
            )
        skip = ("seed", "body", "progress") + ((next(iter(inspect.signature(loader).parameters)),)
                                               if path else ())  # fmt: skip
        params = dict(self.params)
        params.pop("pool", None)  # a synthesised pool name: checked by SearchProblem
        if not isinstance(params.pop("progress", False), bool):  # the loader's own bars
            raise ConfigError("data.params.progress", "must be true or false")
        _check_against_signature("data.params", params, loader, skip=skip)

    def _check_body(self) -> None:
        if self.body in (None, "", "skeleton"):
            _set(self, "body", "skeleton")
            return
        if not isinstance(self.body, str):
            raise ConfigError("data.body", f"must be 'skeleton' or 'smpl:PATH'; got {self.body!r}")
        from placement.core import registry

        kind, _, path = self.body.partition(":")
        path = os.path.expanduser(path) if path else path
        if kind not in registry.names("body"):
            raise ConfigError(
                "data.body",
                f"unknown body {self.body!r}; registered: {', '.join(registry.names('body'))} "
                f"(e.g. 'skeleton' or 'smpl:PATH')",
            )
        if path and not Path(path).exists():
            raise ConfigError(
                "data.body",
                f"no SMPL model at {path!r}: download SMPL_NEUTRAL.pkl from smpl.is.tue.mpg.de "
                f"(registration needed), convert it with `imuopt convert-smpl`, and give its path",
            )
        if not self._source_takes_body():
            name = self.source if isinstance(self.source, str) else "a PoseDataset"
            raise ConfigError(
                "data.body",
                f"{self.body!r} is only used by datasets synthesised on a body model "
                f"(amass:PATH); {name} does not use it: drop --body or choose such a dataset",
            )

    def _source_takes_body(self) -> bool:
        """Whether the source synthesises on a body model (its loader takes ``body``)."""
        if not isinstance(self.source, str):
            return False
        from placement.data.sources import dataset_source

        return "body" in inspect.signature(dataset_source(self.source)[0]).parameters

    def _check_split(self) -> None:
        split = self.split
        if (
            isinstance(split, (str, Mapping))
            or not isinstance(split, Sequence)
            or len(split) != 2
            or not all(_is_number(f) for f in split)
        ):
            raise ConfigError(
                "data.split", f"must be two fractions (validation, test); got {split!r}"
            )
        val, test = (float(f) for f in split)
        if not (0 <= val < 1 and 0 <= test < 1):
            raise ConfigError("data.split", f"each fraction lies in [0, 1); got {val}, {test}")
        if val + test >= 1:
            raise ConfigError(
                "data.split",
                f"the validation and test fractions sum to {val + test:g}; they must sum to less "
                f"than 1 (the rest of the subjects trains)",
            )
        _set(self, "split", (val, test))


@dataclass(frozen=True)
class SurrogateConfig:
    """The pose model that reads any subset of the pool, and its training.

    Parameters
    ----------
    architecture : str
        A registered surrogate: ``"transformer"`` or ``"birnn"`` (the paper's two).
    size : str
        A preset: ``"small"`` (trains on 2 CPU cores in about a minute) or ``"paper"``.
    any_subset : bool
        Train with random site masks, so masking any subset stays in distribution.
    network : dict
        Overrides of the preset's hyper-parameters (``{"layers": 1}``; names per
        architecture in ``docs/strategies.md``).
    train : dict
        :class:`surrogates.training.TrainConfig` fields of its training (``epochs`` 12,
        ``batch_size`` 32, ``lr`` 2e-3, ``schedule``, ``patience`` 3, ``sensors``,
        ``precision``); the seed, device and threads come from ``problem.seed`` and the
        ``compute`` section.
    """

    SECTION: ClassVar[str] = "surrogate"

    architecture: str = "transformer"
    size: str = "small"
    any_subset: bool = False
    network: dict[str, Any] = field(default_factory=dict)
    train: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        from placement.core import registry

        if not isinstance(self.architecture, str) or self.architecture not in registry.names(
            "surrogate"
        ):
            raise ConfigError(
                "surrogate.architecture",
                f"unknown surrogate {self.architecture!r}; registered: "
                f"{', '.join(registry.names('surrogate'))}",
            )
        cls = registry.load("surrogate", self.architecture)
        if self.size not in cls.PRESETS:
            _choice("surrogate.size", self.size, tuple(cls.PRESETS))
        if not isinstance(self.any_subset, bool):
            raise ConfigError(
                "surrogate.any_subset", f"must be true or false; got {self.any_subset!r}"
            )
        _set(self, "network", _mapping("surrogate.network", self.network))
        self._check_network(cls)
        train = _mapping("surrogate.train", self.train)
        _set(self, "train", train)
        self._check_train(train)

    def _check_network(self, cls) -> None:
        import torch

        preset = cls.PRESETS[self.size]
        for key, value in self.network.items():
            if key not in preset:
                raise unknown_field("surrogate.network", key, sorted(preset))
            default = preset[key]
            path = f"surrogate.network.{key}"
            if isinstance(default, int) and not isinstance(default, bool):
                _positive_int(path, value)
            elif isinstance(default, float) and not (_is_number(value) and 0 <= value < 1):
                raise ConfigError(path, f"must be a fraction in [0, 1); got {value!r}")
        try:  # the layers themselves refuse what the types allow (heads not dividing d_model)
            with torch.device("meta"):
                cls(1, size=self.size, **self.network)
        except Exception as exc:  # noqa: BLE001 - any refusal by torch's layers is the user's
            raise ConfigError(
                "surrogate.network",
                f"{self.architecture} cannot be built with {self.network}: {exc}",
            ) from None

    @staticmethod
    def _check_train(train: Mapping[str, Any]) -> None:
        from surrogates.training import TrainConfig

        known = [n for n in TrainConfig.__dataclass_fields__ if n not in _TRAIN_OWNED]
        for key in train:
            if key in _TRAIN_OWNED:
                raise ConfigError(f"surrogate.train.{key}", f"set it as {_TRAIN_OWNED[key]}")
            if key not in known:
                raise unknown_field("surrogate.train", key, known)
        _check_train_values("surrogate.train", train)


def _check_train_values(path: str, train: Mapping[str, Any]) -> None:
    """TrainConfig's own checks, with the failing field named."""
    from surrogates.training import TrainConfig

    for key, value in train.items():
        default = TrainConfig.__dataclass_fields__[key].default
        _like_default(f"{path}.{key}", value, default)
        try:
            TrainConfig.from_dict({key: value}, device="cpu")
        except InputError as exc:
            _reraise(f"{path}.{key}", exc)


@dataclass(frozen=True)
class ScorerConfig:
    """How a candidate placement is scored.

    Parameters
    ----------
    kind : str
        A registered scorer: ``"masked"`` (the whole-pool surrogate with absent sites
        zeroed; cheap), ``"retrain"`` (a surrogate trained per candidate; the ground truth,
        slow) or ``"finetune"``.
    objective : str
        The metric minimised (``loc_rot_err``, ``global_rot_err``, ``sip_err``, ``ang_err``,
        ``pos_err``), or a robust form: ``cvar:METRIC``, ``drop_mean:METRIC``,
        ``drop_worst:METRIC``.
    options : dict
        Options of the scorer: for ``masked`` its ``batch_size``; for ``retrain`` and
        ``finetune`` each candidate's TrainConfig fields (``epochs``, ...) and, for
        ``retrain``, ``n_jobs``.
    """

    SECTION: ClassVar[str] = "scorer"

    kind: str = "masked"
    objective: str = "loc_rot_err"
    options: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        from placement.core import registry
        from placement.core.metric_names import check_objective

        if not isinstance(self.kind, str) or self.kind not in registry.names("scorer"):
            raise ConfigError(
                "scorer.kind",
                f"unknown scorer {self.kind!r}; registered: {', '.join(registry.names('scorer'))}",
            )
        if not isinstance(self.objective, str):
            raise ConfigError("scorer.objective", f"must be a metric name; got {self.objective!r}")
        cls = registry.load("scorer", self.kind)
        try:
            check_objective(self.objective, getattr(cls, "robust", frozenset()))
        except InputError as exc:
            _reraise("scorer.objective", exc)
        options = _mapping("scorer.options", self.options)
        _set(self, "options", options)
        self._check_options(cls, options)

    def _check_options(self, cls, options: Mapping[str, Any]) -> None:
        from surrogates.training import TrainConfig

        sig = inspect.signature(cls.from_setup)
        named = {
            n: p
            for n, p in list(sig.parameters.items())[1:]
            if p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL) and n != "holdout"
        }
        takes_train = any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values())
        train_fields = [n for n in TrainConfig.__dataclass_fields__ if n not in _TRAIN_OWNED]
        known = list(named) + (train_fields if takes_train else [])
        train = {}
        for key, value in options.items():
            if key in named:
                _like_default(f"scorer.options.{key}", value, named[key].default)
                if key in ("n_jobs", "batch_size"):
                    _positive_int(f"scorer.options.{key}", value)
            elif takes_train and key in TrainConfig.__dataclass_fields__:
                if key in _TRAIN_OWNED:
                    raise ConfigError(f"scorer.options.{key}", f"set it as {_TRAIN_OWNED[key]}")
                train[key] = value
            else:
                raise unknown_field("scorer.options", key, known)
        _check_train_values("scorer.options", train)


@dataclass(frozen=True)
class SearchProblem:
    """What is searched for: how many sensors, among which sites, under which rules.

    Parameters
    ----------
    k : int
        Number of sensors.
    pool : list of str or str, optional
        Candidate sites (a subset of the dataset's; all by default), or a pool the data
        synthesises: ``"surface:N"`` (N of the built-in body's 480 surface sites),
        ``"surface"``, ``"vertices:N"`` (SMPL mesh vertices; AMASS with an SMPL body),
        ``"joints"``.
    constraints : dict
        :class:`~placement.core.constraints.Constraints` fields: ``required``,
        ``forbidden``, ``groups``, ``site_cost``, ``max_cost``.
    zones : list of str, optional
        Wearability zones (``wrist``, ``pocket``, ``head``, ``shoe``, ...; ``left_``/``right_``
        for one side): only sites in them, at most one sensor per zone.
    budget : dict
        ``evaluations`` and/or ``seconds`` the search may spend.
    seed : int
        Seeds data synthesis, the split, training and the search.
    references : list of str
        Named placements scored beside the choice (``"dip6"``; ``"all"``: the whole pool).
    """

    SECTION: ClassVar[str] = "problem"

    k: int = 6
    pool: Any = None
    constraints: dict[str, Any] = field(default_factory=dict)
    zones: Any = None
    budget: dict[str, Any] = field(default_factory=dict)
    seed: int = 0
    references: tuple[str, ...] = ("dip6", "all")

    def __post_init__(self) -> None:
        from placement.core.constraints import Constraints
        from strategies.base import Budget

        _positive_int("problem.k", self.k)
        _non_negative_int("problem.seed", self.seed)
        self._check_pool()
        constraints = self.constraints
        if isinstance(constraints, Constraints):
            constraints = constraints.to_dict()
        constraints = _mapping("problem.constraints", constraints)
        try:
            required = Constraints.from_dict(constraints).required
        except InputError as exc:
            _reraise("problem.constraints", exc)
        if len(required) > self.k:
            raise ConfigError(
                "problem.constraints.required",
                f"{len(required)} required sites do not fit in k={self.k}; raise k or drop some "
                f"of {sorted(required)}",
            )
        _set(self, "constraints", constraints)
        self._check_zones()
        budget = self.budget
        if isinstance(budget, Budget):
            budget = {k: v for k, v in asdict(budget).items() if v is not None}
        budget = _mapping("problem.budget", budget)
        for key in budget:
            if key not in Budget.__dataclass_fields__:
                raise unknown_field("problem.budget", key, list(Budget.__dataclass_fields__))
        try:
            Budget(**budget)
        except InputError as exc:
            _reraise("problem.budget", exc)
        _set(self, "budget", budget)
        refs = self.references
        if not _names(refs):
            raise ConfigError("problem.references", f"must be a list of names; got {refs!r}")
        _set(self, "references", tuple(refs))

    def _check_pool(self) -> None:
        pool = self.pool
        if isinstance(pool, Sequence) and not isinstance(pool, str) and len(pool) == 1:
            if isinstance(pool[0], str) and pool[0].split(":")[0] in _POOL_KINDS:
                pool = pool[0]  # --pool surface:100
        if pool is None:
            return
        if isinstance(pool, str):
            name, _, count = pool.partition(":")
            if name not in _POOL_KINDS:
                raise ConfigError(
                    "problem.pool",
                    f"unknown pool {pool!r}: give site names, or 'joints', 'surface', "
                    f"'surface:N' or 'vertices:N'",
                )
            if name == "vertices":
                if not (count.isdigit() and int(count) > 0):
                    raise ConfigError("problem.pool", f"use 'vertices:N' with N >= 1; got {pool!r}")
            else:
                from placement.body.pools import pool_from_spec

                try:
                    pool_from_spec(pool)
                except InputError as exc:
                    _reraise("problem.pool", exc)
            _set(self, "pool", pool)
            return
        if not isinstance(pool, Sequence) or not all(isinstance(s, str) for s in pool):
            raise ConfigError("problem.pool", f"must be a list of site names; got {pool!r}")
        if not pool:
            raise ConfigError("problem.pool", "is empty; name at least k sites, or drop it")
        dup = sorted({s for s in pool if list(pool).count(s) > 1})
        if dup:
            raise ConfigError("problem.pool", f"duplicate sites {dup}; name each site once")
        if self.k > len(pool):
            raise ConfigError(
                "problem.k", f"k={self.k} is more than the {len(pool)} sites of problem.pool"
            )
        _set(self, "pool", list(pool))

    def _check_zones(self) -> None:
        zones = self.zones
        if zones is None:
            return
        if isinstance(zones, str):
            zones = [z.strip() for z in zones.split(",")]
        if not isinstance(zones, Sequence) or not all(isinstance(z, str) for z in zones):
            raise ConfigError("problem.zones", f"must be a list of zone names; got {zones!r}")
        zones = [z.strip() for z in zones if z.strip()]
        from placement.body.pools import ZONES, known_zone

        if not zones:
            raise ConfigError(
                "problem.zones", f"names no zone; name at least one of {', '.join(ZONES)}"
            )
        for z in zones:
            if not known_zone(z):
                close = difflib.get_close_matches(z, list(ZONES), n=1)
                hint = f"; did you mean {close[0]}?" if close else ""
                raise ConfigError(
                    "problem.zones",
                    f"unknown zone {z!r}{hint} (zones: {', '.join(ZONES)}, or left_/right_ for "
                    f"one side)",
                )
        _set(self, "zones", zones)

    @property
    def synthesised_pool(self) -> str | None:
        """The pool name the data must synthesise (``"surface:100"``), or ``None``."""
        return self.pool if isinstance(self.pool, str) else None


_POOL_KINDS = ("surface", "joints", "vertices")


@dataclass(frozen=True)
class StrategyConfig:
    """The search strategy.

    Parameters
    ----------
    name : str
        A registered strategy (``imuopt strategies`` lists them).
    params : dict
        Its constructor arguments (``{"n_trials": 100}`` for optuna), and ``refine``
        (``"swap"``) to end any strategy with the swap refinement
        (:class:`strategies.refine.Refined`).
    """

    SECTION: ClassVar[str] = "strategy"

    name: str = "forward"
    params: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        from placement.core import registry

        if not isinstance(self.name, str) or self.name not in registry.names("strategy"):
            names = registry.names("strategy")
            close = difflib.get_close_matches(str(self.name), names, n=1)
            hint = f"did you mean {close[0]}? " if close else ""
            raise ConfigError(
                "strategy.name",
                f"unknown strategy {self.name!r}; {hint}registered: {', '.join(names)}",
            )
        _set(self, "params", _mapping("strategy.params", self.params))
        self.build()

    def build(self):
        """A fresh strategy instance with these parameters."""
        from placement.core import registry
        from strategies.refine import build_strategy

        cls = registry.load("strategy", self.name)
        known = [*cls._get_param_names(), "refine"]
        for key in self.params:
            if key not in known:
                raise unknown_field("strategy.params", key, known)
        try:
            return build_strategy(cls, self.params)
        except (InputError, TypeError) as exc:
            _reraise("strategy.params", exc)


@dataclass(frozen=True)
class ComputeConfig:
    """Where and how the run computes: device, precision, threads, cache, progress bars.

    Parameters
    ----------
    device : str
        ``"auto"`` (CUDA, then Apple MPS, else the CPU) or a torch device (``"cpu"``,
        ``"cuda:1"``).
    precision : {"fp32", "bf16", "fp16"}
        Precision of training (autocast) and scoring; ``fp16`` needs a GPU.
    threads : int, "auto" or "free", optional
        torch CPU threads for the whole run.  ``None`` or ``"auto"``: ``$IMUOPT_THREADS``, else
        every usable core (the same count on every run, so the same result whatever the load);
        ``"free"``: the cores free when the run starts (faster on a busy machine; the trained
        surrogate then depends on the load).  The count used joins the surrogate's cache key
        and is recorded in the selection (docs/reproducibility.md).
    cache_dir : str, optional
        Trained-model cache (``None``: ``$IMUOPT_CACHE`` or ``~/.cache/imuoptimize``; ``""``:
        none).
    progress : bool
        Progress bars.
    executor : str
        Where batches of independent trainings run (a verification's retrains, the retrain
        scorer's candidates): ``"local"`` (worker processes here), ``"dask://HOST:PORT"`` (a
        Dask scheduler) or ``"submitit:FOLDER"`` (Slurm; docs/howto/cluster.md).
    """

    SECTION: ClassVar[str] = "compute"

    device: str = "auto"
    precision: str = "fp32"
    threads: Any = None
    cache_dir: str | None = None
    progress: bool = True
    executor: str = "local"

    def __post_init__(self) -> None:
        # the spelling only: whether this machine has the device, runs the precision and can
        # write the cache is asked by resolve(), so a run file for another machine builds here
        from placement.compute import check_device, check_threads

        try:
            check_device(self.device)
        except InputError as exc:
            _reraise("compute.device", exc)
        _choice("compute.precision", self.precision, ("fp32", "bf16", "fp16"))
        if self.threads is not None:
            try:
                check_threads(self.threads)
            except InputError as exc:
                _reraise("compute.threads", exc)
        if self.cache_dir is not None:
            _set(self, "cache_dir", str(self.cache_dir))
        if not isinstance(self.progress, bool):
            raise ConfigError("compute.progress", f"must be true or false; got {self.progress!r}")
        from placement.executors import check_executor

        try:
            check_executor(self.executor)
        except InputError as exc:
            _reraise("compute.executor", exc)

    def resolve(self) -> Runtime:
        """The runtime these settings give on this machine: the device resolved (``"auto"``:
        CUDA, then MPS, else the CPU), the precision checked against it, the cache folder
        checked; called where a run starts, before any data.

        Raises
        ------
        ConfigError
            Naming ``compute.device``, ``compute.precision`` or ``compute.cache_dir``: a
            device this machine lacks, fp16 on a CPU, a cache path that is not a folder.
        """
        from placement.compute import resolve_device
        from placement.core.cache import resolve_cache_dir

        try:
            resolve_device(self.device)
        except InputError as exc:
            _reraise("compute.device", exc)
        try:
            rt = Runtime.resolve(self.device, self.precision)
        except InputError as exc:
            _reraise("compute.precision", exc)
        try:
            resolve_cache_dir(self.cache_dir)
        except InputError as exc:
            _reraise("compute.cache_dir", exc)
        return replace(rt, progress=self.progress)


def _verify_section(value: Any, references: Sequence[str]):
    """A :class:`~placement.verify.VerifyConfig` from ``N``, a mapping or itself (None: none)."""
    from placement.verify import VerifyConfig

    if value is None or value is False:
        return None
    if isinstance(value, VerifyConfig):
        return value
    if isinstance(value, bool) or isinstance(value, int):
        value = {"n": value}
    value = _mapping("verify", value)
    for key in value:
        if key not in VerifyConfig.__dataclass_fields__:
            raise unknown_field("verify", key, list(VerifyConfig.__dataclass_fields__))
    value.setdefault("references", tuple(references))
    for key in ("seeds", "references"):
        if isinstance(value.get(key), list):
            value[key] = tuple(value[key])  # TOML and JSON give lists
    try:
        return VerifyConfig(**value)
    except ConfigError:
        raise
    except InputError as exc:
        _reraise("verify", exc)


#: Sections of a run, in the order a run file lists them.
SECTIONS: dict[str, type] = {
    "data": DataConfig,
    "surrogate": SurrogateConfig,
    "scorer": ScorerConfig,
    "problem": SearchProblem,
    "strategy": StrategyConfig,
    "compute": ComputeConfig,
}


def section(cls: type, value: Any, shorthand: str | None = None):
    """A section from itself, ``None`` (its defaults), a mapping of its fields, or another
    value for its ``shorthand`` field (``surrogate="birnn"``, ``data=my_dataset``)."""
    path = cls.SECTION
    if isinstance(value, cls):
        return value
    if value is None:
        return cls()
    if shorthand is not None and not isinstance(value, Mapping):
        return cls(**{shorthand: value})  # "birnn", "amass:PATH", a PoseDataset
    if not isinstance(value, Mapping):
        raise ConfigError(path, f"must be a {cls.__name__} or a table of its fields; got {value!r}")
    known = [f.name for f in fields(cls)]
    for key in value:
        if key not in known:
            raise unknown_field(path, key, known)
    return cls(**dict(value))


@dataclass(frozen=True)
class RunConfig:
    """One run of ``imuopt select``: every setting that decides its result.

    Parameters
    ----------
    data : DataConfig
    surrogate : SurrogateConfig
    scorer : ScorerConfig
    problem : SearchProblem
    strategy : StrategyConfig or Strategy
        A registered name with parameters, or a strategy instance (API only; recorded by
        its name and parameters).
    verify : VerifyConfig, optional
        Verification by retraining (:mod:`placement.verify`); ``None``: none.
    nested : bool
        Also build the upgrade path 1..k (:func:`placement.nested.nested_path`).
    surrogates : int
        Surrogates the search is repeated on (1: only the run's own).  With N > 1, N - 1 more
        are trained with the seeds after the run's, on the same windows, and each site's share
        of the chosen and near-best placements over all N is reported
        (:func:`placement.near_best.surrogate_sensitivity`).
    compute : ComputeConfig
    """

    data: DataConfig = field(default_factory=DataConfig)
    surrogate: SurrogateConfig = field(default_factory=SurrogateConfig)
    scorer: ScorerConfig = field(default_factory=ScorerConfig)
    problem: SearchProblem = field(default_factory=SearchProblem)
    strategy: Any = field(default_factory=StrategyConfig)
    verify: Any = None
    nested: bool = False
    surrogates: int = 1
    compute: ComputeConfig = field(default_factory=ComputeConfig)

    def __post_init__(self) -> None:
        from strategies.base import Strategy

        _set(self, "data", section(DataConfig, self.data, "source"))
        _set(self, "surrogate", section(SurrogateConfig, self.surrogate, "architecture"))
        _set(self, "scorer", section(ScorerConfig, self.scorer, "kind"))
        _set(self, "problem", section(SearchProblem, self.problem))
        if not isinstance(self.strategy, Strategy):
            _set(self, "strategy", section(StrategyConfig, self.strategy, "name"))
        _set(self, "compute", section(ComputeConfig, self.compute))
        _set(self, "verify", _verify_section(self.verify, self.problem.references))
        if not isinstance(self.nested, bool):
            raise ConfigError("nested", f"must be true or false; got {self.nested!r}")
        n = self.surrogates
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ConfigError("surrogates", f"must be an integer >= 1; got {n!r}")
        self._check_together()

    def _check_together(self) -> None:
        """What no single section can decide alone."""
        from placement.core import registry

        strategy = self.strategy_instance()
        scorer_cls = registry.load("scorer", self.scorer.kind)
        if not issubclass(scorer_cls, strategy.requires):
            raise ConfigError(
                "scorer.kind",
                f"the {strategy.name} strategy needs a {strategy.requires.__name__}; the "
                f"{self.scorer.kind!r} scorer is not one: use kind = 'masked'",
            )
        pool = self.problem.synthesised_pool
        source = self.data.source
        if pool is not None:
            kind = source.partition(":")[0] if isinstance(source, str) else ""
            if kind not in ("synthetic", "amass"):
                raise ConfigError(
                    "problem.pool",
                    f"pool {pool!r} is synthesised: it works with the synthetic and AMASS "
                    f"datasets (give a dataset's own site names as the pool otherwise)",
                )
            if pool.startswith("vertices") and not self.data.body.startswith("smpl:"):
                raise ConfigError(
                    "problem.pool",
                    f"pool {pool!r} takes vertices of an SMPL mesh: give the body model with "
                    f"--body smpl:PATH (data.body) and an AMASS dataset",
                )
        if self.surrogates > 1 and self.scorer.kind != "masked":
            raise ConfigError(
                "surrogates",
                f"repeating the search on other surrogates needs the masked scorer (it scores "
                f"with one trained surrogate); the {self.scorer.kind!r} scorer trains its own: "
                f"use scorer.kind = 'masked' or surrogates = 1",
            )
        if self.verify is not None and self.data.split[1] <= 0:
            raise ConfigError(
                "data.split",
                "verification compares placements on held-out test subjects: give the test "
                "split a share (split = [val, test] with test > 0, --set data.split=[0.2,0.2])",
            )

    def strategy_instance(self):
        """A fresh strategy (a copy of the instance given, or one built from its config)."""
        from sklearn.base import clone

        from strategies.base import Strategy

        if isinstance(self.strategy, Strategy):
            return clone(self.strategy)
        return self.strategy.build()

    @property
    def strategy_name(self) -> str:
        return self.strategy.name

    @classmethod
    def from_dict(cls, d: Mapping[str, Any] | None) -> RunConfig:
        """From a mapping of sections (a parsed run file); unknown sections are refused."""
        d = _mapping("run", d)
        known = [f.name for f in fields(cls)]
        for key in d:
            if key not in known:
                raise unknown_field("", key, known)
        return cls(**d)

    def to_dict(self) -> dict[str, Any]:
        """Every field, resolved, as plain values (JSON- and TOML-friendly but for ``None``)."""
        from strategies.base import Strategy

        out: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "strategy" and isinstance(value, Strategy):
                # an instance, registered or not, is recorded by its name and parameters
                value = {"name": value.name, "params": value.recorded_params()}
            if is_dataclass(value):
                value = _plain(value)
                if f.name == "data" and not isinstance(self.data.source, str):
                    value["source"] = getattr(self.data.source, "name", "dataset")
            out[f.name] = value
        return out

    def replace(self, **changes: Any) -> RunConfig:
        return replace(self, **changes)


def _plain(obj: Any) -> Any:
    if is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: _plain(getattr(obj, f.name)) for f in fields(obj)}
    if isinstance(obj, Mapping):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    return obj


def field_docs(cls: type) -> dict[str, str]:
    """Each field's description, from the numpydoc ``Parameters`` section of ``cls``."""
    doc = inspect.getdoc(cls) or ""
    lines = doc.split("Parameters\n----------\n", 1)[-1].splitlines()
    out: dict[str, str] = {}
    names: list[str] = []
    for line in lines:
        if line and not line.startswith(" "):
            names = [n.strip() for n in line.split(":")[0].split(",")]
            for n in names:
                out[n] = ""
        elif line.strip() and names:
            for n in names:
                out[n] = (out[n] + " " + line.strip()).strip()
    return out


def defaults_of(cls: type) -> dict[str, Any]:
    """The default of every field of a section."""
    out = {}
    for f in fields(cls):
        out[f.name] = f.default_factory() if f.default is MISSING else f.default
    return out
