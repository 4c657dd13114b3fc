"""The public API: ``select_sensors(k, strategy)`` and the pieces it is made of.

This module and the CLI are the composition root: they find strategies, surrogates, scorers,
datasets and bodies by name through :mod:`placement.core.registry`, importing them only when
asked.  Every input is checked before the expensive work (training) starts.
"""

from __future__ import annotations

import inspect
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any

from placement import runtime
from placement.core.candidates import Candidate
from placement.core.constraints import Constraints
from placement.core.errors import ConfigError, InputError
from placement.core.scoring import Scorer
from placement.core.selection import Selection
from placement.data.datasets import PoseDataset
from placement.data.sources import dataset_source, plugin
from placement.data.windows import Windows, required_sites
from placement.run.config import (
    ComputeConfig,
    DataConfig,
    RunConfig,
    ScorerConfig,
    SearchProblem,
    StrategyConfig,
    SurrogateConfig,
    section,
)
from placement.runtime import Runtime
from strategies.base import Budget


def load_dataset(
    spec: str | PoseDataset,
    *,
    seed: int = 0,
    body: str | None = None,
    cache_dir: Any = ...,
    **params: Any,
) -> PoseDataset:
    """A dataset from a spec string ``NAME`` or ``NAME:PATH``, or an existing dataset.

    ``NAME`` is a registered dataset source (entry-point group ``imuoptimize.datasets``):

    ``"synthetic"``
        the built-in activities (:func:`placement.data.synthetic.synthetic_dataset`);
    ``"amass:PATH"``
        AMASS sequences (:func:`placement.data.amass.amass_dataset`), on SMPL bodies when
        ``body`` is ``"smpl:MODEL_PATH"``, else on the built-in skeleton;
    ``"dip:PATH"``, ``"totalcapture:PATH"``
        real IMU recordings (:mod:`placement.data.realimu`);
    ``"deepmimic"``
        the 15 mocap clips shipped with pybullet (:mod:`placement.data.deepmimic`).

    A source is a callable; its first parameter, when it has no default, takes ``PATH``, and
    it receives ``seed``, ``body`` and ``progress`` (whether bars are on, :mod:`placement.runtime`)
    when it has parameters of those names, and
    ``cache_dir`` (unless ``...``: the source's own default) when it has one and ``params``
    do not set it.  ``params`` go to it as keywords.

    Raises
    ------
    InputError
        For an unknown source, a missing or superfluous ``PATH``, a ``body`` given to a
        source that synthesises on no body, or parameters the source does not take.
    """
    if isinstance(spec, PoseDataset):
        if body not in (None, "", "skeleton"):
            raise InputError(
                f"body {body!r} is ignored for a dataset passed as a PoseDataset; synthesise "
                f"it on that body yourself or drop the body"
            )
        return spec
    loader, path = dataset_source(spec)
    sig = inspect.signature(loader)
    kwargs = dict(params)
    unknown = [
        k
        for k in kwargs
        if k not in sig.parameters
        and not any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values())
    ]
    if unknown:
        known = [
            n
            for i, (n, p) in enumerate(sig.parameters.items())
            if not (path and i == 0)
            and n not in ("seed", "body", "progress")
            and p.kind is not p.VAR_KEYWORD
        ]
        raise InputError(
            f"dataset {spec.partition(':')[0]!r} takes no parameters {sorted(unknown)}; it "
            f"takes {', '.join(known) or 'none'}"
        )
    if "seed" in sig.parameters:
        kwargs["seed"] = seed
    if "progress" in sig.parameters:
        kwargs.setdefault("progress", runtime.bars())
    if "cache_dir" in sig.parameters and cache_dir is not ...:
        kwargs.setdefault("cache_dir", cache_dir)
    body_value = parse_body(body)
    if "body" in sig.parameters:
        kwargs["body"] = body_value
    elif body not in (None, "", "skeleton"):
        raise InputError(
            f"--body {body!r} is only used by datasets synthesised on a body model (amass:PATH); "
            f"dataset {spec!r} does not use it: drop --body or choose such a dataset"
        )
    return loader(path, **kwargs) if path else loader(**kwargs)


