"""Typed run configurations: what a run is made of, validated in one place.

A run is a :class:`RunConfig` of seven sections, each a frozen dataclass whose fields are
documented on it and whose ``__post_init__`` checks every value that can be checked without
the data or this machine: a wrong value is refused with its field path and the fix
(``data.params.n_subjectz: unknown field; did you mean n_subjects?``).  What this machine
decides (the files the data names exist, the device is here and runs the precision, the cache
is a folder) is checked by :meth:`RunConfig.resolve` where the run starts, before anything is
synthesised, loaded or trained; so a run file for a cluster is written on a laptop.  What needs
the data (site names against the dataset's pool, k against its size) is checked right after
loading, before training (:func:`placement.run.api.run`).

Plain mappings are accepted wherever a section is expected (:meth:`RunConfig.from_dict`,
``select_sensors(data={...})``) and validated the same way; unknown keys are never ignored.
A run file is TOML with one table per section (``imuopt config`` prints the defaults).

TOML has no null: a field whose value is ``None`` is left out of a written run file, and a
field left out takes its default.
"""

from __future__ import annotations

import difflib
import inspect
from collections.abc import Mapping, Sequence
from dataclasses import MISSING, asdict, dataclass, field, fields, is_dataclass, replace
from typing import Any, ClassVar

from placement.core.errors import ConfigError, InputError
from placement.runtime import Runtime
from placement.sections import (
    ComputeConfig,
    DataConfig,
    ScorerConfig,
    SurrogateConfig,
    VerifyConfig,
    _mapping,
    _names,
    _non_negative_int,
    _positive_int,
    _reraise,
    _set,
    unknown_field,
)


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
        (:class:`strategies.helpers.refine.Refined`).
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
        from strategies.helpers.refine import build_strategy

        cls = registry.load("strategy", self.name)
        known = [*cls._get_param_names(), "refine"]
        for key in self.params:
            if key not in known:
                raise unknown_field("strategy.params", key, known)
        try:
            return build_strategy(cls, self.params)
        except (InputError, TypeError) as exc:
            _reraise("strategy.params", exc)


def _verify_section(value: Any, references: Sequence[str]):
    """A :class:`VerifyConfig` from ``N``, a mapping or itself (None: none)."""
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
        Verification by retraining (:mod:`placement.evaluation.verify`); ``None``: none.
    nested : bool
        Also build the upgrade path 1..k (:func:`placement.evaluation.nested.nested_path`).
    surrogates : int
        Surrogates the search is repeated on (1: only the run's own).  With N > 1, N - 1 more
        are trained with the seeds after the run's, on the same windows, and each site's share
        of the chosen and near-best placements over all N is reported
        (:func:`placement.evaluation.near_best.surrogate_sensitivity`).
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

    def resolve(self) -> Runtime:
        """Check the run against this machine before any work: the files its data section
        names (:meth:`DataConfig.resolve`), then the device, precision and cache
        (:meth:`ComputeConfig.resolve`, whose runtime it returns, with the seed streams of
        ``problem.seed``).  Building a run checks only what can be checked anywhere, so a
        run file for a GPU machine or a cluster's paths is written here.

        Raises
        ------
        ConfigError
            Naming the field, as building does.
        """
        self.data.resolve()
        return self.compute.resolve(seed=self.problem.seed)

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
