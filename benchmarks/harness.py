"""The benchmark harness: datasets × groups × architectures × strategies × k × seeds.

Three phases, every run a record in a :class:`~benchmarks.store.ResultStore` (skipped when its
record exists, so a killed benchmark resumes where it stopped):

1. **search**: each strategy picks k sites with the masked scorer on the group's validation
   windows (surrogates train once per dataset and architecture, on the whole training split);
2. **validate**: every chosen placement and the references (all sites, ``dip6``, the paper's two
   sixes, a random placement) get a fresh surrogate trained on only their sites, with the same
   budget for all, for each validation seed; it is scored on every group's held-out *test*
   windows, and its deployment cost is measured (sensors, site cost, parameters, latency);
3. **fidelity**: over sampled candidates, rank correlation between the masked scorer (full-pool
   and any-subset surrogates) and the retrain scorer.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

import placement
from placement import runtime
from placement.core.candidates import Candidate
from placement.core.constraints import Constraints
from placement.core.io import atomic_write_text, json_default
from placement.data.windows import Windows
from placement.evaluation.near_best import near_best
from placement.executors import job_threads, run_jobs
from placement.metrics import per_window_errors
from placement.run.api import load_data, split_data
from placement.scorers import MaskedScorer
from placement.scorers.retrain import RetrainScorer
from surrogates.evaluation import model_device, predict_batched
from surrogates.model import build_surrogate
from surrogates.training import TrainConfig, fit, train_surrogate

from .config import (
    BenchmarkConfig,
    DatasetEntry,
    build_strategy,
    check_against_pool,
    load_config,
    strategy_name,
)
from .stats import rank_correlations
from .store import ResultStore, run_id

#: metrics whose per-window test errors validation records keep (for paired statistics)
PAIRED_METRICS = ("loc_rot_err", "ang_err", "pos_err", "sip_err")
#: what a search record keeps of its near-best analysis (placement.evaluation.near_best)
NEAR_BEST_KEYS = ("placements", "core", "interchangeable", "alternatives", "tie", "n_sequences")


def group_windows(w: Windows, spec: DatasetEntry, members: list[str]) -> Windows:
    """The windows of one group (all when ``members`` is empty)."""
    if not members:
        return w
    labels = {"activity": w.activities, "dataset": w.sources, "subject": w.subjects}[spec.group_by]
    return w.select(np.nonzero(np.isin(labels, members))[0])


def latency_ms_per_frame(model, n_sites: int, window: int, repeats: int = 7) -> float:
    """Fastest of ``repeats`` forward passes over a batch of 8 windows, per frame (the minimum
    is the least disturbed by other work on the machine), on the model's device."""
    dev = model_device(model)
    x = torch.randn(8, window, n_sites * 12, device=dev)
    model.predict(x)
    model.predict(x)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        model.predict(x)
        if dev.type == "cuda":
            torch.cuda.synchronize(dev)
        times.append(time.perf_counter() - start)
    return float(np.min(times)) / (8 * window) * 1000.0


def random_placement(
    rng: np.random.Generator, pool, k: int, required: Sequence[str] = ()
) -> tuple[str, ...]:
    """``k`` seeded random sites of ``pool`` in pool order, ``required`` among them (without
    required sites the draw is the one earlier versions made)."""
    wanted = set(required)
    required = [n for n in pool.names if n in wanted]
    if k < len(required):
        raise ValueError(f"k = {k} is smaller than the {len(required)} required sites {required}")
    others = [n for n in pool.names if n not in wanted]
    drawn = rng.choice(others, k - len(required), replace=False) if others else []
    return tuple(sorted([*required, *drawn], key=pool.names.index))


def reference_placements(
    pool, k_values, references, seed: int = 0, required: Sequence[str] = ()
) -> dict[str, tuple[str, ...]]:
    """The reference placements by label; every one holds ``required`` (named ones that do
    not are refused)."""
    named = {**pool.named_presets(), f"all{len(pool)}": pool.names}
    out = {}
    for ref in references:
        if ref == "random" or ref.startswith("random:"):
            # "random:N": N seeded random placements per k (e.g. for rank agreement)
            count = int(ref.partition(":")[2] or 1)
            rng = np.random.default_rng(seed)
            for k in k_values:
                for i in range(count):
                    sites = random_placement(rng, pool, k, required)
                    out[f"random{k}" + (f"_{i}" if i else "")] = sites
        elif ref == "all":
            out[f"all{len(pool)}"] = pool.names
        elif ref in named:
            out[ref] = tuple(named[ref])
    for label, sites in out.items():
        missing = sorted(set(required) - set(sites))
        if missing:
            raise ValueError(
                f"reference {label!r} lacks the required sites {missing}; drop it from the "
                f"config's references"
            )
    return out


