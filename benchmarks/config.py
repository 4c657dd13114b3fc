"""Benchmark configuration: the grid, made of the run configuration's own sections.

A grid is a :class:`BenchmarkConfig`: dataset entries (:class:`DatasetEntry`, each a
:class:`~placement.run.config.DataConfig` with its groups and optional extra training and real
test data), strategies (:class:`~placement.run.config.StrategyConfig` or strategy instances),
architectures with their networks and training (:meth:`BenchmarkConfig.surrogate` gives each
as a :class:`~placement.run.config.SurrogateConfig`), and the budgets shared by every run.  Built in
Python or read from TOML (:func:`load_config`), it is checked the same way, before the first
run; errors name the TOML field (``datasets[0].params.n_subjectz``, ``strategies[2].params``).

In TOML, a ``[[datasets]]`` table holds the ``data`` fields themselves (``source``,
``params``, ``body``, ``sensors``, ``draws``, ``normalization``, ``split``) beside the entry's
own (``name``, ``group_by``, ``groups``, ``train_sensors``, ``train_extra``, ``real_test``);
``window`` and ``stride`` are set once, at the top, for every entry.
"""

from __future__ import annotations

import functools
import json
import sys
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from placement.core.errors import ConfigError
from placement.core.io import content_hash
from placement.core.sites import PRESETS
from placement.data.windows import required_sites
from placement.run.config import (
    DataConfig,
    RunConfig,
    ScorerConfig,
    StrategyConfig,
    SurrogateConfig,
    section,
    unknown_field,
)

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
    def from_table(cls, table: Any, base: DataConfig | None = None) -> DatasetEntry:
        """An entry from its TOML table (the data fields flat beside the entry's own), taking
        every field of the grid's ``base`` data section it does not set."""
        base = base or DataConfig()
        window, stride = base.window, base.stride
        if not isinstance(table, Mapping):
            raise ConfigError("", "must be a table ([[datasets]])")
        own = [f.name for f in fields(cls) if f.name != "data"]
        known = own + list(ENTRY_DATA_FIELDS)
        for key in table:
            if key in ("window", "stride"):
                raise ConfigError(
                    key, "is shared by every entry: set it in the grid's base run, [base.data]"
                )
            if key not in known:
                raise unknown_field("", key, known)
        if "name" not in table:
            raise ConfigError("", "has no name; give every entry a name")
        data = {f.name: getattr(base, f.name) for f in fields(DataConfig)}
        data.update({k: table[k] for k in ENTRY_DATA_FIELDS if k in table})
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


#: what a grid's base run may set beyond its data: the rest of a run is an axis of the grid
#: (named here) or not used by it
BASE_FIELDS = {"surrogate": ("size", "train"), "problem": ("constraints",),
               "compute": ("device", "executor")}  # fmt: skip
BASE_CONSTRAINTS = ("required", "site_cost")
AXES = {"surrogate.architecture": "architectures", "surrogate.network": "surrogate_params",
        "problem.k": "k", "problem.seed": "seeds", "strategy": "strategies",
        "problem.references": "references"}  # fmt: skip
#: top-level keys of a grid file that are its base run's fields (the form before ``[base]``)
FLAT_BASE = {"window": ("data", "window"), "stride": ("data", "stride"),
             "size": ("surrogate", "size"), "train": ("surrogate", "train"),
             "required": ("problem", "constraints", "required"),
             "site_cost": ("problem", "constraints", "site_cost"),
             "device": ("compute", "device"), "executor": ("compute", "executor")}  # fmt: skip