def parse_body(spec: str | None) -> Any:
    """The value a dataset's ``body`` argument receives for a body spec ``NAME[:PATH]``.

    ``None``/``""``/``"skeleton"`` give ``None`` (the built-in skeleton); ``"smpl:PATH"`` the
    SMPL model file found at PATH (entry-point group ``imuoptimize.bodies``).
    """
    if spec in (None, "", "skeleton"):
        return None
    kind, _, path = str(spec).partition(":")
    make = plugin("body", kind, spec, "e.g. 'skeleton' or 'smpl:PATH'")
    return make(os.path.expanduser(path) if path else None)


def evaluate(
    surrogate: Any, windows: Windows, batch_size: int = 256, *, convention: Any = "transpose"
) -> dict[str, float]:
    """Metrics of a trained surrogate on windows over the same pool (e.g. real IMUs), under a
    metric ``convention`` (:mod:`placement.conventions`; TransPose/PIP's by default)."""
    from surrogates.evaluation import evaluate as _evaluate

    return _evaluate(surrogate, windows, batch_size, convention=convention)


@dataclass
class Workbench:
    """Everything the main path builds before a strategy runs: data, surrogate, scorer.

    ``sections`` holds the :class:`~placement.run.config.DataConfig`,
    :class:`~placement.run.config.SurrogateConfig`, :class:`~placement.run.config.ScorerConfig` and
    :class:`~placement.run.config.ComputeConfig` it was prepared from (what a run on it records),
    and ``runtime`` the runtime it was prepared in; :meth:`build_scorer` builds a scorer of
    another kind from both.
    """

    dataset: PoseDataset
    train: Windows
    val: Windows
    test: Windows
    surrogate: Any
    scorer: Scorer
    training: dict[str, Any]
    config: dict[str, Any] = field(default_factory=dict)
    sections: dict[str, Any] = field(default_factory=dict)
    #: the runtime it was prepared in (the compute section resolved, the seed's streams)
    runtime: Runtime | None = None

    @property
    def setup(self):
        """The earlier :class:`~placement.scorers.setup.ScorerSetup` over this workbench
        (deprecated: scorers are built from :attr:`sections`,
        :func:`placement.scorers.kinds.build_scorer`)."""
        from placement.scorers.setup import ScorerSetup

        s, seed = self.sections, self.runtime.seeds.seed if self.runtime else 0
        return ScorerSetup(self.train, self.val, s["data"], s["surrogate"], s["scorer"],
                           s["compute"], seed)  # fmt: skip

    def scorer_sections(self) -> dict[str, Any]:
        """The ``data``, ``surrogate`` and ``scorer`` sections other scorers of this workbench
        are built from (a verification's fine-tune and retrain scorers).

        Raises
        ------
        InputError
            For a workbench not made by :func:`prepare` (it holds no sections).
        """
        missing = [n for n in ("data", "surrogate", "scorer") if n not in self.sections]
        if missing:
            raise InputError(
                f"this workbench holds no {'/'.join(missing)} section: make it with prepare()"
            )
        return {n: self.sections[n] for n in ("data", "surrogate", "scorer")}

    def build_scorer(self, kind: str, **options: Any) -> Scorer:
        """A scorer of another ``kind`` over this workbench's windows and sections, in the
        runtime it was prepared in (its cache, device and seeds), e.g.
        ``wb.build_scorer("retrain", epochs=1)``; ``options`` replace the scorer section's."""
        from placement.scorers.kinds import build_scorer

        own = self.scorer_sections()
        objective = own["scorer"].objective
        sections = {**own, "scorer": ScorerConfig(kind, objective=objective, options=options)}
        with runtime.using(self.runtime or runtime.current()):
            return build_scorer(kind, self.train, self.val, **sections)


#: What a selection's scores are, by scorer kind: printed and recorded with them.
SCORES_NOTES = {
    "masked": "These scores come from the all-site surrogate with absent sites zeroed: an "
    "estimate of reliance, not the error of a model trained on those sites (--verify N "
    "retrains).",
    "finetune": "These scores come from the any-subset surrogate fine-tuned on each "
    "placement's sites (--verify N retrains from scratch).",
    "retrain": "These scores come from a surrogate trained on each placement's sites alone, "
    "on the validation subjects (--verify N compares on the test subjects with statistics).",
}


