"""Benchmark configuration: the grid, made of the run configuration's own sections.

A grid is a :class:`BenchmarkConfig`: dataset entries (:class:`DatasetEntry`, each a
:class:`~placement.config.DataConfig` with its groups and optional extra training and real
test data), strategies (:class:`~placement.config.StrategyConfig` or strategy instances),
architectures with their networks and training (:meth:`BenchmarkConfig.surrogate` gives each
as a :class:`~placement.config.SurrogateConfig`), and the budgets shared by every run.  Built in
Python or read from TOML (:func:`load_config`), it is checked the same way, before the first
run; errors name the TOML field (``datasets[0].params.n_subjectz``, ``strategies[2].params``).

In TOML, a ``[[datasets]]`` table holds the ``data`` fields themselves (``source``,
``params``, ``body``, ``sensors``, ``draws``, ``normalization``, ``split``) beside the entry's
own (``name``, ``group_by``, ``groups``, ``train_sensors``, ``train_extra``, ``real_test``);
``window`` and ``stride`` are set once, at the top, for every entry.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from placement.config import (
    ComputeConfig,
    DataConfig,
    ScorerConfig,
    StrategyConfig,
    SurrogateConfig,
    section,
    unknown_field,
)
from placement.core.errors import ConfigError
from placement.core.io import content_hash
from placement.core.sites import PRESETS
from placement.data.windows import required_sites

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

CONFIG_DIR = Path(__file__).parent / "configs"

#: DataConfig fields a [[datasets]] table holds itself (window and stride: the grid's)
ENTRY_DATA_FIELDS = ("source", "params", "body", "sensors", "draws", "normalization", "split",
                     "split_by", "val_stride")  # fmt: skip
#: fields of the extra training and real test tables (the rest is the entry's own)
EXTRA_FIELDS = {"train_extra": ("source", "params"), "real_test": ("source", "params", "stride")}
GROUP_BY = ("activity", "dataset", "subject")


@dataclass
class DatasetEntry:
    """One dataset of the grid and its groups.

    Parameters
    ----------
    name : str
        The entry's label in records and reports.
    data : DataConfig
        Its source, windows, features and sensors (a mapping of its fields is accepted).
        Every entry of a grid shares one ``window`` and ``stride``.
    group_by : {"activity", "dataset", "subject"}
        What ``groups`` list: activities, sources (e.g. AMASS sub-datasets) or subjects.
    groups : dict of str to list of str
        Group name to its members; an empty list means every window.  Surrogates train on
        the whole training split; groups choose the validation windows a search scores on
        and the test windows validation reports.
    train_sensors : str or dict, optional
        A sensor spec the surrogate and every retrained validation train on (augmentation;
        ``data.sensors`` gives the validation and test windows ``data.draws`` draws of real
        sensors' errors).  Two entries that differ only in ``train_sensors`` are compared in
        the report ("trained ideal / tested real" against "trained real / tested real").
    train_extra : DataConfig, optional
        A second source (e.g. ``"deepmimic"`` with augmentation) whose training and
        validation windows (its own split; its test part is never used) join the training
        data.  Its window, stride and normalization are the entry's.
    real_test : DataConfig, optional
        A second test set (e.g. ``"deepmimic"`` with ``part = "test"``: held-out clips) every
        validated placement is also tested on, in windows every ``real_test.stride`` frames;
        the report's sim-to-real section gives each placement's gap ratio and the rank
        agreement between the two test sets.  Its window and normalization are the entry's.
    """

    name: str
    data: DataConfig = field(default_factory=DataConfig)
    group_by: str = "activity"
    groups: dict[str, list[str]] = field(default_factory=lambda: {"all": []})
    train_sensors: Any = None
    train_extra: DataConfig | None = None
    real_test: DataConfig | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError("name", "give every entry a name")
        self.data = _data(self.data, "data.")
        if self.group_by not in GROUP_BY:
            raise ConfigError("group_by", f"must be one of {', '.join(GROUP_BY)}")
        if not isinstance(self.groups, Mapping) or not all(
            isinstance(m, list) and all(isinstance(x, str) for x in m) for m in self.groups.values()
        ):
            raise ConfigError("groups", "must map group names to lists of members")
        if self.train_sensors is not None:
            try:
                DataConfig(sensors=self.train_sensors)
            except ConfigError as exc:
                raise ConfigError("train_sensors", exc.problem) from None
        for name in EXTRA_FIELDS:
            value = getattr(self, name)
            if value is not None:
                setattr(self, name, self._extra(name, value))

    def _extra(self, name: str, value: Any) -> DataConfig:
        extra = _data(value, f"{name}.")
        shared = ("window", "normalization") + (("stride",) if name == "train_extra" else ())
        for attr in shared:
            if getattr(extra, attr) != getattr(self.data, attr):
                raise ConfigError(
                    f"{name}.{attr}",
                    f"is {getattr(extra, attr)!r} but the entry's is "
                    f"{getattr(self.data, attr)!r}; they must be the same",
                )
        # a surrogate trained on one finite difference and tested on another measures the
        # mismatch, not the motion
        n, other = self.data.params.get("smoothing", 1), extra.params.get("smoothing", 1)
        if other != n:
            raise ConfigError(
                f"{name}.params.smoothing",
                f"is {other} but the entry's params synthesise with smoothing = {n}; set "
                f"the same smoothing in both",
            )
        return extra

    @classmethod
    def from_table(cls, table: Any, window: int = 64, stride: int = 32) -> DatasetEntry:
        """An entry from its TOML table (the data fields flat beside the entry's own)."""
        if not isinstance(table, Mapping):
            raise ConfigError("", "must be a table ([[datasets]])")
        own = [f.name for f in fields(cls) if f.name != "data"]
        known = own + list(ENTRY_DATA_FIELDS)
        for key in table:
            if key in ("window", "stride"):
                raise ConfigError(key, f"is shared by every entry: set {key} at the top")
            if key not in known:
                raise unknown_field("", key, known)
        if "name" not in table:
            raise ConfigError("", "has no name; give every entry a name")
        data = {k: table[k] for k in ENTRY_DATA_FIELDS if k in table}
        data.update(window=window, stride=stride)
        entry = {k: table[k] for k in own if k in table}
        norm = data.get("normalization", "global")
        for name, allowed in EXTRA_FIELDS.items():
            sub = entry.get(name)
            if sub is None:
                continue
            if not isinstance(sub, Mapping):
                raise ConfigError(name, 'must be a table: { source = "deepmimic", params = {} }')
            for key in sub:
                if key in allowed:
                    continue
                if key in DataConfig.__dataclass_fields__:
                    raise ConfigError(
                        f"{name}.{key}", f"is the entry's; {name} takes {', '.join(allowed)}"
                    )
                raise unknown_field(name, key, allowed)
            inherited = {"window": window, "normalization": norm}
            if name == "train_extra":
                inherited["stride"] = stride
            entry[name] = {**inherited, **sub}
        return cls(data=data, **entry)

    def to_table(self) -> dict[str, Any]:
        """The entry as its TOML table (plain values; ``None`` fields left out)."""
        table: dict[str, Any] = {"name": self.name}
        table.update({k: _plain(getattr(self.data, k)) for k in ENTRY_DATA_FIELDS})
        table.update(group_by=self.group_by, groups=self.groups, train_sensors=self.train_sensors)
        for name, kept in EXTRA_FIELDS.items():
            extra = getattr(self, name)
            if extra is not None:
                table[name] = {k: _plain(getattr(extra, k)) for k in kept}
        return {k: v for k, v in table.items() if v is not None}

    def _legacy(self) -> dict[str, Any]:
        """The fields as the first release named them: the digest of a grid is kept across
        the schema change, so a finished benchmark still resumes."""
        d = self.data
        out = {
            "name": self.name,
            "spec": _source_key(d.source),
            "params": d.params,
            "body": None if d.body == "skeleton" else d.body,
            "group_by": self.group_by,
            "groups": self.groups,
            "sensors": d.sensors,
            "train_sensors": self.train_sensors,
            "draws": d.draws,
        }
        # fields added later join only when not at their first-release default
        later = {"normalization": (d.normalization, "global"), "split": (list(d.split), [0.2, 0.2]),
                 "split_by": (d.split_by, "subject"),
                 # validation windows every stride frames until they became every window
                 "val_stride": (d.validation_stride, d.stride)}  # fmt: skip
        if self.train_extra is not None:
            later["train_extra"] = (_source_key(self.train_extra.source), None)
            later["train_extra_params"] = (self.train_extra.params, {})
            later["train_extra_split"] = (list(self.train_extra.split), [0.2, 0.2])
        if self.real_test is not None:
            later["real_test"] = (_source_key(self.real_test.source), None)
            later["real_params"] = (self.real_test.params, {})
            later["real_stride"] = (self.real_test.stride, 8)
        out.update({k: v for k, (v, default) in later.items() if v != default})
        return out


@dataclass
class BenchmarkConfig:
    """A benchmark grid: datasets × groups × architectures × strategies × k × seeds.

    Parameters
    ----------
    name : str
        The grid's label (``imuopt benchmark`` writes to ``results/NAME`` by default).
    datasets : list of DatasetEntry
        The dataset entries (mappings of an entry's fields are accepted).
    architectures : list of str
        Surrogate architectures; each trains with ``size``, its ``surrogate_params`` entry
        and ``train`` (:meth:`surrogate`).
    strategies : list
        Strategy names, ``{"name": ..., "params": {...}}`` tables, StrategyConfig objects or
        strategy instances (API only); their names label the records and must differ.
    k : list of int
        Sensor counts every strategy searches.
    seeds : list of int
        Search seeds.
    references : list of str
        Reference placements every validation also trains: ``"all"``, a named preset
        (``"dip6"``), ``"random"`` or ``"random:N"``.
    validation_seeds : list of int
        Seeds of the retrained validation surrogates.
    fidelity_candidates : int
        Random candidates the fidelity phase scores with every scorer (0: no fidelity phase).
    size : {"small", "paper"}
        Surrogate size: small for these machines, the paper's behind ``"paper"``.
    surrogate_params : dict of str to dict
        Network overrides per architecture.
    train : dict
        :class:`~surrogates.training.TrainConfig` fields of the search surrogates.
    retrain : dict
        TrainConfig fields of every validation retraining.
    site_cost : dict of str to float
        Per-site deployment costs the validation records report.
    required : list of str
        Sites every search and random reference holds (the pelvis for root-relative entries).
    device : str
        Where it trains and scores (``"auto"``, ``"cpu"``, ``"cuda"``); not part of the digest.
    executor : str
        Where the validation retrainings run (:mod:`placement.executors`: ``"local"``,
        ``"dask://HOST:PORT"``, ``"submitit:FOLDER"``); not part of the digest.
    jobs : int
        Local worker processes for the validation retrainings (1: one after another, here).
    """

    name: str
    datasets: list[DatasetEntry]
    architectures: list[str] = field(default_factory=lambda: ["transformer", "birnn"])
    strategies: list[Any] = field(default_factory=lambda: ["ablation", "backward", "random"])
    k: list[int] = field(default_factory=lambda: [6])
    seeds: list[int] = field(default_factory=lambda: [0])
    references: list[str] = field(
        default_factory=lambda: ["all", "dip6", "paper_birnn6", "paper_transformer6", "random"]
    )
    validation_seeds: list[int] = field(default_factory=lambda: [0, 1])
    fidelity_candidates: int = 0
    size: str = "small"
    surrogate_params: dict[str, dict[str, Any]] = field(default_factory=dict)
    train: dict[str, Any] = field(default_factory=dict)
    retrain: dict[str, Any] = field(default_factory=lambda: {"epochs": 5})
    site_cost: dict[str, float] = field(default_factory=dict)
    required: list[str] = field(default_factory=list)
    device: str = "auto"
    executor: str = "local"
    jobs: int = 1

    def __post_init__(self) -> None:
        if not self.datasets:
            raise ConfigError("datasets", "at least one [[datasets]] table is needed")
        self.datasets = [_under(f"datasets[{i}].", _entry, d) for i, d in enumerate(self.datasets)]
        names = [d.name for d in self.datasets]
        if len(set(names)) < len(names):
            raise ConfigError("datasets", f"entry names must differ; got {names}")
        windows = {(d.data.window, d.data.stride) for d in self.datasets}
        if len(windows) > 1:
            raise ConfigError("window", f"every entry shares one window and stride; got {windows}")
        self.strategies = [
            _under(f"strategies[{i}].", _strategy, s) for i, s in enumerate(self.strategies)
        ]
        labels = [strategy_name(s) for s in self.strategies]
        if len(set(labels)) < len(labels):
            raise ConfigError("strategies", f"strategy names must differ; got {labels}")
        for arch in self.architectures:
            self.surrogate(arch)
        unknown = sorted(set(self.surrogate_params) - set(self.architectures))
        if unknown:
            raise ConfigError(
                f"surrogate_params.{unknown[0]}", "names no architecture of the grid's"
            )
        try:
            ScorerConfig("retrain", options=self.retrain)
            ComputeConfig(device=self.device, executor=self.executor)
        except ConfigError as exc:
            field_ = exc.field.replace("scorer.options", "retrain").replace("compute.", "")
            raise ConfigError(field_, exc.problem) from None
        if isinstance(self.jobs, bool) or not isinstance(self.jobs, int) or self.jobs < 1:
            raise ConfigError("jobs", f"must be a positive integer; got {self.jobs!r}")
        self._check_grid_values()
        self._check_required()

    def _check_grid_values(self) -> None:
        """The grid's own values, before any data is loaded or surrogate trained (what needs
        a dataset's pool is checked by :func:`check_against_pool` once its data is loaded)."""
        for name in ("k", "seeds", "validation_seeds"):
            values, low = getattr(self, name), 1 if name == "k" else 0
            if not isinstance(values, list) or not values:
                raise ConfigError(name, f"must be a non-empty list of integers; got {values!r}")
            bad = [v for v in values if isinstance(v, bool) or not isinstance(v, int) or v < low]
            if bad:
                raise ConfigError(name, f"must hold integers >= {low}; got {bad[0]!r}")
        for ref in self.references:
            if not isinstance(ref, str) or not _reference_form(ref):
                raise ConfigError(
                    "references",
                    f"unknown reference {ref!r}; use 'all', 'random', 'random:N' or a named "
                    f"preset ({', '.join(PRESETS)})",
                )
        for site, cost in self.site_cost.items():
            if isinstance(cost, bool) or not isinstance(cost, (int, float)) or not cost >= 0:
                raise ConfigError(f"site_cost.{site}", f"must be a number >= 0; got {cost!r}")

    def _check_required(self) -> None:
        # root-relative features are relative to the pelvis sensor: a placement without it
        # would read a sensor it does not have, so every entry's placements must hold it
        needs = {d.name: required_sites(d.data.normalization) for d in self.datasets}
        missing = sorted(set().union(*needs.values()) - set(self.required))
        if missing:
            rooted = [name for name, sites in needs.items() if sites]
            raise ConfigError(
                "required",
                f"datasets {rooted} use root-relative features, which need the pelvis sensor "
                f"in every placement; add required = {json.dumps(missing)} at the top of the "
                f"config",
            )

    @property
    def window(self) -> int:
        return self.datasets[0].data.window

    @property
    def stride(self) -> int:
        return self.datasets[0].data.stride

    def surrogate(self, arch: str, any_subset: bool = False) -> SurrogateConfig:
        """Architecture ``arch`` of the grid as the run configuration's surrogate section."""
        try:
            return SurrogateConfig(
                arch, size=self.size, any_subset=any_subset,
                network=self.surrogate_params.get(arch, {}), train=self.train,
            )  # fmt: skip
        except ConfigError as exc:
            field_ = {"surrogate.architecture": "architectures", "surrogate.size": "size"}.get(
                exc.field
            )
            if field_ is None and exc.field.startswith("surrogate.network"):
                field_ = f"surrogate_params.{arch}" + exc.field.removeprefix("surrogate.network")
            raise ConfigError(field_ or exc.field.removeprefix("surrogate."), exc.problem) from None

    def strategy_params(self, strategy: Any) -> dict[str, Any]:
        """The parameters a strategy entry is recorded with."""
        if isinstance(strategy, StrategyConfig):
            return dict(strategy.params)
        return strategy.recorded_params()

    def to_dict(self) -> dict[str, Any]:
        """The grid as its TOML tables (``config.json`` beside the results)."""
        out: dict[str, Any] = {"name": self.name, "window": self.window, "stride": self.stride}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "datasets":
                value = [d.to_table() for d in value]
            elif f.name == "strategies":
                value = [
                    {"name": strategy_name(s), "params": self.strategy_params(s)}
                    if self.strategy_params(s) else strategy_name(s)
                    for s in value
                ]  # fmt: skip
            out[f.name] = value
        return out

    def digest(self) -> str:
        """Hash of everything that changes results (not the name, not the device).

        It is computed on the fields as the first release named them, and fields added since
        count only when set, so a config that does not use them keeps its digest (and a
        finished run still resumes)."""
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d.pop("name")
        for where in ("device", "executor", "jobs"):  # where it runs, not what it computes
            d.pop(where)
        d["datasets"] = [e._legacy() for e in self.datasets]
        d["strategies"] = [strategy_name(s) for s in self.strategies]
        d["strategy_params"] = {
            strategy_name(s): self.strategy_params(s)
            for s in self.strategies
            if self.strategy_params(s)
        }
        d.update(window=self.window, stride=self.stride)
        if not d["required"]:
            d.pop("required")
        return content_hash(_plain(d), 12)


def _reference_form(ref: str) -> bool:
    if ref in ("all", "random") or ref in PRESETS:
        return True
    kind, _, count = ref.partition(":")
    return kind == "random" and count.isdigit() and int(count) >= 1


def check_against_pool(config: BenchmarkConfig, entry: Any, pool: Any) -> list[str]:
    """What a dataset's pool decides: every k fits it and ``site_cost`` names its sites
    (refused otherwise).  Called once the entry's data is loaded, before anything is trained
    on it.  Returns notes for the named reference presets that are not made of its sites:
    they are left out for this entry (another entry of the grid may hold them)."""
    where = f"datasets[{config.datasets.index(entry)}] ({entry.name})"
    too_big = [k for k in config.k if k > len(pool)]
    if too_big:
        raise ConfigError("k", f"{too_big[0]} is more than the {len(pool)} sites of {where}")
    unknown = sorted(set(config.site_cost) - set(pool.names))
    if unknown:
        some = ", ".join(pool.names[:8])
        raise ConfigError(f"site_cost.{unknown[0]}", f"is not a site of {where} ({some}, ...)")
    named = pool.named_presets()
    return [
        f"reference {r!r} is not made of sites of {where}: left out for it"
        for r in config.references
        if r in PRESETS and r not in named
    ]


def strategy_name(strategy: Any) -> str:
    """The label a strategy entry's records carry."""
    return strategy.name


def build_strategy(strategy: Any):
    """A fresh strategy from an entry (a copy of an instance, or one built from its config)."""
    from sklearn.base import clone

    if isinstance(strategy, StrategyConfig):
        return strategy.build()
    return clone(strategy)


def load_config(path_or_name: str | Path) -> BenchmarkConfig:
    """A config from a TOML path, or a shipped one by name (``quick``, ``full``).

    Raises
    ------
    FileNotFoundError
        For a path that does not exist and is no shipped config.
    ConfigError
        Naming the TOML field (``datasets[0].params.n_subjectz``, ``strategies[1]``).
    """
    path = Path(path_or_name)
    if not path.exists() and (CONFIG_DIR / f"{path_or_name}.toml").exists():
        path = CONFIG_DIR / f"{path_or_name}.toml"
    if not path.exists():
        shipped = ", ".join(p.stem for p in CONFIG_DIR.glob("*.toml"))
        raise FileNotFoundError(f"no benchmark config {path_or_name!r}; shipped: {shipped}")
    raw = tomllib.loads(path.read_text())
    raw.setdefault("name", path.stem)
    return from_dict(raw)


def from_dict(raw: Mapping[str, Any]) -> BenchmarkConfig:
    """A grid from its TOML tables (as :meth:`BenchmarkConfig.to_dict` writes them)."""
    raw = dict(raw)
    known = [f.name for f in fields(BenchmarkConfig)] + ["window", "stride"]
    for key in raw:
        if key not in known:
            raise unknown_field("", key, known)
    window, stride = raw.pop("window", 64), raw.pop("stride", 32)
    tables = raw.pop("datasets", None)
    if not tables:
        raise ConfigError("datasets", "at least one [[datasets]] table is needed")
    if not isinstance(tables, list):
        raise ConfigError("datasets", "must be [[datasets]] tables")
    try:
        DataConfig(window=window, stride=stride)
    except ConfigError as exc:
        raise ConfigError(exc.field.removeprefix("data."), exc.problem) from None
    entries = [
        _under(f"datasets[{i}].", DatasetEntry.from_table, t, window, stride, flat=True)
        for i, t in enumerate(tables)
    ]
    return BenchmarkConfig(datasets=entries, **raw)


def _entry(value: Any) -> DatasetEntry:
    if isinstance(value, DatasetEntry):
        return value
    if not isinstance(value, Mapping):
        raise ConfigError("", "must be a DatasetEntry or a mapping of its fields")
    known = [f.name for f in fields(DatasetEntry)]
    for key in value:
        if key not in known:
            raise unknown_field("", key, known)
    return DatasetEntry(**value)


def _strategy(value: Any) -> Any:
    from strategies.base import Strategy

    if isinstance(value, Strategy):
        value.validate()
        return value
    try:
        return section(StrategyConfig, value, "name")
    except ConfigError as exc:
        if exc.field == "strategy.name":
            raise ConfigError("", exc.problem) from None
        raise exc.under("", "strategy.") from None


def _data(value: Any, prefix: str) -> DataConfig:
    """A DataConfig from itself, a source or a mapping; errors named under ``prefix``."""
    try:
        return section(DataConfig, value, "source")
    except ConfigError as exc:
        raise exc.under(prefix, "data.") from None


def _under(prefix: str, make, *args: Any, flat: bool = False) -> Any:
    """``make(*args)``, its ConfigError's field put under ``prefix`` (``flat``: a TOML entry,
    whose data fields sit in the entry's own table)."""
    try:
        return make(*args)
    except ConfigError as exc:
        field_ = exc.field.removeprefix("data.") if flat else exc.field
        raise ConfigError(f"{prefix}{field_}".rstrip("."), exc.problem) from None


def _plain(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    return obj


def _source_key(source: Any) -> str:
    """A source as the digest sees it: its spec, or a dataset's content fingerprint."""
    return source if isinstance(source, str) else f"dataset:{source.fingerprint()}"


def replace_entry(config: BenchmarkConfig, i: int, **changes: Any) -> BenchmarkConfig:
    """``config`` with entry ``i``'s fields changed (checked again)."""
    datasets = list(config.datasets)
    datasets[i] = replace(datasets[i], **changes)
    return replace(config, datasets=datasets)