@dataclass
class BenchmarkConfig:
    """A benchmark grid: a base run, and the axes it varies (datasets × groups ×
    architectures × strategies × k × seeds).

    Each search of the grid is the ``base`` run with the axes' values put in: an entry's data,
    an architecture with its ``surrogate_params``, a strategy, a k and a seed.

    Parameters
    ----------
    name : str
        The grid's label (``imuopt benchmark`` writes to ``results/NAME`` by default).
    datasets : list of DatasetEntry
        The dataset entries (mappings of an entry's fields are accepted).  In TOML, an entry
        takes every ``base.data`` field it does not set itself.
    base : RunConfig
        What every run of the grid shares (a mapping of run-file sections is accepted): the
        data's ``window`` and ``stride`` (every entry's), the surrogate's ``size`` and
        ``train`` (TrainConfig fields of the search surrogates), the problem's
        ``constraints.required`` (sites every search and random reference holds: the pelvis
        for root-relative entries) and ``constraints.site_cost`` (per-site deployment costs
        the validation records report), and the compute section's ``device`` and
        ``executor`` (where it trains and scores, and where the validation retrainings run;
        neither is part of the digest).  What the axes set is refused here, naming the axis.
    architectures : list of str
        Surrogate architectures; each trains as the base surrogate with its
        ``surrogate_params`` entry (:meth:`surrogate`).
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
    surrogate_params : dict of str to dict
        Network overrides per architecture.
    retrain : dict
        TrainConfig fields of every validation retraining.
    jobs : int
        Local worker processes for the validation retrainings (1: one after another, here).
    """

    name: str
    datasets: list[DatasetEntry]
    base: RunConfig = field(default_factory=RunConfig)
    architectures: list[str] = field(default_factory=lambda: ["transformer", "birnn"])
    strategies: list[Any] = field(default_factory=lambda: ["ablation", "backward", "random"])
    k: list[int] = field(default_factory=lambda: [6])
    seeds: list[int] = field(default_factory=lambda: [0])
    references: list[str] = field(
        default_factory=lambda: ["all", "dip6", "paper_birnn6", "paper_transformer6", "random"]
    )
    validation_seeds: list[int] = field(default_factory=lambda: [0, 1])
    fidelity_candidates: int = 0
    surrogate_params: dict[str, dict[str, Any]] = field(default_factory=dict)
    retrain: dict[str, Any] = field(default_factory=lambda: {"epochs": 5})
    jobs: int = 1

    def __post_init__(self) -> None:
        self.base = _base_run(self.base)
        if not self.datasets:
            raise ConfigError("datasets", "at least one [[datasets]] table is needed")
        self.datasets = [_under(f"datasets[{i}].", _entry, d) for i, d in enumerate(self.datasets)]
        names = [d.name for d in self.datasets]
        if len(set(names)) < len(names):
            raise ConfigError("datasets", f"entry names must differ; got {names}")
        for i, d in enumerate(self.datasets):
            for attr in ("window", "stride"):
                mine, shared = getattr(d.data, attr), getattr(self.base.data, attr)
                if mine != shared:
                    raise ConfigError(
                        f"datasets[{i}].{attr}",
                        f"is {mine} but the grid's is {shared}: every entry shares the base "
                        f"run's data.{attr}",
                    )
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
        except ConfigError as exc:
            raise ConfigError(exc.field.replace("scorer.options", "retrain"), exc.problem) from None
        if isinstance(self.jobs, bool) or not isinstance(self.jobs, int) or self.jobs < 1:
            raise ConfigError("jobs", f"must be a positive integer; got {self.jobs!r}")
        self._check_grid_values()
        self._check_required()

    # what the base run holds, by the names the harness and the records use
    window = property(lambda self: self.base.data.window)
    stride = property(lambda self: self.base.data.stride)
    size = property(lambda self: self.base.surrogate.size)
    train = property(lambda self: dict(self.base.surrogate.train))
    required = property(lambda self: list(self.base.problem.constraints.get("required", [])))
    site_cost = property(lambda self: dict(self.base.problem.constraints.get("site_cost", {})))
    device = property(lambda self: self.base.compute.device)
    executor = property(lambda self: self.base.compute.executor)

    def with_compute(self, **changes: Any) -> BenchmarkConfig:
        """The grid with its base run's compute section changed (``device``, ``executor``)."""
        try:
            compute = replace(self.base.compute, **changes)
        except ConfigError as exc:
            raise exc.under("base.", "") from None
        return replace(self, base=replace(self.base, compute=compute))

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

    def _check_required(self) -> None:
        # root-relative features are relative to the pelvis sensor: a placement without it
        # would read a sensor it does not have, so every entry's placements must hold it
        needs = {d.name: required_sites(d.data.normalization) for d in self.datasets}
        missing = sorted(set().union(*needs.values()) - set(self.required))
        if missing:
            rooted = [name for name, sites in needs.items() if sites]
            raise ConfigError(
                "base.problem.constraints.required",
                f"datasets {rooted} use root-relative features, which need the pelvis sensor "
                f"in every placement; add [base.problem] constraints = {{ required = "
                f"{json.dumps(missing)} }} to the grid",
            )

    def surrogate(self, arch: str, any_subset: bool = False) -> SurrogateConfig:
        """Architecture ``arch`` of the grid as the run configuration's surrogate section:
        the base run's, with ``arch`` and its ``surrogate_params`` entry."""
        try:
            return SurrogateConfig(
                arch, size=self.size, any_subset=any_subset,
                network=self.surrogate_params.get(arch, {}), train=self.train,
            )  # fmt: skip
        except ConfigError as exc:
            field_ = {"surrogate.architecture": "architectures"}.get(exc.field)
            if field_ is None and exc.field.startswith("surrogate.network"):
                field_ = f"surrogate_params.{arch}" + exc.field.removeprefix("surrogate.network")
            raise ConfigError(field_ or f"base.{exc.field}", exc.problem) from None

    def strategy_params(self, strategy: Any) -> dict[str, Any]:
        """The parameters a strategy entry is recorded with."""
        if isinstance(strategy, StrategyConfig):
            return dict(strategy.params)
        return strategy.recorded_params()

    def base_tables(self) -> dict[str, Any]:
        """The base run as the grid file's ``[base]`` tables: the fields a grid uses (the
        data fields its entries do not carry themselves, the surrogate's size and training,
        the constraints, the device and executor)."""
        given, default = self.base.data, DataConfig()
        data = {
            f.name: _plain(getattr(given, f.name))
            for f in fields(DataConfig)
            if f.name in ("window", "stride")
            or (
                f.name not in ENTRY_DATA_FIELDS
                and getattr(given, f.name) != getattr(default, f.name)
            )
        }
        out: dict[str, Any] = {"data": data}
        for section_name, names in BASE_FIELDS.items():
            section_ = getattr(self.base, section_name)
            out[section_name] = {n: _plain(getattr(section_, n)) for n in names}
        if not out["problem"]["constraints"]:
            del out["problem"]
        return out

    def to_dict(self) -> dict[str, Any]:
        """The grid as its TOML tables (``config.json`` beside the results)."""
        out: dict[str, Any] = {"name": self.name, "base": self.base_tables()}
        for f in fields(self):
            if f.name in ("name", "base"):
                continue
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

        It is computed on the fields as the first release named them (before the base run
        held the shared ones), and fields added since count only when set, so a config that
        does not use them keeps its digest (and a finished run still resumes)."""
        d = {
            "datasets": [e._legacy() for e in self.datasets],
            "strategies": [strategy_name(s) for s in self.strategies],
            "strategy_params": {
                strategy_name(s): self.strategy_params(s)
                for s in self.strategies
                if self.strategy_params(s)
            },
            "window": self.window,
            "stride": self.stride,
            "size": self.size,
            "train": self.train,
            "site_cost": self.site_cost,
        }
        for name in ("architectures", "k", "seeds", "references", "validation_seeds",
                     "fidelity_candidates", "surrogate_params", "retrain"):  # fmt: skip
            d[name] = getattr(self, name)
        if self.required:
            d["required"] = self.required
        return content_hash(_plain(d), 12)


@functools.cache
def _default_run() -> dict[str, Any]:
    """A default run's fields, read only (made once: building a run loads its strategy)."""
    return RunConfig().to_dict()