def prepare(
    data: DataConfig | Mapping | str | PoseDataset | None = None,
    surrogate: SurrogateConfig | Mapping | str | None = None,
    scorer: ScorerConfig | Mapping | str | None = None,
    *,
    seed: int = 0,
    compute: ComputeConfig | Mapping | None = None,
) -> Workbench:
    """Load data, split by subject, cut windows, train (or load) a surrogate, build a scorer.

    Parameters
    ----------
    data : DataConfig, mapping, str or PoseDataset, optional
        Where the motion comes from and how it is windowed
        (:class:`~placement.run.config.DataConfig`; a string is its ``source``, a PoseDataset
        your own data).  Default: the built-in synthetic dataset.
    surrogate : SurrogateConfig, mapping or str, optional
        The pose model and its training; a string is its ``architecture``.
    scorer : ScorerConfig, mapping or str, optional
        How candidates are scored; a string is its ``kind``.  ``"retrain"`` trains no
        whole-pool surrogate.
    seed : int
        Seeds data synthesis, the split and training.
    compute : ComputeConfig or mapping, optional
        Device, precision, threads, cache and progress bars.

    Returns
    -------
    Workbench
    """
    data_cfg = section(DataConfig, data, "source")
    surrogate_cfg = section(SurrogateConfig, surrogate, "architecture")
    scorer_cfg = section(ScorerConfig, scorer, "kind")
    compute_cfg = section(ComputeConfig, compute)
    check_seed_value(seed)
    # this machine checked before any data; the seed's streams and the threads in force
    with runtime.command(compute_cfg.threads), runtime.using(compute_cfg.resolve(seed=seed)):
        dataset = load_data(data_cfg, runtime.current().seeds.data)
        return _prepare_loaded(dataset, data_cfg, surrogate_cfg, scorer_cfg, compute_cfg)


def load_data(
    data: DataConfig,
    seed: int = 0,
    pool: str | None = None,
) -> PoseDataset:
    """The dataset a data section names (a synthesised ``pool`` name joins its parameters).

    The cache in force (:mod:`placement.runtime`: a run's ``compute.cache_dir``, ``None`` the
    default cache, ``""`` none) goes to a source that caches what it makes (the built-in
    data, AMASS's synthesis) unless ``data.params`` sets its own."""
    if isinstance(data.source, PoseDataset):
        return data.source
    data.resolve()  # its files exist here
    params = dict(data.params)
    if pool is not None:
        params["pool"] = pool
    with runtime.settings(progress=params.pop("progress", None)):  # the loader's own bars
        return load_dataset(data.source, seed=seed, body=data.body,
                            cache_dir=runtime.current().cache_dir, **params)  # fmt: skip


def generated_pool(data: DataConfig, pool: str | None = None):
    """The site pool of the built-in synthetic data a data section asks for, known from its
    parameters before any motion is made; ``None`` for every other source."""
    if data.source != "synthetic":
        return None
    from placement.body.pools import pool_from_spec

    return pool_from_spec(pool or data.params.get("pool", "joints"))


def split_data(dataset: PoseDataset, data: DataConfig, seed: int = 0):
    """``(train, val, test, subjects)``: ``dataset`` split by subject and windowed as the data
    section ``data`` says."""
    return dataset.split_windows(
        data.window,
        data.stride,
        normalization=data.normalization,
        split=data.split,
        seed=seed,
        store=data.window_store,
        split_by=data.split_by,
        val_stride=data.validation_stride,
    )


def _split_notes(data: DataConfig) -> list[str]:
    """What a user should know of the split: a split in time tests the same people."""
    if data.split_by != "time":
        return []
    val, test = data.split
    return [f"split in time: each recording's first {1 - val - test:.0%} trains, the next "
            f"{val:.0%} validates, the last {test:.0%} tests; the errors are on new motion of "
            f"the same subjects, not on new people"]  # fmt: skip


