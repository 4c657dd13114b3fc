"""Benchmark configuration (TOML): the grid and the budgets shared by every run."""

from __future__ import annotations

import difflib
import hashlib
import json
import sys
from dataclasses import MISSING, asdict, dataclass, field
from pathlib import Path
from typing import Any

from placement.core.errors import ConfigError
from placement.data.windows import required_sites

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

CONFIG_DIR = Path(__file__).parent / "configs"


@dataclass
class DatasetSpec:
    """One dataset of the grid and its groups.

    ``groups`` maps a group name to the activities (``group_by="activity"``), sources
    (``"dataset"``, e.g. AMASS sub-datasets) or subjects (``"subject"``) it holds; an empty
    list means every window.  Surrogates train on the whole training split; groups choose
    the validation windows a search scores on and the test windows validation reports.

    ``sensors`` (a sensor spec, :mod:`placement.body.sensor_profiles`) gives the validation
    and test windows ``draws`` draws of real sensors' errors; ``train_sensors`` trains the
    surrogate and every retrained validation on them too (augmentation).  Two entries that
    differ only in ``train_sensors`` are compared in the report ("trained ideal / tested
    real" against "trained real / tested real", paired on the same test readings).

    ``train_extra`` (a dataset spec with ``train_extra_params``, e.g. ``"deepmimic"`` with
    augmentation) adds that source's training and validation windows (its own split; its
    test part is never used) to the surrogates' and retrained validations' training data.
    ``real_test`` (with ``real_params``, e.g. ``"deepmimic"`` with ``part = "test"``: the
    held-out clips) is a second test set every validated placement is also tested on
    (windows every ``real_stride`` frames): the report's sim-to-real section gives each
    placement's gap ratio (real error over synthetic test error) and the rank agreement of
    placements between the two test sets.  ``normalization`` chooses the input features of
    every window of the entry (:func:`placement.body.imu.imu_features`).
    """

    name: str
    spec: str = "synthetic"
    params: dict[str, Any] = field(default_factory=dict)
    body: str | None = None
    group_by: str = "activity"
    groups: dict[str, list[str]] = field(default_factory=lambda: {"all": []})
    sensors: Any = None
    train_sensors: Any = None
    draws: int = 1
    train_extra: str | None = None
    train_extra_params: dict[str, Any] = field(default_factory=dict)
    real_test: str | None = None
    real_params: dict[str, Any] = field(default_factory=dict)
    real_stride: int = 8
    #: input features: "global" (the paper's) or "root_relative" (TransPose's)
    normalization: str = "global"


#: DatasetSpec fields that join the digest only when not at their default.
_LATER_FIELDS = (
    "train_extra",
    "train_extra_params",
    "real_test",
    "real_params",
    "real_stride",
    "normalization",
)
_DATASET_DEFAULTS = {
    name: (f.default_factory() if f.default_factory is not MISSING else f.default)
    for name, f in DatasetSpec.__dataclass_fields__.items()
}