def run_benchmark(
    config: BenchmarkConfig | str | Path,
    out: str | Path,
    *,
    progress: bool = True,
    log: Callable[[str], None] = print,
) -> ResultStore:
    """Run (or resume) every phase of ``config`` (a grid, or a TOML path or shipped name);
    results go to ``out/records``."""
    if not isinstance(config, BenchmarkConfig):
        config = load_config(config)
    store = ResultStore(out)
    digest = config.digest()
    atomic_write_text(
        Path(out) / "config.json",
        json.dumps({**config.to_dict(), "digest": digest}, indent=1, default=json_default),
    )
    start = time.perf_counter()
    counts = {"done": 0, "skipped": 0}
    # the grid's cache holds its surrogates and retrainings; its executor runs the
    # validation retrainings
    with runtime.settings(cache_dir=Path(out) / "cache", executor=config.executor):
        for ds in config.datasets:
            _run_entry(config, ds, store, digest, counts, progress, log)
    log(
        f"benchmark {config.name!r}: {counts['done']} runs done, {counts['skipped']} already "
        f"finished, {time.perf_counter() - start:.0f} s"
    )
    return store


def _run_entry(config, ds, store, digest, counts, progress, log) -> None:
    """Every phase of dataset entry ``ds``: its searches, validations and fidelity, per
    architecture."""
    data, (train_w, val_w, test_w) = entry_windows(config, ds)
    train_w, val_w, real_w = extra_and_real_windows(config, ds, train_w, val_w, log)
    pool = data.pool
    if real_w is not None and real_w.pool.names != pool.names:
        pool, (train_w, val_w, test_w, real_w) = on_real_sites(
            ds, pool, (train_w, val_w, test_w, real_w), log
        )
    for note in check_against_pool(config, ds, pool):  # before anything trains on it
        log(f"[{ds.name}] note: {note}")
    if ds.data.sensors is not None:  # real sensors' readings to search and test on
        val_w = val_w.with_errors(ds.data.sensors, ds.data.draws, seed=0)
        test_w = test_w.with_errors(ds.data.sensors, ds.data.draws, seed=1)
    train_cfg = dict(config.train)
    if ds.train_sensors is not None:
        train_cfg["sensors"] = ds.train_sensors
    log(
        f"[{ds.name}] {len(data)} recordings; windows train/val/test "
        f"{len(train_w)}/{len(val_w)}/{len(test_w)}"
    )
    for arch in config.architectures:
        model = _surrogate(config, arch, train_w, val_w, train_cfg, progress)
        common = {"dataset": ds.name, "arch": arch, "config": digest}
        _search(config, ds, store, model, val_w, arch, common, counts, progress)
        _validate(config, ds, store, pool, train_w, val_w, test_w, arch, common, counts,
                  progress, real_w=real_w)  # fmt: skip
        if config.fidelity_candidates:
            _fidelity(config, store, pool, train_w, val_w, arch, model, common, counts,
                      progress)  # fmt: skip


def _base(kind: str, common: dict) -> dict:
    return {"kind": kind, **common, "version": placement.__version__}


def _search(config, ds, store, model, val_w, arch, common, counts, progress):
    jobs = [
        (g, s, k, seed)
        for g in ds.groups
        for s in config.strategies
        for k in config.k
        for seed in config.seeds
    ]
    for group, entry, k, seed in tqdm(
        jobs, desc=f"search {ds.name}/{arch}", disable=not progress, leave=False
    ):
        strategy, params = strategy_name(entry), config.strategy_params(entry)
        rid = run_id(
            "search",
            {
                **common,
                "group": group,
                "strategy": strategy,
                "k": k,
                "seed": seed,
                "params": params,
            },
        )
        if store.has(rid):
            counts["skipped"] += 1
            continue
        scorer = MaskedScorer(
            model, group_windows(val_w, ds, ds.groups[group]), device=config.device
        )
        sel = build_strategy(entry).select(
            scorer, k, constraints=Constraints(required=config.required), seed=seed
        )
        near = near_best(sel, scorer)
        store.put(
            rid,
            {
                **_base("search", common),
                "group": group,
                "strategy": strategy,
                "k": k,
                "seed": seed,
                "sites": list(sel.sites),
                "importances": sel.importances,
                "ranking": sel.ranking,
                "score": sel.score,
                "cost": sel.cost,
                "params": params,
                "surrogate": scorer.surrogate_kind,
                "near_best": {key: near[key] for key in NEAR_BEST_KEYS},
            },
        )
        counts["done"] += 1