def _prepare_loaded(
    dataset: PoseDataset,
    data: DataConfig,
    surrogate: SurrogateConfig,
    scorer: ScorerConfig,
    compute: ComputeConfig,
) -> Workbench:
    """The workbench over a loaded dataset, in the runtime in force (its seed streams split
    the data and train the surrogate)."""
    from placement.scorers.build import surrogate_training
    from placement.scorers.kinds import build_scorer
    from surrogates.training import TrainConfig

    rt = runtime.current()
    seed = rt.seeds.data
    train_w, val_w, test_w, subjects = split_data(dataset, data, seed)
    if val_w is None:
        raise InputError(
            f"no validation windows: the search scores placements on them; give the validation "
            f"split a share (--set data.split=[0.2,{data.split[1]:g}])"
        )
    device = str(rt.device)
    the_scorer = build_scorer(
        scorer.kind, train_w, val_w, data=data, surrogate=surrogate, scorer=scorer
    )
    model = getattr(the_scorer, "model", None)
    info = getattr(the_scorer, "training", {}) or {}
    tcfg = TrainConfig.from_dict(
        surrogate_training(surrogate), seed=rt.seeds.training, any_subset=surrogate.any_subset
    )
    label = data.source if isinstance(data.source, str) else dataset.name
    config = {
        "dataset": label,
        "dataset_params": dict(data.params),
        "body": data.body,
        "surrogate": surrogate.architecture,
        "size": surrogate.size,
        "any_subset": surrogate.any_subset,
        "surrogate_config": model.config if model is not None else None,
        "train": asdict(tcfg),
        "window": data.window,
        "stride": data.stride,
        "val_stride": data.validation_stride,
        "split": list(data.split),
        "split_by": data.split_by,
        "normalization": data.normalization,
        "objective": scorer.objective,
        "seed": seed,
        "split_subjects": subjects,
        "device": device,
        "precision": compute.precision,
        "sensors": data.sensors,
        "draws": data.draws,
        "scorer": the_scorer.describe(),
        "data_notes": list(dataset.notes) + _split_notes(data),
    }
    sections = {"data": data, "surrogate": surrogate, "scorer": scorer, "compute": compute}
    return Workbench(dataset, train_w, val_w, test_w, model, the_scorer, info, config, sections, rt)


def check_seed_value(seed: Any) -> None:
    from strategies.base import check_seed

    try:
        check_seed(seed)
    except InputError as exc:
        raise ConfigError("problem.seed", str(exc)) from None


def select_sensors(
    k: int,
    strategy: str | Any = "forward",
    *,
    data: DataConfig | Mapping | str | PoseDataset | None = None,
    surrogate: SurrogateConfig | Mapping | str | None = None,
    scorer: ScorerConfig | Mapping | str | None = None,
    constraints: Constraints | Mapping | None = None,
    problem: SearchProblem | Mapping | None = None,
    verify: int | Mapping | Any = None,
    nested: bool = False,
    surrogates: int = 1,
    compute: ComputeConfig | Mapping | None = None,
    seed: int = 0,
    workbench: Workbench | None = None,
) -> Selection:
    """Choose ``k`` sensor sites with a search strategy.

    Every input is checked before any data is synthesised or loaded, and what needs the
    data (site names, k against the pool) right after loading, before the surrogate trains:
    a mistake costs seconds, not minutes.  Each section may be given as its config object or
    as a mapping of its fields (:mod:`placement.run.config`, ``docs/run-files.md``).

    Parameters
    ----------
    k : int
        Number of sensors (1 <= k <= pool size).
    strategy : str or Strategy
        A registered strategy (``imuopt strategies`` lists them), a
        :class:`~placement.run.config.StrategyConfig` (name and parameters) or a strategy
        instance, registered or not (``MyStrategy(alpha=2)``); ``"ablation"`` is the paper's.
    data : DataConfig, mapping, str or PoseDataset, optional
        The dataset and its windows; a string is the source (``"amass:PATH"``), a
        PoseDataset your own data (:func:`placement.data.datasets.from_arrays`).
    surrogate : SurrogateConfig, mapping or str, optional
        The pose model that scores candidates; a string is its architecture (``"birnn"``).
    scorer : ScorerConfig, mapping or str, optional
        How candidates are scored (``"masked"``, ``"retrain"``) and the objective.
    constraints : Constraints or mapping, optional
        ``required``, ``forbidden``, ``groups``, ``site_cost``, ``max_cost``.
    problem : SearchProblem or mapping, optional
        The rest of the search problem: ``pool``, ``zones``, ``budget``, ``references``
        (its ``k`` and ``seed`` are this call's).
    verify : int, mapping or VerifyConfig, optional
        Verify by retraining (:mod:`placement.evaluation.verify`): successive halving over the
        ``verify`` best placements, then the winner against the runner-up and the references
        on the test subjects, with statistics; the verified placement is returned.
    nested : bool
        Also build the upgrade path of 1..k sensors, each step adding one site
        (:func:`placement.evaluation.nested.nested_path`).
    surrogates : int
        Surrogates (seeds from ``seed`` on) the search is repeated on; ``sensitivity`` then
        gives each site's share of their choices (:mod:`placement.evaluation.near_best`).
    compute : ComputeConfig or mapping, optional
        Device, precision, threads, cache and progress bars.
    seed : int
        Seeds data synthesis, the split, training and the search.
    workbench : Workbench, optional
        Reuse data, surrogate and scorer from :func:`prepare` (then give no ``data``,
        ``surrogate``, ``scorer`` or ``compute``).

    Returns
    -------
    Selection
        ``sites``, ``score``, ``importances``/``ranking``, ``references``, ``cost``, ``seed``,
        ``config`` (``config["run"]`` reruns it: :func:`run`), ``near_best`` (placements not
        shown worse, core and interchangeable sites), ``verification``, ``sensitivity``.

    Examples are in ``docs/getting-started.md`` and ``docs/strategies.md``.
    """
    sections = _run_sections(data, surrogate, scorer, compute, workbench)
    config = RunConfig(
        problem=_problem(k, seed, constraints, problem),
        strategy=_strategy_section(strategy),
        verify=verify,
        nested=nested,
        surrogates=surrogates,
        **sections,
    )
    return run(config, workbench=workbench)