@dataclass
class BenchmarkConfig:
    name: str
    datasets: list[DatasetSpec]
    architectures: list[str] = field(default_factory=lambda: ["transformer", "birnn"])
    strategies: list[str] = field(default_factory=lambda: ["ablation", "backward", "random"])
    strategy_params: dict[str, dict[str, Any]] = field(default_factory=dict)
    k: list[int] = field(default_factory=lambda: [6])
    seeds: list[int] = field(default_factory=lambda: [0])
    references: list[str] = field(
        default_factory=lambda: ["all", "dip6", "paper_birnn6", "paper_transformer6", "random"]
    )
    validation_seeds: list[int] = field(default_factory=lambda: [0, 1])
    fidelity_candidates: int = 0
    window: int = 64
    stride: int = 32
    size: str = "small"
    surrogate_params: dict[str, dict[str, Any]] = field(default_factory=dict)
    train: dict[str, Any] = field(default_factory=dict)
    retrain: dict[str, Any] = field(default_factory=lambda: {"epochs": 5})
    site_cost: dict[str, float] = field(default_factory=dict)
    #: sites every search and every random reference placement holds (the pelvis for
    #: root-relative entries); joins the digest only when set
    required: list[str] = field(default_factory=list)
    #: where it trains and scores ("auto", "cpu", "cuda", ...); not part of the digest
    device: str = "auto"

    def digest(self) -> str:
        """Hash of everything that changes results (not the name, not the device).

        Dataset fields added after the first release count only when set, so a config that
        does not use them keeps its digest (and a finished run still resumes)."""
        d = asdict(self)
        for ds in d["datasets"]:
            for name in _LATER_FIELDS:
                if ds[name] == _DATASET_DEFAULTS[name]:
                    del ds[name]
        d.pop("name")
        d.pop("device")
        if not d["required"]:
            d.pop("required")
        return hashlib.sha1(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:12]


def load_config(path_or_name: str | Path) -> BenchmarkConfig:
    """A config from a TOML path, or a shipped one by name (``quick``, ``full``)."""
    path = Path(path_or_name)
    if not path.exists() and (CONFIG_DIR / f"{path_or_name}.toml").exists():
        path = CONFIG_DIR / f"{path_or_name}.toml"
    if not path.exists():
        shipped = ", ".join(p.stem for p in CONFIG_DIR.glob("*.toml"))
        raise FileNotFoundError(f"no benchmark config {path_or_name!r}; shipped: {shipped}")
    raw = tomllib.loads(path.read_text())
    known = set(BenchmarkConfig.__dataclass_fields__)
    unknown = set(raw) - known
    if unknown:
        raise ValueError(f"{path}: unknown keys {sorted(unknown)}; known: {sorted(known)}")
    if not raw.get("datasets"):
        raise ValueError(f"{path}: at least one [[datasets]] table is needed")
    datasets = [_dataset_spec(i, d) for i, d in enumerate(raw.pop("datasets"))]
    for d in datasets:
        if d.group_by not in ("activity", "dataset", "subject"):
            raise ValueError(f"dataset {d.name}: group_by must be activity, dataset or subject")
        if d.normalization not in ("global", "root_relative"):
            raise ValueError(f"dataset {d.name}: normalization must be global or root_relative")
        # a surrogate trained on one finite difference and tested on another measures the
        # mismatch, not the motion
        n = d.params.get("smoothing", 1)
        for field_name, source in (
            ("train_extra_params", d.train_extra),
            ("real_params", d.real_test),
        ):
            other = getattr(d, field_name).get("smoothing", 1)
            if source is not None and other != n:
                raise ValueError(
                    f"dataset {d.name}: params synthesise with smoothing = {n} but "
                    f"{field_name} with smoothing = {other}; set the same smoothing in both"
                )
    # root-relative features are relative to the pelvis sensor: a placement without it would
    # read a sensor it does not have, so every entry's placements must hold it (and entries
    # compared side by side must share their random placements)
    needs = {d.name: required_sites(d.normalization) for d in datasets}
    missing = sorted(set().union(*needs.values()) - set(raw.get("required", [])))
    if missing:
        rooted = [name for name, sites in needs.items() if sites]
        raise ValueError(
            f"{path}: datasets {rooted} use root-relative features, which need the pelvis "
            f"sensor in every placement; add required = {json.dumps(missing)} at the top of "
            f"the config"
        )
    raw.setdefault("name", path.stem)
    config = BenchmarkConfig(datasets=datasets, **raw)
    check_grid(config)
    return config