def _surrogate(config, arch, train_w, val_w, train_cfg, progress, any_subset=False):
    """The search surrogate of ``arch`` (from the grid's cache when trained before)."""
    s = config.surrogate(arch, any_subset=any_subset)
    model, _ = train_surrogate(
        s.architecture,
        train_w,
        val_w,
        size=s.size,
        any_subset=s.any_subset,
        surrogate_params=dict(s.network),
        train={**train_cfg, "device": config.device},
        progress=progress,
    )
    return model


def _entry_data(data):
    """The dataset of a data section, made afresh: the grid's cache holds what trained on it
    (a grid refused once its data shows a problem leaves no data behind)."""
    with runtime.settings(cache_dir=""):
        return load_data(data, seed=0)


def entry_windows(config: BenchmarkConfig, ds: DatasetEntry):
    """``(dataset, (train, val, test) windows)`` of dataset entry ``ds``: its own data split
    by subject as every phase of a run sees it (extra and real data: below)."""
    data = _entry_data(ds.data)
    train_w, val_w, test_w, _ = split_data(data, ds.data, seed=0)
    return data, (train_w, val_w, test_w)


def extra_and_real_windows(config, ds, train_w, val_w, log):
    """Training windows with ``ds.train_extra``'s added, and ``ds.real_test``'s windows."""
    seen = set(train_w.subjects) | set(val_w.subjects)
    if ds.train_extra is not None:
        extra = _entry_data(ds.train_extra)
        e_train, e_val, _, parts = split_data(extra, ds.train_extra, seed=0)
        train_w = Windows.concat([train_w, e_train])
        if e_val is not None:
            val_w = Windows.concat([val_w, e_val])
        seen |= set(parts["train"]) | set(parts["val"])
        log(f"[{ds.name}] + {ds.train_extra.source}: {len(e_train)} training windows")
    real_w = None
    if ds.real_test is not None:
        r = ds.real_test
        real = _entry_data(r)
        real_w = real.windows(r.window, r.stride, normalization=r.normalization)
        leaked = sorted(seen & set(real_w.subjects))
        if leaked:
            raise ValueError(
                f"dataset {ds.name}: the real test set shares subjects {leaked} with the "
                f"training or validation data; test on held-out ones (e.g. part = 'test')"
            )
        log(f"[{ds.name}] real test {r.source}: {len(real_w)} windows")
    return train_w, val_w, real_w


def on_real_sites(ds, pool, windows, log):
    """The entry's pool narrowed to the sites its real test set has readings at (a suit's
    17 sensors, ``mvnx:PATH`` with ``readings = "sensors"``): a placement is only tested on
    real readings where every one of its sites has them, so the surrogate, the searches and
    the validations all work on the shared sites.  Returns ``(pool, windows)``."""
    real_sites = set(windows[-1].pool.names)
    shared = [n for n in pool.names if n in real_sites]
    if not shared:
        raise ValueError(
            f"dataset {ds.name}: its real test set {ds.real_test.source} has readings at "
            f"{', '.join(sorted(real_sites))}, none of them a site of the entry's pool "
            f"({', '.join(pool.names[:8])}, ...); test on data of the same sites"
        )
    if len(shared) < len(pool):
        log(f"[{ds.name}] note: the real test set has readings at {len(shared)} of the "
            f"{len(pool)} sites; the entry searches and tests on those {len(shared)}")  # fmt: skip
    narrowed = tuple(w.with_sites(shared) for w in windows)
    if narrowed[-1].pool.names != narrowed[0].pool.names:  # a model reads sites by position
        raise ValueError(
            f"dataset {ds.name}: its real test set orders its sites "
            f"({', '.join(narrowed[-1].pool.names)}) unlike the entry "
            f"({', '.join(narrowed[0].pool.names)}); give both the same pool"
        )
    return narrowed[0].pool, narrowed