def _run_sections(data, surrogate, scorer, compute, workbench) -> dict[str, Any]:
    if workbench is None:
        return {"data": data, "surrogate": surrogate, "scorer": scorer, "compute": compute}
    given = [n for n, v in (("data", data), ("surrogate", surrogate), ("scorer", scorer),
                            ("compute", compute)) if v is not None]  # fmt: skip
    if given:
        raise InputError(
            f"a workbench already holds its data, surrogate, scorer and compute settings; "
            f"drop {', '.join(given)}= or drop workbench="
        )
    if not workbench.sections:
        raise InputError("this workbench was not made by prepare(); make it with prepare()")
    return dict(workbench.sections)


def _problem(k, seed, constraints, problem) -> SearchProblem:
    if isinstance(problem, SearchProblem):
        fields_ = {f: getattr(problem, f) for f in ("pool", "zones", "budget", "references")}
        if problem.constraints:
            fields_["constraints"] = problem.constraints
    else:
        fields_ = dict(problem or {}) if isinstance(problem, Mapping) or problem is None else None
        if fields_ is None:
            raise ConfigError("problem", f"must be a SearchProblem or a mapping; got {problem!r}")
        for name, where in (("k", "select_sensors' first argument"), ("seed", "seed=")):
            if name in fields_:
                raise ConfigError(f"problem.{name}", f"give it as {where}")
    if constraints is not None:
        if fields_.get("constraints"):
            raise ConfigError("problem.constraints", "given twice: drop constraints= or this")
        fields_["constraints"] = constraints
    return section(SearchProblem, {"k": k, "seed": seed, **fields_})


def _strategy_section(strategy) -> Any:
    from strategies.base import Strategy

    if isinstance(strategy, type) and issubclass(strategy, Strategy):
        raise ConfigError("strategy", f"pass an instance, {strategy.__name__}(), not the class")
    if isinstance(strategy, Strategy):
        strategy.validate()
        return strategy
    return section(StrategyConfig, strategy, "name")


def run(config: RunConfig | Mapping, *, workbench: Workbench | None = None) -> Selection:
    """Run a :class:`~placement.run.config.RunConfig` (or a mapping of its sections, e.g. a
    parsed run file, or a selection's ``config["run"]``): the whole main path.

    With ``workbench``, its data, surrogate and scorer are used, and ``config``'s sections
    of those must be the ones it was prepared from.
    """
    if not isinstance(config, RunConfig):
        config = RunConfig.from_dict(config)
    if workbench is not None:
        for name, value in workbench.sections.items():
            if getattr(config, name) != value:
                raise ConfigError(name, "differs from the workbench's; drop the workbench")
    # threads resolved as the CLI resolves them: the same count for the same run file
    with runtime.command(config.compute.threads):
        resolved = config.resolve()
        if workbench is not None and workbench.runtime is not None:
            # the workbench's data and surrogate streams, searched with the run's own seed
            made = workbench.runtime.seeds
            if made.seed != config.problem.seed:
                resolved = replace(resolved, seeds=replace(made, search_seed=config.problem.seed))
        with runtime.using(resolved):
            return _run(config, workbench)


