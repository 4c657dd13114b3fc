"""The run's sections that the layers below a run receive: the data, the surrogate, the scorer,
where the run computes, and the budgets of a verification.

Each is a frozen dataclass whose fields are documented on it and whose ``__post_init__``
checks every value that can be checked without the data, refusing a wrong one with its field
path and the fix (``data.params.n_subjectz: unknown field; did you mean n_subjects?``).
:mod:`placement.run.config` composes them, with the search problem and the strategy, into a
:class:`~placement.run.config.RunConfig`, and re-exports them; they live here, below the
scorers and the evaluations, so that a scorer is built from them
(:mod:`placement.scorers.build`) and a verification reads its budgets.
"""

from __future__ import annotations

import difflib
import inspect
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, ClassVar

from placement.core.errors import ConfigError, InputError
from placement.runtime import Runtime, Seeds

__all__ = ["ComputeConfig", "DataConfig", "ScorerConfig", "SurrogateConfig", "VerifyConfig"]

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
            _set(self, "window_store", str(Path(self.window_store)))

    def resolve(self) -> None:
        """Check the section against this machine, where a run starts, before any data: the
        files it names exist (the source's path, the SMPL model), and the window store is a
        folder.  Building the section checks only its spelling, so a run file for another
        machine builds here.

        Raises
        ------
        ConfigError
            Naming ``data.source``, ``data.body`` or ``data.window_store``, and the fix.
        """
        if isinstance(self.source, str):
            from placement.data.sources import dataset_source

            _, path = dataset_source(self.source)
            if path and not Path(path).exists():
                raise ConfigError(
                    "data.source", f"{path!r} does not exist; point {self.source!r} at your copy"
                )
        path = os.path.expanduser(self.body.partition(":")[2])
        if path and not Path(path).exists():
            raise ConfigError(
                "data.body",
                f"no SMPL model at {path!r}: download SMPL_NEUTRAL.pkl from smpl.is.tue.mpg.de "
                f"(registration needed), convert it with `imuopt convert-smpl`, and give its path",
            )
        store = self.window_store
        if store is not None and Path(store).exists() and not Path(store).is_dir():
            raise ConfigError(
                "data.window_store", f"{store!r} is a file; name a folder for the windows"
            )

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

        kind = self.body.partition(":")[0]
        if kind not in registry.names("body"):
            raise ConfigError(
                "data.body",
                f"unknown body {self.body!r}; registered: {', '.join(registry.names('body'))} "
                f"(e.g. 'skeleton' or 'smpl:PATH')",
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

        # the builder's own options: what the run fills in (windows, sections; the earlier
        # contract's setup) and the verification's holdout are not options
        builder = getattr(cls, "from_sections", None) or cls.from_setup
        sig = inspect.signature(builder)
        filled = {"train", "val", "data", "surrogate", "scorer", "setup", "holdout"}
        named = {
            n: p
            for n, p in sig.parameters.items()
            if p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL) and n not in filled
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

    def resolve(self, seed: int | None = None) -> Runtime:
        """The runtime these settings give on this machine: the device resolved (``"auto"``:
        CUDA, then MPS, else the CPU), the precision checked against it, the cache folder
        checked, with the bars, the executor, the thread count in force
        (:func:`placement.runtime.command`) and, given a ``seed``, the run's seed streams
        (:class:`~placement.runtime.Seeds`; else those in force); called where a run starts,
        before any data.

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
        rt = replace(rt, progress=self.progress, cache_dir=self.cache_dir, executor=self.executor)
        return rt if seed is None else replace(rt, seeds=Seeds(seed))


@dataclass(frozen=True)
class VerifyConfig:
    """Budgets of a verification (recorded with its results).

    Parameters
    ----------
    n : int
        Candidates taken from the search (the first rung's width).
    eta : float
        Each rung keeps the best ``1/eta``.
    finetune_epochs : int
        Fine-tuning epochs per candidate (0 skips the rung).
    supernet_epochs : int or None
        Epochs of the any-subset supernet the fine-tuning starts from (``None``: those of
        the main surrogate's training).
    retrain_epochs : int
        Epochs of every retraining (the retrain rung and the final comparison).
    seeds : sequence of int or None
        Retraining seeds of the final comparison; ``None``: the run's seed and the next.  The
        retrain rung trains with the run's seed, and its models' test errors are reused.
    references : sequence of str
        Presets compared with the winner (``"all"``: the whole pool).
    n_jobs : int
        Retrainings in parallel processes.
    """

    n: int = 8
    eta: float = 2.0
    finetune_epochs: int = 1
    supernet_epochs: int | None = None
    retrain_epochs: int = 3
    seeds: Sequence[int] | None = None
    references: Sequence[str] = ("dip6", "all")
    n_jobs: int = 1

    def __post_init__(self) -> None:
        def whole(value: Any) -> bool:
            return isinstance(value, int) and not isinstance(value, bool)

        if not whole(self.n) or self.n < 2:
            raise ConfigError(
                "verify.n", f"verify needs n >= 2 candidates (winner and runner-up); got {self.n!r}"
            )
        if isinstance(self.eta, bool) or not isinstance(self.eta, (int, float)) or self.eta <= 1:
            raise ConfigError("verify.eta", f"must be a number > 1; got {self.eta!r}")
        for name, low in (("finetune_epochs", 0), ("retrain_epochs", 1), ("n_jobs", 1)):
            value = getattr(self, name)
            if not whole(value) or value < low:
                raise ConfigError(f"verify.{name}", f"must be an integer >= {low}; got {value!r}")
        s = self.supernet_epochs
        if s is not None and (not whole(s) or s < 1):
            raise ConfigError("verify.supernet_epochs", f"must be a positive integer; got {s!r}")
        if self.seeds is not None:
            if isinstance(self.seeds, str) or not all(whole(x) and x >= 0 for x in self.seeds):
                raise ConfigError(
                    "verify.seeds", f"must be a list of non-negative integers; got {self.seeds!r}"
                )
            if not len(self.seeds):
                raise ConfigError("verify.seeds", "verify needs at least one retraining seed")
        refs = self.references
        if (
            isinstance(refs, str)
            or not isinstance(refs, Sequence)
            or not all(isinstance(r, str) for r in refs)
        ):
            raise ConfigError("verify.references", f"must be a list of names; got {refs!r}")
