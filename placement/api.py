"""The public API: ``select_sensors(k, strategy)`` and the pieces it is made of.

This module and the CLI are the composition root: they find strategies, surrogates, scorers,
datasets and bodies by name through :mod:`placement.core.registry`, importing them only when
asked.  Every input is checked before the expensive work (training) starts.
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from placement.compute import check_precision, resolve_device
from placement.core import registry
from placement.core.cache import resolve_cache_dir
from placement.core.candidates import Candidate
from placement.core.constraints import Constraints
from placement.core.errors import IncompatibleError, InputError
from placement.core.scoring import Scorer
from placement.core.selection import Selection
from placement.data.datasets import PoseDataset
from placement.data.windows import Windows, required_sites

#: How subjects are split into (validation, test) fractions when a source prescribes no split.
DEFAULT_SPLIT = (0.2, 0.2)


def load_dataset(
    spec: str | PoseDataset,
    *,
    seed: int = 0,
    body: str | None = None,
    progress: bool = False,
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
    it receives ``seed``, ``body`` and ``progress`` when it has parameters of those names.
    ``params`` go to it as keywords.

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
    loader, path = _dataset_source(spec)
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
        kwargs.setdefault("progress", progress)
    body_value = parse_body(body)
    if "body" in sig.parameters:
        kwargs["body"] = body_value
    elif body not in (None, "", "skeleton"):
        raise InputError(
            f"--body {body!r} is only used by datasets synthesised on a body model (amass:PATH); "
            f"dataset {spec!r} does not use it: drop --body or choose such a dataset"
        )
    return loader(path, **kwargs) if path else loader(**kwargs)


def _dataset_source(spec: str):
    """The registered loader for ``spec`` and its PATH part (``""`` when none)."""
    if not isinstance(spec, str):
        raise InputError(f"a dataset is a spec string or a PoseDataset; got {type(spec).__name__}")
    kind, _, path = spec.partition(":")
    loader = _plugin("dataset", kind, spec, "as NAME or NAME:PATH, or pass a PoseDataset")
    first = next(iter(inspect.signature(loader).parameters.values()), None)
    needs_path = (
        first is not None
        and first.default is inspect.Parameter.empty
        and first.kind
        in (
            inspect.Parameter.POSITIONAL_ONLY,
            inspect.Parameter.POSITIONAL_OR_KEYWORD,
        )
    )
    if needs_path and not path:
        raise InputError(f"dataset {kind!r} needs a path: use '{kind}:PATH'")
    if path and not needs_path:
        raise InputError(f"dataset {kind!r} takes no path; use '{kind}'")
    return loader, path


def parse_body(spec: str | None) -> Any:
    """The value a dataset's ``body`` argument receives for a body spec ``NAME[:PATH]``.

    ``None``/``""``/``"skeleton"`` give ``None`` (the built-in skeleton); ``"smpl:PATH"`` the
    SMPL model file found at PATH (entry-point group ``imuoptimize.bodies``).
    """
    if spec in (None, "", "skeleton"):
        return None
    kind, _, path = str(spec).partition(":")
    make = _plugin("body", kind, spec, "e.g. 'skeleton' or 'smpl:PATH'")
    return make(path or None)


def _plugin(kind: str, name: str, spec: str | None = None, hint: str = ""):
    """A registered plug-in, or an :class:`InputError` naming the registered ones."""
    try:
        return registry.load(kind, name)
    except KeyError as exc:
        raise InputError(
            f"unknown {kind} {spec or name!r}; registered: {', '.join(registry.names(kind))}"
            + (f" ({hint})" if hint else "")
        ) from exc


def evaluate(
    surrogate: Any, windows: Windows, batch_size: int = 256, *, convention: Any = "transpose"
) -> dict[str, float]:
    """Metrics of a trained surrogate on windows over the same pool (e.g. real IMUs), under a
    metric ``convention`` (:mod:`placement.conventions`; TransPose/PIP's by default)."""
    from surrogates.evaluation import evaluate as _evaluate

    return _evaluate(surrogate, windows, batch_size, convention=convention)


@dataclass
class Workbench:
    """Everything the main path builds before a strategy runs: data, surrogate, scorer."""

    dataset: PoseDataset
    train: Windows
    val: Windows
    test: Windows
    surrogate: Any
    scorer: Scorer
    training: dict[str, Any]
    config: dict[str, Any] = field(default_factory=dict)
    #: what scorers of other fidelities are built from (verification)
    setup: Any = None


def prepare(
    dataset: str | PoseDataset = "synthetic",
    surrogate: str = "transformer",
    *,
    seed: int = 0,
    size: str = "small",
    any_subset: bool = False,
    window: int = 64,
    stride: int = 32,
    split: tuple[float, float] = DEFAULT_SPLIT,
    normalization: str = "global",
    objective: str = "loc_rot_err",
    scorer: str = "masked",
    train: Mapping[str, Any] | None = None,
    retrain: Mapping[str, Any] | None = None,
    surrogate_params: Mapping[str, Any] | None = None,
    dataset_params: Mapping[str, Any] | None = None,
    body: str | None = None,
    cache_dir: str | Path | None = None,
    progress: bool = True,
    dataset_spec: str | None = None,
    device: str = "auto",
    precision: str = "fp32",
    window_store: str | Path | None = None,
    sensors: Any = None,
    draws: int = 1,
) -> Workbench:
    """Load data, split by subject, cut windows, train (or load) a surrogate, build a scorer.

    Parameters
    ----------
    dataset : str or PoseDataset
        A spec (``"synthetic"``, ``"amass:PATH"``, ...; see :func:`load_dataset`) or your own
        :class:`PoseDataset` (e.g. from :func:`placement.data.datasets.from_arrays`).
    surrogate : str
        A registered surrogate (``"transformer"``, ``"birnn"``).
    seed : int
        Seeds data generation, the split and training.
    size : str
        Surrogate preset: ``"small"`` (CPU-friendly) or ``"paper"``.
    any_subset : bool
        Train with random site masks so the masked scorer is in distribution for any subset.
    window, stride : int
        Window length and stride in frames (60 Hz).
    split : (float, float)
        Fractions of subjects for validation and test, when the source prescribes no split.
    normalization : {"global", "root_relative"}
    objective : str
        Metric the scorer minimises.
    scorer : str
        A registered scorer. ``"masked"``: one surrogate trained on the whole pool, absent
        sites zeroed (cheap). ``"retrain"``: a fresh surrogate per candidate, trained on only
        its sites (slow; the ground truth); no whole-pool surrogate is trained then.
    train : mapping, optional
        Fields of :class:`surrogates.training.TrainConfig` for the whole-pool surrogate.
    retrain : mapping, optional
        Options of the scorer's own constructor (``from_setup``): for ``"retrain"``, each
        candidate's TrainConfig fields (default 5 epochs) and ``n_jobs``.
    surrogate_params, dataset_params : mapping, optional
        Passed to the surrogate constructor and the dataset loader.
    body : str, optional
        ``"skeleton"`` (default) or ``"smpl:PATH"`` for datasets synthesised on bodies (AMASS).
    cache_dir : path, optional
        Trained-model cache (default ``$IMUOPT_CACHE`` or ``~/.cache/imuoptimize``);
        ``""`` disables it.
    progress : bool
    dataset_spec : str, optional
        The spec ``dataset`` was loaded from (with ``body`` and ``dataset_params``), recorded
        in the config when ``dataset`` is passed already loaded.
    device : str
        Where surrogates train and score: ``"auto"`` (CUDA, then Apple MPS, else the CPU) or a
        torch device name (``"cpu"``, ``"cuda:1"``).  A device this machine lacks is refused
        before any work.  The resolved device is recorded in the config.
    precision : {"fp32", "bf16", "fp16"}
        Precision of the whole-pool surrogate's training (autocast; ``train`` may set its
        own) and of scoring forward passes (a copy of the network in that dtype).  ``bf16``
        measured 1.1-2x faster training and about 2x faster scoring on a CPU with AMX
        (docs/performance.md), the objective within about 0.01 deg of fp32's; ``fp16`` needs
        a GPU.
    window_store : path, optional
        A scratch folder for the windows' frames (``train/``, ``val/``, ``test/``, rewritten on
        each call): training then streams memory-mapped batches, so a collection whose windows
        exceed memory still trains (the scorer still holds the validation windows).  See
        :meth:`~placement.data.datasets.PoseDataset.windows`.
    sensors : sensor spec, optional
        Score candidates on real sensors' readings: a profile (``"xsens"``, ``"watch"``,
        ``"phone_pocket"``, ``"earbud"``; :data:`placement.body.sensor_profiles.PROFILES`),
        ``"xsens,left_wrist=watch"`` per site, or a dict of ``ErrorModel`` fields.  The
        surrogate still trains on ideal signals unless ``train={"sensors": ...}``.
    draws : int
        Error-model draws of the validation windows (metrics average over them).
    """
    from placement.body.sensor_profiles import check_sensor_spec
    from placement.scorers.setup import ScorerSetup

    if sensors is not None:
        check_sensor_spec(sensors)

    check_seed_value(seed)
    resolve_cache_dir(cache_dir)
    device = str(resolve_device(device))
    check_precision(precision, device)
    scorer_cls = _scorer_class(scorer)
    registry.load("surrogate", surrogate)  # fail early on an unknown name
    if isinstance(dataset, PoseDataset) and dataset_spec is not None:
        data = dataset  # loaded by select_sensors from dataset_spec, body and dataset_params
    else:
        data = _load(dataset, seed, body, progress, dataset_params)
    train_w, val_w, test_w, subjects = data.split_windows(
        window,
        stride,
        normalization=normalization,
        split=tuple(split),
        seed=seed,
        store=window_store,
    )
    setup = ScorerSetup(
        train_w,
        val_w,
        arch=surrogate,
        size=size,
        any_subset=any_subset,
        surrogate_params=dict(surrogate_params or {}),
        train_config={"precision": precision, **dict(train or {})},
        objective=objective,
        seed=seed,
        cache_dir=cache_dir,
        progress=progress,
        device=device,
        precision=precision,
        sensors=sensors,
        draws=draws,
    )
    the_scorer = scorer_cls.from_setup(setup, **dict(retrain or {}))
    model = getattr(the_scorer, "model", None)
    info = getattr(the_scorer, "training", {}) or {}
    from surrogates.training import TrainConfig

    tcfg = TrainConfig.from_dict(
        setup.train_config, seed=seed, any_subset=any_subset, device=device
    )
    if isinstance(dataset, str):
        label = dataset
    else:
        label = dataset_spec or dataset.name
    config = {
        "dataset": label,
        "dataset_params": dict(dataset_params or {}),
        "body": body or "skeleton",
        "surrogate": surrogate,
        "size": size,
        "any_subset": any_subset,
        "surrogate_config": model.config if model is not None else None,
        "train": asdict(tcfg),
        "window": window,
        "stride": stride,
        "split": list(split),
        "normalization": normalization,
        "objective": objective,
        "seed": seed,
        "split_subjects": subjects,
        "device": device,
        "precision": precision,
        "sensors": sensors,
        "draws": draws,
    }
    config["scorer"] = the_scorer.describe()
    return Workbench(data, train_w, val_w, test_w, model, the_scorer, info, config, setup)


def _load(dataset, seed: int, body, progress: bool, params: Mapping | None) -> PoseDataset:
    """:func:`load_dataset` where ``params`` may set the loader's own ``progress``."""
    params = dict(params or {})
    return load_dataset(
        dataset, seed=seed, body=body, progress=params.pop("progress", progress), **params
    )


def _scorer_class(name: str):
    return _plugin("scorer", name)


def check_seed_value(seed: Any) -> None:
    from strategies.base import check_seed

    check_seed(seed)


def select_sensors(
    k: int,
    strategy: str = "ablation",
    *,
    dataset: str | PoseDataset = "synthetic",
    surrogate: str = "transformer",
    seed: int = 0,
    pool: Sequence[str] | None = None,
    constraints: Constraints | Mapping | None = None,
    budget: Any = None,
    strategy_params: Mapping[str, Any] | None = None,
    references: Sequence[str] = ("dip6", "all"),
    workbench: Workbench | None = None,
    verify: int | Mapping[str, Any] | None = None,
    nested: bool = False,
    zones: Sequence[str] | str | None = None,
    **prepare_kwargs: Any,
) -> Selection:
    """Choose ``k`` sensor sites with a search strategy.

    Every input (k, pool, constraints, budget, strategy and its parameters, seed, cache and
    data) is checked before the surrogate trains, so a mistake costs seconds, not minutes.

    Parameters
    ----------
    k : int
        Number of sensors (1 <= k <= pool size).
    strategy : str
        A registered strategy (``imuopt strategies`` lists them).
    dataset, surrogate, seed, **prepare_kwargs
        See :func:`prepare`.
    pool : sequence of str or str, optional
        Candidate sites (a subset of the dataset's); all by default.  A pool name instead
        (``"surface:100"``, ``"surface"``, ``"joints"``) makes the built-in dataset synthesise
        that pool (:func:`placement.body.surface.pool_from_spec`).
    constraints : Constraints or dict, optional
    budget : strategies.Budget or dict, optional
    strategy_params : mapping, optional
        Constructor arguments of the strategy.
    references : sequence of str
        Presets scored beside the choice, with the same scorer; ``"all"`` is the whole pool
        (reported as ``all24`` for the SMPL joints, ``all17`` for DIP-IMU's sensors).
    workbench : Workbench, optional
        Reuse data, surrogate and scorer from :func:`prepare` instead of building them.
    verify : int or mapping, optional
        Verify by retraining (:func:`placement.verify.verify`): the ``verify`` best distinct
        placements of the search go through successive halving (fine-tune, then retrain) and
        the winner is retrained with several seeds and compared, on the held-out test
        subjects, with the runner-up and the references (paired differences with 95 %
        intervals and p-values).  A mapping gives :class:`placement.verify.VerifyConfig`
        fields (``n``, ``eta``, ``finetune_epochs``, ``retrain_epochs``, ``seeds``,
        ``references``, ``n_jobs``).  The returned placement is then the verified winner, and
        ``Selection.verification`` holds the evidence.
    zones : sequence of str or str, optional
        Wearability zones (``"wrist,pocket,head,shoe"``; :data:`placement.body.surface.ZONES`,
        sided ``left_wrist`` allowed): only sites in these zones, at most one sensor per
        (sided) zone, added to ``constraints``.
    nested : bool
        Also build the upgrade path of 1..k sensors, each step adding one site (greedy
        forward selection), and at each size the best placement the strategy finds without
        nesting, with the paired loss of nesting (``Selection.nested``,
        :func:`placement.nested.nested_path`).  Costs a forward search plus one search per size.

    Returns
    -------
    Selection
        ``sites``, ``score``, ``importances``/``ranking`` where the strategy has them,
        ``references``, ``cost``, ``seed``, the full ``config`` and, with ``verify``,
        ``verification``.

    Examples
    --------
    >>> sel = select_sensors(6, "ablation")          # doctest: +SKIP
    >>> sel.sites                                     # doctest: +SKIP
    """
    from strategies.base import (
        Budget,
        check_k,
        constraints_for_pool,
        search_pool,
        with_required_sites,
    )

    start = time.perf_counter()
    check_seed_value(seed)
    pool = _pool_spec_into(pool, prepare_kwargs, dataset, workbench)
    strategy_cls = registry.load("strategy", strategy)  # KeyError naming the registered ones
    strat = strategy_cls.from_params(strategy_params)
    if isinstance(constraints, Mapping) or constraints is None:
        constraints = Constraints.from_dict(constraints)
    elif not isinstance(constraints, Constraints):
        raise InputError(
            f"constraints must be a Constraints or a dict; got {type(constraints).__name__}"
        )
    if isinstance(budget, Mapping):
        budget = Budget(**budget)
    verify_config = _verify_config(verify, references)
    if workbench is None:
        prepare_kwargs.setdefault("progress", True)
        resolve_cache_dir(prepare_kwargs.get("cache_dir"))
        check_precision(
            prepare_kwargs.get("precision", "fp32"),
            resolve_device(prepare_kwargs.get("device", "auto")),
        )
        _scorer_class(prepare_kwargs.get("scorer", "masked"))
        registry.load("surrogate", surrogate)
        data = _load(
            dataset,
            seed,
            prepare_kwargs.get("body"),
            prepare_kwargs["progress"],
            prepare_kwargs.get("dataset_params"),
        )
        full_pool = data.pool
        split = prepare_kwargs.get("split", DEFAULT_SPLIT)
        if verify_config is not None and not data.preferred_split and split[1] <= 0:
            raise InputError(
                "verification compares placements on held-out test subjects: give the test "
                "split a share (split=(val, test) with test > 0, --split VAL TEST)"
            )
    else:
        data, full_pool = None, workbench.scorer.pool
    # everything a search will check, checked now: before minutes of training
    the_pool = search_pool(full_pool, pool)
    if zones is not None:
        constraints = _with_zones(constraints, full_pool, zones)
    if workbench is not None:
        needed = workbench.scorer.required_sites
    else:  # what the scorer will require (root-relative features: their root sensor)
        needed = required_sites(prepare_kwargs.get("normalization", "global"))
    if not needed <= set(the_pool.names):
        raise InputError(
            f"root-relative features are relative to the pelvis sensor, so the search pool "
            f"{list(the_pool.names)} must hold {sorted(needed)}: add it to the pool, or use "
            f"normalization='global'"
        )
    constraints = with_required_sites(constraints, needed)
    _check_references(full_pool, references, needed)
    check_k(k, len(the_pool))
    constraints_for_pool(constraints, full_pool, the_pool).check_feasible(full_pool, k)
    if workbench is None:
        scorer_name = prepare_kwargs.get("scorer", "masked")
        if not issubclass(_scorer_class(scorer_name), strategy_cls.requires):
            raise IncompatibleError(
                f"the {strategy} strategy needs a {strategy_cls.requires.__name__}; the "
                f"{scorer_name!r} scorer is not one: use scorer='masked'"
            )
        spec = dataset if isinstance(dataset, str) else dataset.name
        wb = prepare(data, surrogate, seed=seed, dataset_spec=spec, **prepare_kwargs)
    else:
        wb = workbench
    progress = prepare_kwargs.get("progress", True)
    sel = strat.select(
        wb.scorer,
        k,
        pool=the_pool,
        constraints=constraints,
        budget=budget,
        seed=seed,
        progress=progress,
    )
    pool_ = wb.scorer.pool
    named = {**pool_.named_presets(), f"all{len(pool_)}": pool_.names}
    for name in references:
        name = f"all{len(pool_)}" if name == "all" else name
        if name in named:
            cand = Candidate.from_sites(pool_, named[name])
            sel.references[name] = {"sites": list(cand.sites), "score": wb.scorer.score_one(cand)}
    sel.config.update({"main": wb.config, "surrogate_training": _training_summary(wb.training)})
    sel.config.update({"zones": zones, "nested": nested})
    if workbench is None and wb.training and not wb.training.get("cached", False):
        sel.cost["trainings"] = sel.cost.get("trainings", 0) + 1  # the surrogate it trained
    if nested:
        from placement.nested import nested_path

        before = wb.scorer.cost.evaluations
        sel.nested = nested_path(
            wb.scorer,
            k,
            strat,
            pool=the_pool,
            constraints=constraints,
            seed=seed,
            progress=progress,
        )
        sel.cost["nested_evaluations"] = wb.scorer.cost.evaluations - before
    if verify_config is not None:
        _verify_into(sel, wb, verify_config, constraints, progress)
    sel.cost["total_seconds"] = round(time.perf_counter() - start, 3)
    return sel


def stability(
    k: int,
    strategy: str = "ablation",
    *,
    dataset: str | PoseDataset = "synthetic",
    surrogate: str = "transformer",
    seed: int = 0,
    resamples: int = 10,
    threshold: float = 0.8,
    window: int = 64,
    stride: int = 32,
    split: tuple[float, float] = DEFAULT_SPLIT,
    dataset_params: Mapping[str, Any] | None = None,
    body: str | None = None,
    train: Mapping[str, Any] | None = None,
    surrogate_params: Mapping[str, Any] | None = None,
    strategy_params: Mapping[str, Any] | None = None,
    pool: Sequence[str] | None = None,
    constraints: Constraints | Mapping | None = None,
    size: str = "small",
    any_subset: bool = False,
    cache_dir: str | Path | None = None,
    progress: bool = True,
    device: str = "auto",
):
    """How often each site is chosen when the training subjects are resampled
    (:func:`placement.stability.selection_stability`): ``resamples`` surrogates, one search
    each, on the same validation subjects.  Returns a
    :class:`~placement.stability.StabilityResult`."""
    from placement.stability import selection_stability

    check_seed_value(seed)
    resolve_cache_dir(cache_dir)
    data = _load(dataset, seed, body, progress, dataset_params)
    if not isinstance(constraints, Constraints):
        constraints = Constraints.from_dict(constraints)
    train_w, val_w, _, _ = data.split_windows(window, stride, split=tuple(split), seed=seed)
    return selection_stability(
        k,
        strategy,
        train_w,
        val_w,
        surrogate=surrogate,
        resamples=resamples,
        threshold=threshold,
        seed=seed,
        strategy_params=strategy_params,
        size=size,
        any_subset=any_subset,
        surrogate_params=surrogate_params,
        train_config=train,
        pool=pool,
        constraints=constraints,
        cache_dir=cache_dir,
        progress=progress,
        device=device,
    )


def _check_references(pool, references: Sequence[str], needed: frozenset[str]) -> None:
    """Refuse a named reference placement that lacks a site every placement needs."""
    named = pool.named_presets()
    for name in references:
        missing = sorted(needed - set(named.get(name, needed)))
        if missing:
            raise InputError(
                f"reference {name!r} lacks {missing}, which every placement needs here "
                f"(root-relative features are relative to the pelvis sensor); drop it from "
                f"references or use normalization='global'"
            )


def _verify_config(verify: Any, references: Sequence[str]):
    """A VerifyConfig from ``verify=N`` or a mapping of its fields (None: no verification)."""
    from placement.verify import VerifyConfig

    if verify is None or verify is False:
        return None
    if isinstance(verify, VerifyConfig):
        return verify
    if isinstance(verify, Mapping):
        fields = set(VerifyConfig.__dataclass_fields__)
        unknown = sorted(set(verify) - fields)
        if unknown:
            raise InputError(
                f"unknown verify options {unknown}; known: {', '.join(sorted(fields))}"
            )
        return VerifyConfig(**{"references": tuple(references), **verify})
    if isinstance(verify, bool) or not isinstance(verify, int):
        raise InputError(f"verify must be a number of candidates or a mapping; got {verify!r}")
    return VerifyConfig(n=verify, references=tuple(references))


def _pool_spec_into(pool, prepare_kwargs: dict, dataset, workbench):
    """A pool *name* (``"surface:100"``, ``"vertices:200"``, ``"joints"``) asks a dataset that
    synthesises IMUs (the built-in one, AMASS) for that pool: it moves into
    ``dataset_params["pool"]``, and the search uses all of it."""
    spec = pool[0] if isinstance(pool, (list, tuple)) and len(pool) == 1 else pool
    if not (isinstance(spec, str) and spec.split(":")[0] in ("surface", "joints", "vertices")):
        return pool
    source = dataset if isinstance(dataset, str) else ""
    if workbench is not None or source.split(":")[0] not in ("synthetic", "amass"):
        raise InputError(
            f"pool {spec!r} is synthesised: it works with the synthetic and AMASS datasets "
            f"(give a dataset's own site names as the pool otherwise)"
        )
    if spec.split(":")[0] != "vertices":
        from placement.body.surface import pool_from_spec

        pool_from_spec(spec)  # a bad name is refused now
    params = dict(prepare_kwargs.get("dataset_params") or {})
    params["pool"] = spec
    prepare_kwargs["dataset_params"] = params
    return None


def _with_zones(constraints: Constraints, full_pool, zones) -> Constraints:
    from placement.body.surface import zone_constraints

    if isinstance(zones, str):
        zones = [z for z in zones.split(",") if z.strip()]
    extra = zone_constraints(full_pool, zones)
    d = constraints.to_dict()
    d["forbidden"] = sorted(set(d["forbidden"]) | set(extra["forbidden"]))
    d["groups"] = d["groups"] + extra["groups"]
    return Constraints.from_dict(d)


def _verify_into(sel: Selection, wb: Workbench, config, constraints, progress: bool) -> None:
    from placement.verify import verify

    if wb.setup is None:
        raise InputError("verification needs a workbench made by prepare() (it holds the setup)")
    if wb.test is wb.val:
        raise InputError(
            "verification compares placements on held-out test subjects, and this split has "
            "none; give the test split a share (split=(val, test) with test > 0)"
        )
    start = time.perf_counter()
    test, setup = wb.test, wb.setup
    if setup.sensors is not None:  # tested on real sensors' readings, like the search
        test = test.with_errors(setup.sensors, setup.draws, setup.seed + 1)
    result = verify(sel, setup, wb.scorer, test, config, constraints=constraints, progress=progress)
    result["test"]["sensors"] = setup.sensors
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
    }