def _run(config: RunConfig, workbench: Workbench | None) -> Selection:
    start = time.perf_counter()
    problem = config.problem
    if workbench is None:
        known = generated_pool(config.data, problem.synthesised_pool)
        if known is not None:  # the built-in data's pool is known before it is made
            _problem_on_pool(problem, known, required_sites(config.data.normalization))
        dataset = load_data(config.data, runtime.current().seeds.data, problem.synthesised_pool)
        data_seconds = time.perf_counter() - start
        full_pool = dataset.pool
        needed = required_sites(config.data.normalization)
    else:
        full_pool, needed = workbench.scorer.pool, workbench.scorer.required_sites
        data_seconds = 0.0
    the_pool, constraints = _problem_on_pool(problem, full_pool, needed)
    if workbench is None:
        workbench = _prepare_loaded(
            dataset, config.data, config.surrogate, config.scorer, config.compute
        )
    strat = config.strategy_instance()
    sel = strat.select(
        workbench.scorer,
        problem.k,
        pool=the_pool,
        constraints=constraints,
        budget=Budget(**problem.budget) if problem.budget else None,
        seed=runtime.current().seeds.search,
    )
    _score_references(sel, workbench.scorer, problem.references)
    _near_best_into(sel, workbench.scorer)
    if config.surrogates > 1:
        _sensitivity_into(sel, workbench, config, the_pool, constraints)
    sel.config = {
        "run": config.to_dict(),
        "resolved": _resolved(sel.config, workbench, config.compute),
        "surrogate_training": _training_summary(workbench.training),
        "scores_note": SCORES_NOTES.get(config.scorer.kind),
    }
    if workbench.training and not workbench.training.get("cached", False):
        sel.cost["trainings"] = sel.cost.get("trainings", 0) + 1  # the surrogate it trained
    sel.cost["data_seconds"] = round(data_seconds, 3)
    if config.nested:
        _nested_into(sel, workbench, strat, the_pool, constraints, problem)
    if config.verify is not None:
        _verify_into(sel, workbench, config.verify, constraints)
    sel.cost["total_seconds"] = round(time.perf_counter() - start, 3)
    return sel


def _near_best_into(sel: Selection, scorer: Scorer) -> None:
    """The near-best placements, core and interchangeable sites
    (:mod:`placement.evaluation.near_best`), from the search's own scores; its time joins the
    cost."""
    from placement.evaluation.near_best import near_best

    sel.near_best = near_best(sel, scorer)
    sel.cost["near_best_seconds"] = sel.near_best["seconds"]


def _sensitivity_into(sel: Selection, wb: Workbench, config: RunConfig, pool, constraints):
    """The search repeated on ``config.surrogates - 1`` more surrogates
    (:func:`placement.evaluation.near_best.surrogate_sensitivity`); their trainings join the
    cost."""
    from placement.evaluation.near_best import surrogate_sensitivity

    sections = wb.scorer_sections()
    problem = config.problem
    search = {
        "pool": pool,
        "constraints": constraints,
        "budget": Budget(**problem.budget) if problem.budget else None,
        "seed": runtime.current().seeds.search,
    }
    start = time.perf_counter()
    sel.sensitivity = surrogate_sensitivity(
        sel, wb.train, wb.val, wb.scorer.windows, config.strategy_instance, config.surrogates,
        search=search, surrogate=sections["surrogate"], compute=config.compute,
    )  # fmt: skip
    trained = sum(r["cached"] is False for r in sel.sensitivity["surrogates"])
    sel.cost["trainings"] = sel.cost.get("trainings", 0) + trained
    sel.cost["sensitivity_seconds"] = round(time.perf_counter() - start, 3)


#: what a workbench's record adds to the run configuration: resolved here, from the data
_RESOLVED_DATA = ("dataset", "split_subjects", "val_stride", "data_notes")