def _validate(
    config, ds, store, pool, train_w, val_w, test_w, arch, common, counts, progress, real_w=None
):
    placements: dict[tuple[str, ...], set[str]] = {}
    for rec in store.records("search"):
        if rec["dataset"] == ds.name and rec["arch"] == arch and rec["config"] == common["config"]:
            placements.setdefault(tuple(rec["sites"]), set()).add(rec["strategy"])
    refs = reference_placements(pool, config.k, config.references, required=config.required)
    for label, sites in refs.items():
        placements.setdefault(tuple(sites), set()).add(label)
    params = config.surrogate_params.get(arch, {})
    pending = []
    for sites in sorted(placements):
        for vseed in config.validation_seeds:
            rid = run_id("validate", {**common, "sites": list(sites), "seed": vseed,
                                      "retrain": config.retrain, "params": params})  # fmt: skip
            if store.has(rid):
                counts["skipped"] += 1
            else:
                pending.append((rid, sites, vseed))
    # independent retrainings: on the grid's executor, each stored as it comes back
    threads = job_threads(config.executor, config.jobs)
    jobs = [
        (config, ds, arch, sites, vseed, threads, train_w, val_w, test_w, real_w)
        for _, sites, vseed in pending
    ]
    done = run_jobs(_validate_job, jobs, n_jobs=config.jobs)  # the grid's executor
    bar = tqdm(total=len(jobs), desc=f"validate {ds.name}/{arch}", disable=not progress,
               leave=False)  # fmt: skip
    for (rid, sites, vseed), record in zip(pending, done):
        store.put(rid, {**_base("validate", common), "sites": list(sites), "seed": vseed,
                        "labels": sorted(placements[sites]), **record})  # fmt: skip
        counts["done"] += 1
        bar.update()
    bar.close()


def _validate_job(config, ds, arch, sites, vseed, threads, train_w, val_w, test_w, real_w):
    """One validation retraining: the placement ``sites`` trained with seed ``vseed`` and
    tested per group; the fields of its record (run by :func:`placement.executors.run_jobs`)."""
    params = config.surrogate_params.get(arch, {})
    fields = {"device": config.device, **config.retrain, "seed": vseed}
    if threads is not None:
        fields["threads"] = threads
    if ds.train_sensors is not None:
        fields["sensors"] = ds.train_sensors
    tcfg = TrainConfig(**fields)
    model = build_surrogate(arch, len(sites), seed=vseed, size=config.size, **params)
    info = fit(model, train_w.with_sites(sites), val_w.with_sites(sites), tcfg, progress=False)
    test = test_w.with_sites(sites)
    groups = {g: group_windows(test, ds, m) for g, m in ds.groups.items()}
    if real_w is not None:
        groups["real"] = real_w.with_sites(sites)
    metrics, errors = {}, {}
    for g, w in groups.items():
        per = per_window_errors(predict_batched(model, w.flat), w.y, fps=w.fps)
        metrics[g] = {m: float(v.mean()) for m, v in per.items()}
        # per-window errors and their sequences make paired comparisons possible
        errors[g] = {m: [round(float(x), 5) for x in per[m]] for m in PAIRED_METRICS}
        errors[g]["sequence"] = w.sequences.tolist()
    return {
        "metrics": metrics,
        "errors": errors,
        "history": info["history"],
        "n_sensors": len(sites),
        "site_cost": Constraints(site_cost=config.site_cost).cost(sites),
        "n_params": model.n_parameters,
        "latency_ms_per_frame": latency_ms_per_frame(model, len(sites), config.window),
        "train_seconds": info["seconds"],
    }


def _fidelity(config, store, pool, train_w, val_w, arch, model, common, counts, progress):
    rid = run_id("fidelity", {**common, "n": config.fidelity_candidates, "retrain": config.retrain})
    if store.has(rid):
        counts["skipped"] += 1
        return
    params = config.surrogate_params.get(arch, {})
    anys = _surrogate(config, arch, train_w, val_w, config.train, progress, True)
    rng = np.random.default_rng(0)
    cands = []
    while len(cands) < config.fidelity_candidates:
        k = int(rng.integers(max(2, len(config.required)), min(12, len(pool)) + 1))
        c = Candidate(pool, frozenset(random_placement(rng, pool, k, config.required)))
        if c not in cands:
            cands.append(c)
    plain = MaskedScorer(model, val_w, device=config.device).score(cands)
    any_subset = MaskedScorer(anys, val_w, device=config.device).score(cands)
    retrain = RetrainScorer(
        train_w,
        val_w,
        arch,
        size=config.size,
        surrogate_params=params,
        train_config=TrainConfig(**{"seed": 0, "device": config.device, **config.retrain}),
    ).score(cands)
    out = {}
    for metric in ("loc_rot_err", "ang_err", "pos_err"):
        truth = [r[metric] for r in retrain]
        out[metric] = {
            "full-pool": rank_correlations([p[metric] for p in plain], truth),
            "any-subset": rank_correlations([a[metric] for a in any_subset], truth),
        }
    store.put(
        rid,
        {
            **_base("fidelity", common),
            "correlations": out,
            "candidates": [list(c.sites) for c in cands],
            "scores": {"full-pool": plain, "any-subset": any_subset, "retrain": retrain},
        },
    )
    counts["done"] += 1