def _dataset_spec(i: int, entry: Any) -> DatasetSpec:
    """A ``[[datasets]]`` table as a DatasetSpec; unknown keys named with a suggestion."""
    if not isinstance(entry, dict):
        raise ConfigError(f"datasets[{i}]", "must be a table ([[datasets]])")
    known = list(DatasetSpec.__dataclass_fields__)
    for key in entry:
        if key not in known:
            close = difflib.get_close_matches(key, known, n=1)
            hint = f"did you mean {close[0]}?" if close else f"known: {', '.join(known)}"
            raise ConfigError(f"datasets[{i}].{key}", f"unknown field; {hint}")
    if "name" not in entry:
        raise ConfigError(f"datasets[{i}]", "has no name; give every entry a name")
    return DatasetSpec(**entry)


def check_grid(config: BenchmarkConfig) -> None:
    """Everything a grid names, checked before its first run with the run configuration's
    own checks (:mod:`placement.config`): each entry's sources and parameters, every
    strategy with its parameters, every architecture with its network and training, the
    retrain options, the device.

    Raises
    ------
    ConfigError
        Naming the field (``datasets[0].params.n_subjectz``, ``strategies``).
    """
    from placement.config import ComputeConfig, ScorerConfig, StrategyConfig, SurrogateConfig

    for i, d in enumerate(config.datasets):
        _check_entry(i, d, config)
    unknown = sorted(set(config.strategy_params) - set(config.strategies))
    if unknown:
        raise ConfigError(
            f"strategy_params.{unknown[0]}", "names no strategy of the grid's strategies"
        )
    for name in config.strategies:
        try:
            StrategyConfig(name, config.strategy_params.get(name, {}))
        except ConfigError as exc:
            if exc.field == "strategy.name":
                raise ConfigError("strategies", exc.problem) from None
            raise exc.under(f"strategy_params.{name}", "strategy.params") from None
    for arch in config.architectures:
        try:
            SurrogateConfig(
                arch, size=config.size, network=config.surrogate_params.get(arch, {}),
                train=config.train,
            )  # fmt: skip
        except ConfigError as exc:
            field = {"surrogate.architecture": "architectures", "surrogate.size": "size"}.get(
                exc.field
            )
            if field is None and exc.field.startswith("surrogate.network"):
                field = f"surrogate_params.{arch}" + exc.field.removeprefix("surrogate.network")
            raise ConfigError(field or exc.field.removeprefix("surrogate."), exc.problem) from None
    try:
        ScorerConfig("retrain", options=config.retrain)
        ComputeConfig(device=config.device)
    except ConfigError as exc:
        field = exc.field.replace("scorer.options", "retrain").replace("compute.", "")
        raise ConfigError(field, exc.problem) from None


def _check_entry(i: int, d: DatasetSpec, config: BenchmarkConfig) -> None:
    """A dataset entry's sources checked as a run's ``data`` section, errors named by the
    entry's own fields."""
    from placement.config import DataConfig

    main = {"source": "spec"}
    sources = [(main, dict(source=d.spec, params=d.params, body=d.body or "skeleton",
                           sensors=d.sensors, draws=d.draws))]  # fmt: skip
    if d.train_extra is not None:
        names = {"source": "train_extra", "params": "train_extra_params"}
        sources.append((names, dict(source=d.train_extra, params=d.train_extra_params)))
    if d.real_test is not None:
        names = {"source": "real_test", "params": "real_params"}
        sources.append((names, dict(source=d.real_test, params=d.real_params)))
    if d.train_sensors is not None:
        sources.append(({"sensors": "train_sensors"}, dict(sensors=d.train_sensors)))
    for names, fields in sources:
        try:
            DataConfig(normalization=d.normalization, window=config.window,
                       stride=config.stride, **fields)  # fmt: skip
        except ConfigError as exc:
            head, dot, rest = exc.field.removeprefix("data.").partition(".")
            head = names.get(head, head) if head not in ("window", "stride") else head
            prefix = "" if head in ("window", "stride") else f"datasets[{i}]."
            raise ConfigError(f"{prefix}{head}{dot}{rest}", exc.problem) from None