def _resolved(search: Mapping[str, Any], wb: Workbench, compute: ComputeConfig) -> dict:
    """What a run resolved its configuration to, beside ``RunConfig.to_dict()`` (which holds
    what was asked, once): the search's parameters with their defaults, pool, constraints
    (zones applied) and budget; the scorer; the dataset's label, splits and notes; the
    surrogate's network and training; the device and host; the seed of each random
    stream."""
    main = wb.config
    # the training's seed, device and any-subset flag are the run's (problem.seed, the
    # device below, surrogate.any_subset): recorded there, once
    train = {k: v for k, v in main["train"].items() if k not in ("seed", "device", "any_subset")}
    return {
        "search": {k: search[k] for k in ("params", "pool", "constraints", "budget", "progress")},
        "scorer": search["scorer"],
        "data": {k: main[k] for k in _RESOLVED_DATA},
        "surrogate": {"network": main["surrogate_config"], "train": train},
        "device": main["device"],
        "host": _host_record(compute, main),
        "seeds": runtime.current().seeds.to_dict(),
    }


def _host_record(compute: ComputeConfig, main: Mapping[str, Any]) -> dict[str, Any]:
    """What the run computed on, beside its settings: the thread setting and the count it
    resolved to, the CPU, torch's version and the device the scorer's record ``main`` names.
    The same command, seed and run file give the same sites and scores on a host with the
    same record (docs/reproducibility.md)."""
    import torch

    # the command's thread count in force (runtime.command), on the scorer's device
    host = replace(runtime.current(), device=torch.device(main.get("device", "cpu"))).host()
    return {**host, "threads_setting": compute.threads or "auto"}


def _problem_on_pool(problem: SearchProblem, full_pool, needed: frozenset[str]):
    """The search pool and constraints on the dataset's pool: the checks that need the data."""
    from strategies.base import check_k, constraints_for_pool, search_pool, with_required_sites

    pool = None if problem.synthesised_pool else problem.pool
    try:
        the_pool = search_pool(full_pool, pool)
    except (InputError, KeyError) as exc:
        raise ConfigError("problem.pool", exc.args[0] if exc.args else str(exc)) from None
    constraints = Constraints.from_dict(problem.constraints)
    if problem.zones is not None:
        constraints = _with_zones(constraints, full_pool, problem.zones)
    if not needed <= set(the_pool.names):
        raise ConfigError(
            "problem.pool",
            f"root-relative features are relative to the pelvis sensor, so the search pool "
            f"{list(the_pool.names)} must hold {sorted(needed)}: add it to the pool, or use "
            f"normalization='global'",
        )
    constraints = with_required_sites(constraints, needed)
    _check_references(full_pool, problem.references, needed)
    try:
        check_k(problem.k, len(the_pool))
    except InputError as exc:
        raise ConfigError("problem.k", str(exc)) from None
    on_pool = constraints_for_pool(constraints, full_pool, the_pool)
    if problem.zones is not None and len(on_pool.allowed(full_pool)) < problem.k:
        raise ConfigError(
            "problem.zones",
            f"the zones {problem.zones} hold {len(on_pool.allowed(full_pool))} sites of the "
            f"search pool, fewer than k={problem.k}: add zones or lower k",
        )
    on_pool.check_feasible(full_pool, problem.k)
    return the_pool, constraints


def _score_references(sel: Selection, scorer: Scorer, references: Sequence[str]) -> None:
    pool = scorer.pool
    named = {**pool.named_presets(), f"all{len(pool)}": pool.names}
    for name in references:
        name = f"all{len(pool)}" if name == "all" else name
        if name in named:
            cand = Candidate.from_sites(pool, named[name])
            sel.references[name] = {"sites": list(cand.sites), "score": scorer.score_one(cand)}


def _nested_into(sel, wb, strat, the_pool, constraints, problem) -> None:
    from placement.evaluation.nested import nested_path, runs_remotely

    before = wb.scorer.cost.evaluations
    sel.nested = nested_path(
        wb.scorer,
        problem.k,
        strat,
        pool=the_pool,
        constraints=constraints,
        seed=runtime.current().seeds.search,
    )
    here = wb.scorer.cost.evaluations - before
    # searches on a cluster evaluated on their own copies of the scorer
    away = sum(s["search_evaluations"] for s in sel.nested)
    sel.cost["nested_evaluations"] = here + (away if runs_remotely(wb.scorer) else 0)