def _base_run(value: Any) -> RunConfig:
    """The grid's base run from itself or a mapping of run-file sections, refusing what the
    grid varies or does not use (errors named under ``base.``)."""
    if not isinstance(value, RunConfig):
        if not isinstance(value, Mapping):
            raise ConfigError("base", "must be a RunConfig or a mapping of run-file sections")
        value = _under("base.", RunConfig.from_dict, value)
    got, default = value.to_dict(), _default_run()
    for section_name, fields_ in got.items():
        if section_name == "data":
            continue  # every field: the entries' defaults
        if not isinstance(fields_, Mapping):
            fields_, defaults = {"": fields_}, {"": default[section_name]}
        else:
            defaults = default[section_name]
        allowed = BASE_FIELDS.get(section_name, ())
        for key, v in fields_.items():
            where = f"{section_name}.{key}".rstrip(".")
            if key in allowed or v == defaults[key]:
                continue
            axis = AXES.get(where) or AXES.get(section_name)
            if axis is not None:
                raise ConfigError(
                    f"base.{where}", f"is an axis of the grid: set {axis} at the top instead"
                )
            raise ConfigError(
                f"base.{where}",
                "is not used by a benchmark grid (it searches with the masked scorer, in fp32, "
                "without a budget, and validates by retraining); drop it",
            )
    extra = sorted(set(value.problem.constraints) - set(BASE_CONSTRAINTS))
    if extra:
        raise ConfigError(
            f"base.problem.constraints.{extra[0]}",
            f"is not used by a benchmark grid (its constraints are {', '.join(BASE_CONSTRAINTS)})",
        )
    return value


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
        raise ConfigError(
            f"base.problem.constraints.site_cost.{unknown[0]}",
            f"is not a site of {where} ({some}, ...)",
        )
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
    """A grid from its TOML tables (as :meth:`BenchmarkConfig.to_dict` writes them).

    The base run's fields may also stand at the top under their first names (``window``,
    ``stride``, ``size``, ``train``, ``required``, ``site_cost``, ``device``,
    ``executor``): read into ``[base]``, with a :class:`DeprecationWarning`."""
    raw = dict(raw)
    known = [f.name for f in fields(BenchmarkConfig)]
    for key in raw:
        if key not in known and key not in FLAT_BASE:
            raise unknown_field("", key, known)
    base = _plain(raw.pop("base", {}))  # a copy: the parsed file is the caller's
    if not isinstance(base, Mapping):
        raise ConfigError("base", "must be a table of run-file sections ([base.data], ...)")
    flat = [key for key in FLAT_BASE if key in raw]
    for key in flat:
        *path, last = FLAT_BASE[key]
        where = base
        for part in path:
            where = where.setdefault(part, {})
            if not isinstance(where, Mapping):
                raise ConfigError(f"base.{part}", "must be a table")
        if last in where:
            raise ConfigError(key, f"is also set as base.{'.'.join(FLAT_BASE[key])}; set it once")
        where[last] = raw.pop(key)
    if flat:
        are = "is a field" if len(flat) == 1 else "are fields"
        warnings.warn(
            f"benchmark grid {raw.get('name', '')!r}: {', '.join(flat)} at the top {are} of "
            f"the base run now; write them under [base] ("
            + ", ".join(f"{k} as base.{'.'.join(FLAT_BASE[k])}" for k in flat)
            + ")",
            DeprecationWarning,
            stacklevel=2,
        )
    run = _base_run(base)
    tables = raw.pop("datasets", None)
    if not tables:
        raise ConfigError("datasets", "at least one [[datasets]] table is needed")
    if not isinstance(tables, list):
        raise ConfigError("datasets", "must be [[datasets]] tables")
    entries = [
        _under(f"datasets[{i}].", DatasetEntry.from_table, t, run.data, flat=True)
        for i, t in enumerate(tables)
    ]
    return BenchmarkConfig(datasets=entries, base=run, **raw)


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