def stability(
    k: int,
    strategy: str | Mapping | StrategyConfig = "forward",
    *,
    data: DataConfig | Mapping | str | PoseDataset | None = None,
    surrogate: SurrogateConfig | Mapping | str | None = None,
    problem: SearchProblem | Mapping | None = None,
    resamples: int = 10,
    threshold: float = 0.8,
    seed: int = 0,
    compute: ComputeConfig | Mapping | None = None,
):
    """How often each site is chosen when the training subjects are resampled
    (:func:`placement.evaluation.stability.selection_stability`): ``resamples`` surrogates, one
    search each, on the same validation subjects.  The sections are those of :func:`select_sensors`
    (``problem`` gives the ``pool`` and ``constraints``).  Returns a
    :class:`~placement.evaluation.stability.StabilityResult`."""
    from placement.evaluation.stability import selection_stability

    run = RunConfig(
        data=section(DataConfig, data, "source"),
        surrogate=section(SurrogateConfig, surrogate, "architecture"),
        problem=_problem(k, seed, None, problem),
        strategy=section(StrategyConfig, strategy, "name"),
        compute=section(ComputeConfig, compute),
    )
    with runtime.command(run.compute.threads), runtime.using(run.resolve()):
        seeds = runtime.current().seeds
        dataset = load_data(run.data, seeds.data)
        train_w, val_w, _, _ = split_data(dataset, run.data, seeds.data)
        return selection_stability(run, train_w, val_w, resamples=resamples, threshold=threshold)


def _check_references(pool, references: Sequence[str], needed: frozenset[str]) -> None:
    """Refuse a named reference placement that lacks a site every placement needs."""
    named = pool.named_presets()
    for name in references:
        missing = sorted(needed - set(named.get(name, needed)))
        if missing:
            raise ConfigError(
                "problem.references",
                f"reference {name!r} lacks {missing}, which every placement needs here "
                f"(root-relative features are relative to the pelvis sensor); drop it from "
                f"references or use normalization='global'",
            )


def _with_zones(constraints: Constraints, full_pool, zones) -> Constraints:
    from placement.body.pools import zone_constraints

    try:
        extra = zone_constraints(full_pool, zones)
    except InputError as exc:
        raise ConfigError("problem.zones", str(exc)) from None
    d = constraints.to_dict()
    d["forbidden"] = sorted(set(d["forbidden"]) | set(extra["forbidden"]))
    d["groups"] = d["groups"] + extra["groups"]
    return Constraints.from_dict(d)


def _verify_into(sel: Selection, wb: Workbench, config, constraints) -> None:
    from placement.evaluation.verify import verify

    sections = wb.scorer_sections()
    if wb.test is wb.val:
        raise ConfigError(
            "data.split",
            "verification compares placements on held-out test subjects, and this split has "
            "none; give the test split a share (split = [val, test] with test > 0)",
        )
    start = time.perf_counter()
    test, data = wb.test, sections["data"]
    sensors = data.sensors
    if sensors is not None:  # tested on real sensors' readings, like the search
        test = test.with_errors(sensors, data.draws, runtime.current().seeds.test_draws)
    result = verify(sel, wb.scorer, test, config, train=wb.train, val=wb.val, **sections,
                    constraints=constraints)  # fmt: skip
    result["test"]["sensors"] = sensors
    result["test"]["draws"] = test.draws
    result["cost"]["seconds"] = round(time.perf_counter() - start, 3)
    winner = Candidate.from_sites(wb.scorer.pool, result["winner"])
    if winner.sites != sel.sites:
        sel.sites = winner.sites
        sel.score = wb.scorer.score_one(winner)
    sel.verification = result
    sel.cost["trainings"] = sel.cost.get("trainings", 0) + result["cost"]["trainings"]


def _training_summary(info: Mapping[str, Any]) -> dict[str, Any]:
    hist = info.get("history", [])
    best = info.get("best_epoch", -1)
    return {
        "cached": info.get("cached", False),
        "epochs": len(hist),
        "best_epoch": best,
        "train_loss": hist[best]["train_loss"] if hist else None,
        "val_loss": info.get("best_val_loss"),
        "seconds": info.get("seconds"),
        "device": info.get("device"),
        "threads": info.get("threads"),
        "key": info.get("key"),
    }
