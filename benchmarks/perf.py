"""Performance: every speed figure of the library as a ratio against a baseline measured in
this same process.

    python -m benchmarks.perf [--quick] [--device auto] [--out results/perf.json]

Sections (each row: the figure, its baseline, the ratio):

1. **Scoring**: the surrogate's raw inference over the validation windows against the masked
   scorer (candidates per second, which adds masking and the float64 metrics), the candidates
   per pass the scorer tunes on this host (its choice, its timings) against one by one, paired
   within each repetition with an interval, the objective alone (what searches ask for)
   against every metric, and the bf16 network copy against fp32.
2. **Strategies**: wall time of each strategy on the same scorer; exact backward elimination
   computing every metric per candidate (the path before objective-only scoring) against
   the objective alone, in fp32 and with the bf16 network, and against screened
   (:mod:`strategies.helpers.screening`), with each variant's effect on the answer; the near-best
   analysis against the forward search it follows.
3. **Synthesis**: frames/s of the skeleton's one-pass kinematics (rotations, joints, mounting
   points) against two separate passes (forward kinematics, then the mounting points), and
   SMPL subset skinning against smplx's full-mesh forward (a generated SMPL-size model), at
   batch 1024; the built-in dataset's synthesis end to end, and the time projected for AMASS
   (8.6 M frames at 60 Hz).
4. **Training**: frames/s of both architectures at the small and paper presets (fp32 and bf16),
   the Transformer's fast CPU layers (:mod:`surrogates.layers`) against torch's own, and the
   paper's "Transformer about 5x faster than the BiRNN" at paper sizes.
5. **Under load**: training steps/s while other processes keep every core busy, torch's
   default threads (one per core; what ``threads="auto"`` gives) against the opt-in
   ``threads="free"`` (the free cores), with the idle rate as reference.
6. **Window store**: one training epoch on stacked windows in memory against frame-backed
   windows memory-mapped from a store (``PoseDataset.windows(store=...)``), each in a fresh
   process: the process's peak anonymous memory above the loaded dataset (file-backed pages of
   the store are the kernel's to drop, so they are not counted), and the epoch's frames/s.
7. **Export**: a deployment model exported to ONNX (:mod:`placement.deploy.export`) run by
   ONNX Runtime against PyTorch eager on the CPU, frames/s over 8 windows and the latency of
   one 64-frame window, with one thread and every usable core, both architectures (small
   and, in the full form, paper sizes).
8. **Streaming**: :class:`placement.deploy.stream.PoseStream` end to end on one core (each
   frame's readings calibrated, featurised and posed through ONNX Runtime), poses/s at hops
   1, 2, 4 and 8 against hop 1, the longest wait held at half the window.
9. **Executors** (:mod:`placement.executors`): the per-job overhead of a Dask cluster against
   local worker processes, and a verification's retrain rung (four trainings) in two local
   workers and on two Dask workers against one after another.
10. **Main job** (:mod:`benchmarks.main_job`): README command (1) in fresh processes, each
    phase cold and warm, against the defaults it replaced.

``--quick`` (under 3 minutes on 2 cores) uses the quick benchmark's data and network, a
12-site pool for the strategy timings and fewer repetitions; the full form uses the main job's
data and the 24-site pool.  Results go to ``--out`` as JSON with the machine they ran on.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from placement import compute, runtime
from placement.core import registry
from placement.core.candidates import Candidate
from placement.core.io import atomic_write_text, json_default
from placement.core.sites import SMPL_SITES
from placement.run.api import prepare
from placement.runtime import Runtime
from placement.scorers import MaskedScorer
from surrogates.evaluation import predict_batched
from surrogates.layers import attention_as

from .main_job import main_job
from .setups import DATA, NET
from .stats import mean_ci

AMASS_FRAMES = 8.6e6


def rate(fn: Callable[[], Any], units: float, min_seconds: float) -> float:
    """Units per second of ``fn``'s fastest call (after one warm-up), calling it for at least
    ``min_seconds`` and three times.

    The fastest call is the least disturbed one (timeit's convention): this machine's host
    slows it by up to 2x for seconds at a time, which an average over the calls would mix into
    whichever figure ran then.
    """
    fn()
    best, n, start = float("inf"), 0, time.perf_counter()
    while n < 3 or time.perf_counter() - start < min_seconds:
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
        n += 1
    return units / best


def timed(fn: Callable[[], Any]) -> tuple[Any, float]:
    start = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - start


def machine(device: torch.device) -> dict[str, Any]:
    return Runtime.resolve(device).host()


class Table:
    """Rows of (section, figure, value, baseline, baseline value, ratio), printed as they come."""

    def __init__(self) -> None:
        self.rows: list[dict[str, Any]] = []
        print("| section | figure | value | baseline | baseline value | ratio |")
        print("|---|---|---|---|---|---|")

    def add(self, section, figure, value, unit, baseline="", base_value=None, higher=True):
        ratio = None
        if base_value and value:  # a phase a run skipped (a cached training) has no ratio
            ratio = value / base_value if higher else base_value / value
        self.rows.append(
            {
                "section": section,
                "figure": figure,
                "value": value,
                "unit": unit,
                "baseline": baseline,
                "baseline_value": base_value,
                "ratio": ratio,
                "ratio_means": "speed-up" if higher else "time saved (baseline / value)",
            }
        )
        bv = f"{base_value:,.4g} {unit}" if base_value else ""
        rs = f"{ratio:.2f}x" if ratio else ""
        print(
            f"| {section} | {figure} | {value:,.4g} {unit} | {baseline} | {bv} | {rs} |", flush=True
        )


# -- 1. scoring ---------------------------------------------------------------------------------


class EveryMetricScorer(MaskedScorer):
    """The masked scorer computing every metric for each candidate, as searches did before
    they asked for their objective alone: the baseline of the objective-only rows."""

    partial_metrics = False


def scoring(table: Table, wb, device, quick: bool) -> None:
    sc: MaskedScorer = wb.scorer
    pool = sc.pool
    rng = np.random.default_rng(0)
    cands = [Candidate.from_sites(pool, rng.choice(pool.names, 8, replace=False))
             for _ in range(16)]  # fmt: skip
    x = sc.windows.flat.to(device)
    secs = 1.0 if quick else 3.0
    # a GPU computes asynchronously: the clock stops when its work is done, not queued
    raw = rate(lambda: _sync(device, predict_batched(sc.model, x, sc.batch_size)), 1, secs)
    table.add("scoring", "raw inference, full pool (passes/s)", raw, "/s")

    def scorer(cls=MaskedScorer, **kw):  # pass sizes tuned in this process, not the cache's
        with runtime.settings(cache_dir=""):
            s = cls(sc.model, sc.windows, device=device, **kw)
        s.truth()
        return s

    def per_candidate(s, metrics=None) -> float:
        s.clear_cache()
        _, t = timed(lambda: s.score(cands, metrics=metrics))
        return len(cands) / t

    def best(*runs) -> tuple[list[float], list[list[float]]]:
        """The fastest of a few repetitions (as rate()) of each ``(scorer, metrics)``, taken
        in turn, forwards in even repetitions and backwards in odd ones, so that neither the
        host's drift nor a run's place in the order favours one; and every repetition's rates
        (pairs for ratios)."""
        rates = []
        for r in range(reps):
            order = range(len(runs)) if r % 2 == 0 else reversed(range(len(runs)))
            row = {i: per_candidate(*runs[i]) for i in order}
            rates.append([row[i] for i in range(len(runs))])
        return [max(col) for col in zip(*rates)], rates

    reps = 6
    objective = (sc.objective,)
    tuned, one = scorer(), scorer(windows_per_pass=1)
    for metrics in (None, objective):
        _tune(table, tuned, pool, metrics)
    runs = [(tuned, None), (one, None), (tuned, objective), (one, objective)]
    _, rates = best(*runs)
    _tuned_rows(table, sc.objective, raw, rates)
    _angle_rows(table, device, secs)
    if device.type == "cuda" or _has_bf16_cpu():
        b16 = scorer(precision="bf16")
        _tune(table, b16, pool, objective)  # its own choice: another network copy
        (r_b16, r_lean), _ = best((b16, objective), (tuned, objective))
        diff = max(
            abs(a[sc.objective] - b[sc.objective])
            for a, b in zip(b16.score(cands), tuned.score(cands))
        )
        table.add(
            "scoring",
            f"bf16 network, objective only (max |diff| {diff:.4f} deg)",
            r_b16,
            "/s",
            "fp32",
            r_lean,
        )
        raw16 = rate(lambda: predict_batched(b16.inference_model, x, sc.batch_size), 1, secs)
        table.add("scoring", "raw inference, bf16 network (passes/s)", raw16, "/s", "fp32", raw)


def _tuned_rows(table: Table, objective: str, raw: float, rates: list[list[float]]) -> None:
    """The tuned scorer against one by one (paired within each repetition, with its
    interval) and against raw inference, with every metric and with the objective alone;
    each of ``rates`` is one repetition's (tuned, one by one) with every metric, then the
    same with the objective (candidates/s)."""
    for label, a, b in (("every metric", 0, 1), ("objective only", 2, 3)):
        mean, half, n = mean_ci([row[a] / row[b] for row in rates])
        table.add("scoring", f"tuned / one by one, {label}, paired within each of {n} "
                  f"repetitions (95% interval {mean - half:.3f} to {mean + half:.3f})",
                  mean, "x")  # fmt: skip
    every, every_one, lean, lean_one = (max(col) for col in zip(*rates))
    table.add("scoring", "masked scoring, every metric (candidates/s)", every, "/s",
              "raw inference", raw)  # fmt: skip
    table.add("scoring", "tuned candidates per pass, every metric", every, "/s",
              "one by one", every_one)  # fmt: skip
    table.add("scoring", f"masked scoring, objective only ({objective}; candidates/s)", lean,
              "/s", "raw inference", raw)  # fmt: skip
    table.add("scoring", "tuned candidates per pass, objective only", lean, "/s",
              "one by one", lean_one)  # fmt: skip
    table.add("scoring", "objective only", lean, "/s", "every metric", every)


def _tune(table: Table, scorer: MaskedScorer, pool, metrics) -> None:
    """Score random candidates until the scorer's pass-size tuner has chosen (the tuning runs
    on this real work), and report its choice and its timings."""
    tuner = scorer.pass_tuner(metrics)
    rng = np.random.default_rng(1)
    scored, start = 0, time.perf_counter()
    while tuner.chosen_ is None:
        batch = [Candidate.from_sites(pool, rng.choice(pool.names, 8, replace=False))
                 for _ in range(8)]  # fmt: skip
        scorer.clear_cache()
        scorer.score(batch, metrics=metrics)
        scored += len(batch)
    seconds = time.perf_counter() - start
    medians = ", ".join(f"{s}: {1e3 * np.median(v):.0f}" for s, v in tuner.seconds_.items() if v)
    kind = "every metric" if metrics is None else "objective only"
    kind += ", bf16" if scorer.precision == "bf16" else ""
    table.add("scoring", f"tuned candidates per pass, {kind} (ms per candidate by size: "
              f"{medians}; chosen after {scored} candidates, {seconds:.0f} s)",
              tuner.chosen_, "")  # fmt: skip


def _angle_rows(table: Table, device, secs: float) -> None:
    """The metrics' stable angle (atan2 of the relative rotation's skew part and trace)
    against the acos of the trace it replaced, on 64 windows x 64 frames x 24 joints of
    float64 component-major rotations (the metric pass's layout)."""
    from placement.metrics import _angle_deg

    n = 64 * 64
    r = torch.as_tensor(Rotation.random(2 * 24 * n, random_state=0).as_matrix(), device=device)
    p, t = (r[i * 24 * n : (i + 1) * 24 * n].reshape(24, n, 3, 3).permute(0, 2, 3, 1).contiguous()
            for i in range(2))  # fmt: skip

    def acos_deg():
        trace = (p * t).sum(dim=(1, 2))
        return torch.acos(((trace - 1.0) / 2.0).clamp(-1.0, 1.0)) * (180.0 / np.pi)

    old = rate(lambda: _sync(device, acos_deg()), n, secs)
    new = rate(lambda: _sync(device, _angle_deg(p, t)), n, secs)
    table.add("scoring", "rotation angles, atan2 of skew and trace (frames/s)", new, "/s",
              "acos of the trace", old)  # fmt: skip


def _has_bf16_cpu() -> bool:
    try:
        flags = Path("/proc/cpuinfo").read_text()
    except OSError:
        return False
    return "avx512_bf16" in flags or "amx_bf16" in flags


# -- 2. strategies ------------------------------------------------------------------------------


def strategies(table: Table, wb, device, quick: bool) -> dict[str, Any]:
    pool = wb.scorer.pool
    names = pool.names[:12] if quick else pool.names
    k = 4 if quick else 6
    from strategies.base import search_pool

    sub = search_pool(pool, names)
    out: dict[str, Any] = {"backward": {}}
    objective = wb.scorer.objective

    def run(name: str, params: dict | None = None, cls=MaskedScorer, **kw):
        s = cls(wb.scorer.model, wb.scorer.windows, device=device, **kw)
        strat = registry.load("strategy", name).from_params(params or {})
        sel, t = timed(lambda: strat.select(s, k, pool=sub, seed=0, progress=False))
        return sel, t, s.cost.evaluations

    def record(key, sel, t, n, **extra):
        out["backward"][key] = {"sites": list(sel.sites), "seconds": t, "evaluations": n, **extra}

    every, t_every, n_every = run("backward", cls=EveryMetricScorer)
    table.add(
        "strategies",
        f"backward k={k}, {len(sub)} sites, exact, every metric per candidate ({n_every} evals)",
        t_every,
        "s",
    )
    record("exact_every_metric", every, t_every, n_every)
    exact, t_exact, n_exact = run("backward")
    same = sorted(exact.sites) == sorted(every.sites)
    table.add(
        "strategies",
        f"backward exact, objective only ({n_exact} evals; same answer: {same})",
        t_exact,
        "s",
        "every metric",
        t_every,
        higher=False,
    )
    record("exact", exact, t_exact, n_exact)
    if device.type == "cuda" or _has_bf16_cpu():
        b16, t_b16, n_b16 = run("backward", precision="bf16")
        same = sorted(b16.sites) == sorted(every.sites)
        gap = (
            wb.scorer.score_one(Candidate.from_sites(pool, b16.sites))[objective]
            - (wb.scorer.score_one(Candidate.from_sites(pool, every.sites))[objective])
        )
        table.add(
            "strategies",
            f"backward exact, objective only, bf16 network ({n_b16} evals; same answer: {same}; "
            f"fp32 objective gap {gap:+.3f} deg)",
            t_b16,
            "s",
            "every metric",
            t_every,
            higher=False,
        )
        record("exact_bf16", b16, t_b16, n_b16, objective_gap=gap)
    _screened_backward(table, wb, device, run, record, exact, t_every)
    _other_strategies(table, run, k, quick, t_exact)
    _near_best_rows(table, wb, device, k, sub)
    return out


def _near_best_rows(table: Table, wb, device, k: int, sub) -> None:
    """The near-best analysis (:mod:`placement.evaluation.near_best`) against the forward search it
    follows: from the per-window errors the scorer kept, and with all of them scored again."""
    from placement.evaluation.near_best import near_best

    scorer = MaskedScorer(wb.scorer.model, wb.scorer.windows, device=device)
    strat = registry.load("strategy", "forward").from_params({})
    sel, t_search = timed(lambda: strat.select(scorer, k, pool=sub, seed=0, progress=False))
    found, t_kept = min((timed(lambda: near_best(sel, scorer)) for _ in range(3)),
                        key=lambda r: r[1])  # fmt: skip
    n = len(found["compared"])
    table.add("strategies", f"near-best analysis of forward k={k}, {n} runners-up from kept "
              f"errors ({found['rescored']} scored again; s)", t_kept, "s", "the search",
              t_search, higher=False)  # fmt: skip

    def scored_again():
        scorer.clear_cache()  # the kept per-window errors too: every placement scored again
        return near_best(sel, scorer)

    table.add("strategies", "near-best analysis from kept errors, share of the search's time",
              t_kept / t_search, "", "", None)  # fmt: skip
    again, t_again = timed(scored_again)
    table.add("strategies", f"near-best analysis, all {again['rescored']} placements scored "
              f"again (s)", t_again, "s", "the search", t_search, higher=False)  # fmt: skip


def _screened_backward(table: Table, wb, device, run, record, exact, t_every: float) -> None:
    """Backward elimination screened on a quarter and an eighth of the windows (and in bf16
    where it runs), against the exact search's answer and the every-metric path's time."""
    pool, objective = wb.scorer.pool, wb.scorer.objective
    n_val = len(wb.scorer.windows)
    screens = [(4, 3, "fp32"), (8, 2, "fp32")]
    if device.type == "cuda" or _has_bf16_cpu():
        screens.append((4, 3, "bf16"))
    for share, keep, precision in screens:
        screen_n = max(2, n_val // share)
        screened, t_screen, n_screen = run(
            "backward", {"screen": screen_n, "screen_keep": keep}, precision=precision
        )
        same = sorted(exact.sites) == sorted(screened.sites)
        rep = screened.extra.get("screening", {})
        gap = (
            wb.scorer.score_one(Candidate.from_sites(pool, screened.sites))[objective]
            - exact.score[objective]
        )
        net = ", bf16 network" if precision != "fp32" else ""
        table.add(
            "strategies",
            f"backward screened on {screen_n} of {n_val} windows, keep {keep}{net} ({n_screen} "
            f"full evals; subset SE {rep.get('median_se', float('nan')):.3f} deg; same answer: "
            f"{same}; fp32 objective gap {gap:+.3f} deg)",
            t_screen,
            "s",
            "every metric",
            t_every,
            higher=False,
        )
        record(
            f"screened_{screen_n}_keep{keep}" + ("_bf16" if net else ""),
            screened,
            t_screen,
            n_screen,
            screening=rep,
            objective_gap=gap,
        )


def _other_strategies(table: Table, run, k: int, quick: bool, t_exact: float) -> None:
    """Ablation, forward, random and Optuna at the same k, against exact backward's time."""
    for name, params in (
        ("ablation", None),
        ("forward", None),
        ("random", {"n_candidates": 20}),
        ("optuna", {"n_trials": 20 if quick else 40}),
    ):
        _, t, n = run(name, params)
        table.add(
            "strategies",
            f"{name} k={k} ({n} evals)",
            t,
            "s",
            "backward exact",
            t_exact,
            higher=False,
        )


# -- 3. synthesis -------------------------------------------------------------------------------


def synthesis(table: Table, quick: bool) -> None:
    from placement.body.skeleton import Skeleton
    from placement.body.smpl import SMPLBody, smplx_model

    from .setups import full_mesh, generated_model

    b = 1024
    secs = 0.5 if quick else 2.0
    rot = torch.tensor(Rotation.random(b * 24, random_state=0).as_matrix()).reshape(b, 24, 3, 3)
    trans = torch.zeros(b, 3, dtype=torch.float64)
    sk = Skeleton()
    one = rate(lambda: sk.kinematics(rot, trans, SMPL_SITES), b, secs)
    two = rate(
        lambda: (sk.forward_kinematics(rot, trans), sk.mount_points(rot, trans, SMPL_SITES)),
        b,
        secs,
    )
    table.add(
        "synthesis", "skeleton kinematics, batch 1024 (frames/s)", one, "/s", "two passes", two
    )
    arrays = generated_model()
    body = SMPLBody(arrays, np.zeros(10))
    full = smplx_model(arrays)
    idx = [body.mount_vertex(s) for s in SMPL_SITES]
    subset = rate(lambda: body.kinematics(rot, trans, SMPL_SITES), b, secs)
    with torch.no_grad():
        mesh = rate(lambda: full_mesh(full, rot, trans, idx), b, secs)
    table.add(
        "synthesis",
        "SMPL subset skinning, batch 1024 (frames/s)",
        subset,
        "/s",
        "smplx full mesh",
        mesh,
    )

    from placement.data.synthetic import synthetic_dataset

    n_subjects = 2 if quick else 4
    data, t = timed(lambda: synthetic_dataset(n_subjects=n_subjects, seed=123))
    table.add(
        "synthesis",
        f"built-in dataset end to end ({data.n_frames:,} frames)",
        data.n_frames / t,
        "/s",
    )
    data_cache(table, quick)
    table.add(
        "synthesis",
        "projected AMASS, skinning alone (subset SMPL)",
        AMASS_FRAMES / subset / 60,
        "min",
        "smplx full mesh",
        AMASS_FRAMES / mesh / 60,
        higher=False,
    )
    amass_folder(table, arrays, quick)


def data_cache(table: Table, quick: bool) -> None:
    """The main job's built-in data (the default data section) read back from the dataset
    cache (:mod:`placement.data.dataset_cache`) against generating it: seconds to the same
    dataset, and the windows cut from it."""
    import tempfile

    from placement.run.api import load_data, split_data
    from placement.run.config import DataConfig

    data = DataConfig(params={"n_subjects": 4} if quick else {})
    with tempfile.TemporaryDirectory() as tmp:

        def windows(cache_dir: str) -> None:
            with runtime.settings(cache_dir=cache_dir):
                split_data(load_data(data, 0), data, 0)

        _, made = timed(lambda: windows(tmp))  # generates it and fills the cache
        _, fresh = timed(lambda: windows(""))
        read = min(timed(lambda: windows(tmp))[1] for _ in range(3))
    table.add("synthesis", "main job's data and windows, cached (s)", read, "s",
              "generated", fresh, higher=False)  # fmt: skip
    table.add("synthesis", "main job's data, first run storing it (s)", made, "s",
              "generated", fresh, higher=False)  # fmt: skip


def amass_folder(table: Table, arrays, quick: bool) -> None:
    """A generated AMASS-format folder through the real loader: read, resample 120 -> 60 Hz,
    skin on SMPL bodies, write the cache; one process against worker processes."""
    import tempfile

    from placement.data.amass import amass_dataset

    n_files, frames = (4, 1200) if quick else (24, 6000)
    jobs = compute.usable_cores()
    with tempfile.TemporaryDirectory() as tmp:
        root, model = Path(tmp) / "amass", Path(tmp) / "SMPL_NEUTRAL.npz"
        np.savez(model, **arrays)
        rng = np.random.default_rng(0)
        for i in range(n_files):
            t = np.arange(frames) / 120.0
            poses = 0.3 * np.sin(
                2 * np.pi * (0.5 + rng.random((1, 156))) * t[:, None] + rng.random(156)
            )
            trans = np.stack([0.5 * t, 0 * t, 0.9 + 0 * t], -1)
            path = root / "GEN" / f"s{i}" / f"seq{i}_poses.npz"
            path.parent.mkdir(parents=True, exist_ok=True)
            np.savez(
                path, poses=poses, trans=trans, betas=rng.normal(size=16), mocap_framerate=120.0
            )
        kw = dict(body=model)
        one, t1 = timed(lambda: amass_dataset(root, cache_dir=Path(tmp) / "c1", **kw))
        _, tc = timed(lambda: amass_dataset(root, cache_dir=Path(tmp) / "c2", n_jobs=jobs, **kw))
        # the same workers again (joblib keeps them): their start-up (importing torch, a few
        # seconds each) is paid once per session, so at AMASS's size this rate is what counts
        _, tj = timed(lambda: amass_dataset(root, cache_dir=Path(tmp) / "c3", n_jobs=jobs, **kw))
        again, tm = timed(lambda: amass_dataset(root, cache_dir=Path(tmp) / "c3", **kw))
    n = one.n_frames  # output frames at 60 Hz
    table.add("synthesis", f"AMASS folder, 1 process ({n:,} frames at 60 Hz)", n / t1, "/s")
    cold = f"AMASS folder, {jobs} workers, cold (start-up included)"
    table.add("synthesis", cold, n / tc, "/s", "1 process", n / t1)
    table.add(
        "synthesis", f"AMASS folder, {jobs} workers, started", n / tj, "/s", "1 process", n / t1
    )
    table.add(
        "synthesis",
        "AMASS folder, reopened from the memory-mapped cache",
        n / tm,
        "/s",
        "1 process",
        n / t1,
    )
    table.add(
        "synthesis",
        f"projected AMASS (8.6 M frames), {jobs} workers",
        AMASS_FRAMES / (n / tj) / 60,
        "min",
        "1 process",
        AMASS_FRAMES / (n / t1) / 60,
        higher=False,
    )


# -- 4. training --------------------------------------------------------------------------------


def with_torch_layers(model: torch.nn.Module) -> torch.nn.Module:
    """The Transformer surrogate with torch's own dropout and attention in place of
    :mod:`surrogates.layers` (the same parameters): the baseline of the fast layers."""
    for enc in model.net.encoder.layers:
        for name in ("dropout", "dropout1", "dropout2"):
            setattr(enc, name, torch.nn.Dropout(getattr(enc, name).p))
        enc.self_attn = attention_as(enc.self_attn, torch.nn.MultiheadAttention)
    return model


def trainer(
    arch: str,
    size: str,
    device,
    precision: str,
    batch: int = 32,
    torch_layers: bool = False,
) -> Callable[[], float]:
    """A training step of a fresh surrogate on random windows: each call runs one step (after
    a warm-up step at creation) and returns its seconds."""
    from surrogates.model import build_surrogate

    model = build_surrogate(arch, 24, size=size).to(device).train()
    if torch_layers:
        model = with_torch_layers(model)
    x = torch.randn(batch, 64, 288, device=device)
    y = torch.eye(3, device=device).expand(batch, 64, 24, 3, 3).contiguous()
    opt = torch.optim.Adam(model.parameters(), 1e-3, foreach=True)

    where = Runtime.resolve(device, precision)

    def step() -> float:
        _sync(device)
        start = time.perf_counter()
        with where.autocast():
            loss = model.loss_per_example(x, y).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        _sync(device)
        return time.perf_counter() - start

    step()
    return step


def train_rates(steppers: list[Callable[[], float]], steps: int, batch: int = 32) -> list[float]:
    """Frames/s of each stepper from its median step, the steppers taking turns step by step,
    so a slow spell of the machine falls on all of them alike."""
    times: list[list[float]] = [[] for _ in steppers]
    for _ in range(steps):
        for t, step in zip(times, steppers):
            t.append(step())
    return [batch * 64 / float(np.median(t)) for t in times]


def train_rate(arch: str, size: str, device, precision: str, steps: int, **kw) -> float:
    """Frames/s of one configuration (:func:`train_rates` of one stepper)."""
    return train_rates([trainer(arch, size, device, precision, **kw)], steps)[0]


def _sync(device, result: Any = None) -> Any:
    """``result``, once the device has finished the work queued for it."""
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    return result


def training(table: Table, device, quick: bool) -> None:
    small_steps = 10 if quick else 30
    paper_steps = 2 if quick else 6
    precisions = ["fp32"] + (["bf16"] if device.type == "cuda" or _has_bf16_cpu() else [])
    rates = {}
    for size, steps in (("small", small_steps), ("paper", paper_steps)):
        # every configuration of a size takes turns, step by step (train_rates)
        configs = [(a, p, False) for a in ("transformer", "birnn") for p in precisions]
        if device.type == "cpu":  # elsewhere the fast layers are torch's own: nothing to compare
            configs.append(("transformer", "fp32", True))
        measured = train_rates(
            [trainer(a, size, device, p, torch_layers=t) for a, p, t in configs], steps
        )
        rates.update({(a, size, p, t): r for (a, p, t), r in zip(configs, measured)})
        for arch in ("transformer", "birnn"):
            for p in precisions:
                base = rates[arch, size, "fp32", False] if p != "fp32" else None
                table.add(
                    "training",
                    f"{arch} {size} {p} (frames/s)",
                    rates[arch, size, p, False],
                    "/s",
                    "fp32" if base else "",
                    base,
                )
        if device.type == "cpu":
            table.add(
                "training",
                f"transformer {size} fp32: fast CPU dropout and attention (surrogates.layers)",
                rates["transformer", size, "fp32", False],
                "/s",
                "torch's layers",
                rates["transformer", size, "fp32", True],
            )
    table.add(
        "training",
        "paper sizes: Transformer against BiRNN (the paper: about 5x)",
        rates["transformer", "paper", "fp32", False],
        "/s",
        "BiRNN",
        rates["birnn", "paper", "fp32", False],
    )


# -- 5. under load ------------------------------------------------------------------------------


def _spin(stop) -> None:
    while not stop.is_set():
        sum(i * i for i in range(10_000))


def under_load(table: Table, quick: bool) -> None:
    cores = compute.usable_cores()
    steps = 6 if quick else 20
    torch_default = compute.resolve_threads("auto")  # what a run uses unless told otherwise
    device = torch.device("cpu")

    def measure(threads: int) -> float:
        with compute.torch_threads(threads):
            return train_rate("transformer", "small", device, "fp32", steps)

    idle = measure(torch_default)
    ctx = mp.get_context("spawn")
    stop = ctx.Event()
    hogs = [ctx.Process(target=_spin, args=(stop,), daemon=True) for _ in range(cores)]
    for h in hogs:
        h.start()
    try:
        time.sleep(1.0)  # let the competitors reach full speed before sampling (measurement only)
        compute._FREE_CACHE.clear()
        free = compute.resolve_threads("free")
        busy_default = measure(torch_default)
        busy_free = measure(free)
    finally:
        stop.set()
        for h in hogs:
            h.join(timeout=5)
    table.add("under load", f"idle, {torch_default} threads (frames/s)", idle, "/s")
    table.add(
        "under load",
        f"{cores} busy competitors, threads=free -> {free}",
        busy_free,
        "/s",
        f"threads=auto, {torch_default} threads",
        busy_default,
    )
    table.add(
        "under load", "threads=free under load, share of idle rate", busy_free / idle, "", "", None
    )


# -- 6. window store ----------------------------------------------------------------------------


def _anon_bytes() -> int:
    """Resident memory not backed by a file (what a memory-mapped store does not add to)."""
    import psutil

    mem = psutil.Process().memory_info()
    return mem.rss - mem.shared


def _store_child(stored: bool, data_params: dict, folder: str, device: str, queue) -> None:
    import gc
    import threading

    from placement.data.synthetic import synthetic_dataset
    from surrogates.model import build_surrogate
    from surrogates.training import TrainConfig, fit

    torch.set_num_threads(compute.usable_cores())
    data = synthetic_dataset(**data_params, seed=0)
    train_part, val_part = data.subset(data.subjects[1:]), data.subset(data.subjects[:1])
    gc.collect()
    base, peak, stop = _anon_bytes(), [0], threading.Event()

    def sample() -> None:  # a benchmark's sampler: peak anonymous memory every 10 ms
        while not stop.is_set():
            peak[0] = max(peak[0], _anon_bytes())
            stop.wait(0.01)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    store = Path(folder) if stored else None
    train_w = train_part.windows(64, 32, store=store / "train" if store else None)
    val_w = val_part.windows(64, 32, store=store / "val" if store else None)
    del data, train_part, val_part
    model = build_surrogate("transformer", 24, size="small")
    cfg = TrainConfig(epochs=1, batch_size=32, threads=compute.usable_cores(), device=device)
    start = time.perf_counter()
    fit(model, train_w, val_w, cfg, progress=False)
    seconds = time.perf_counter() - start
    stop.set()
    sampler.join()
    queue.put(
        {
            "windows": len(train_w),
            "extra_mb": (max(peak[0], _anon_bytes()) - base) / 2**20,
            "frames_per_s": len(train_w) * train_w.length / seconds,
            "window_mb": len(train_w) * train_w.length * (24 * 12 + 24 * 9) * 4 / 2**20,
        }
    )


def window_store(table: Table, quick: bool, device: torch.device) -> None:
    import tempfile

    params = {"n_subjects": 6, "trials": 1, "duration": 8.0 if quick else 30.0}
    ctx = mp.get_context("spawn")
    results = {}
    with tempfile.TemporaryDirectory() as folder:
        for stored in (False, True):
            queue = ctx.Queue()
            child = ctx.Process(
                target=_store_child, args=(stored, params, folder, str(device), queue)
            )
            child.start()
            results[stored] = queue.get()
            child.join()
    mem, stacked = results[True], results[False]
    table.add(
        "window store",
        f"peak memory above the dataset, {mem['windows']} training windows "
        f"({stacked['window_mb']:.0f} MB as stacked windows; the rest is training's own), "
        "memory-mapped store",
        mem["extra_mb"],
        "MB",
        "stacked in memory",
        stacked["extra_mb"],
        higher=False,
    )
    table.add(
        "window store",
        "training epoch from the store (frames/s)",
        mem["frames_per_s"],
        "/s",
        "stacked in memory",
        stacked["frames_per_s"],
    )


# -- 7. export ---------------------------------------------------------------------------------


def export(table: Table, quick: bool) -> None:
    """ONNX Runtime against PyTorch eager on the CPU: frames/s over a batch of 8 windows and
    the latency of one window, one thread and every usable core, both architectures."""
    import tempfile

    from placement.deploy.export import onnx_session, write_onnx

    sizes = ("small",) if quick else ("small", "paper")
    secs = 0.5 if quick else 2.0
    n_sites, window = 6, 64
    threads = sorted({1, compute.usable_cores()})
    with tempfile.TemporaryDirectory() as folder:
        for arch in ("transformer", "birnn"):
            for size in sizes:
                from surrogates.model import build_surrogate

                model = build_surrogate(arch, n_sites, size=size).eval()
                batch = torch.randn(8, window, n_sites * 12)
                path = Path(folder) / f"{arch}-{size}.onnx"
                write_onnx(model, batch[:1], path)
                for n in threads:
                    _export_rows(table, model, path, onnx_session, f"{arch} {size}", n, secs)


def _export_rows(table, model, path, session_of, label, n, secs) -> None:
    session = session_of(path, threads=n)
    one, batch = torch.randn(1, 64, model.n_sites * 12), torch.randn(8, 64, model.n_sites * 12)
    with compute.torch_threads(n):
        eager = rate(lambda: model.predict(batch), batch.shape[0] * 64, secs)
        ort = rate(lambda: session.run(None, {"imu_features": batch.numpy()}), 8 * 64, secs)
        eager_1 = 1000.0 / rate(lambda: model.predict(one), 1, secs)
        ort_1 = 1000.0 / rate(lambda: session.run(None, {"imu_features": one.numpy()}), 1, secs)
    cores = f"{n} thread{'s' if n > 1 else ''}"
    table.add("export", f"{label}, {cores}: ONNX Runtime (frames/s)", ort, "/s",
              "PyTorch eager", eager)  # fmt: skip
    table.add("export", f"{label}, {cores}: ONNX Runtime latency per 64-frame window", ort_1,
              "ms", "PyTorch eager", eager_1, higher=False)  # fmt: skip


# -- 8. streaming ------------------------------------------------------------------------------

#: the main job's six sites, a 64-frame window at 60 Hz
STREAM_SITES = ("left_hip", "right_hip", "left_shoulder", "right_shoulder", "left_wrist",
                "left_hand")  # fmt: skip


def streaming(table: Table, quick: bool) -> None:
    """``PoseStream`` end to end on one core (readings pushed one frame at a time, calibrated,
    featurised, posed by ONNX Runtime with one thread): poses/s at hops 1 to 8 against hop 1,
    each with its longest wait held at half the window (latency + hop - 1 = 32 frames)."""
    import tempfile

    from placement.core.sites import SMPL_SITES
    from placement.deploy.bundle import Bundle, mounting
    from placement.deploy.calibration import Calibration
    from placement.deploy.export import write_onnx
    from placement.deploy.predict import onnx_runner
    from placement.deploy.stream import PoseStream
    from surrogates.model import build_surrogate

    sites, window = STREAM_SITES, 64
    frames = 120 if quick else 480
    rng = np.random.default_rng(0)
    quats = Rotation.random(frames * len(sites), random_state=0).as_quat()
    quats = quats.reshape(frames, len(sites), 4)
    accs = rng.normal(0.0, 2.0, (frames, len(sites), 3))
    eye = np.eye(3).tolist()
    cal = Calibration(list(sites), eye, [eye] * len(sites), [[0.0] * 3] * len(sites))
    with tempfile.TemporaryDirectory() as folder, compute.torch_threads(1):
        for size in ("small",) if quick else ("small", "paper"):
            model = build_surrogate("transformer", len(sites), size=size).eval()
            bundle = Bundle(model, sites, mounting(SMPL_SITES, sites), "global", 60.0, window,
                            "per_window", {}, {}, {})  # fmt: skip
            path = Path(folder) / f"{size}.onnx"
            write_onnx(model, torch.randn(2, window, len(sites) * 12), path)
            per_s = {}
            for hop in (1, 2, 4, 8):
                run = onnx_runner(path, threads=1)
                stream = PoseStream(bundle, cal, latency=window // 2 - hop + 1, hop=hop,
                                    runner=run)  # fmt: skip
                for i in range(window):  # fill the window first: the steady state is timed
                    stream.push(i / 60, dict(zip(sites, zip(quats[i], accs[i]))))
                made, start = 0, time.perf_counter()
                for i in range(window, frames):
                    made += len(stream.push(i / 60, dict(zip(sites, zip(quats[i], accs[i])))))
                per_s[hop] = made / (time.perf_counter() - start)
                lat, wait = stream.latency, stream.latency_s * 1000
                label = (f"Transformer {size}, 1 core, hop {hop} (latency {lat}..{lat + hop - 1}"
                         f" frames, at most {wait:.0f} ms): poses/s")  # fmt: skip
                table.add("streaming", label, per_s[hop], "/s", "hop 1", per_s[1])


# -- 9. executors ------------------------------------------------------------------------------


def _noop(i: int) -> int:
    return i


def _length(windows, i: int) -> int:
    return len(windows) + i


def _shared_windows(table: Table, windows, executor: str, label: str, once: str) -> None:
    """Eight jobs that each take the same windows on ``executor`` (two workers): sent once
    (Dask: scattered, each worker fetching them once; local workers: stored once and read
    from disk) against pickled into every job."""
    import pickle

    from placement.executors import run_jobs

    mb = len(pickle.dumps(windows)) / 2**20
    jobs = [(windows, i) for i in range(8)]
    secs = {}
    for share in (False, True):  # the workers are warm; a store is written within its run
        _, secs[share] = timed(lambda share=share: list(run_jobs(
            _length, jobs, executor=executor, n_jobs=2, share=share)))  # fmt: skip
    table.add("executors", f"8 {label} jobs on the same {mb:.0f} MB of windows, {once}",
              secs[True], "s", "pickled into each job", secs[False], higher=False)  # fmt: skip


def executors(table: Table, quick: bool) -> None:
    """Per-job overhead of the local and Dask executors (jobs that return at once), the
    training windows sent to Dask once against with every job (and stored once for local
    workers against pickled into each), one job of each kind on one thread
    (:mod:`benchmarks.job_costs`), and a verification's retrain rung (four 6-site trainings)
    one after another, in two local worker processes and on two Dask workers (one thread
    each, TCP on loopback)."""
    from distributed import LocalCluster

    from placement.executors import run_jobs

    from .job_costs import job_costs

    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address=None)  # fmt: skip
    dask = "dask://" + cluster.scheduler_address.removeprefix("tcp://")
    try:
        n = 40
        for executor in ("local", dask):  # start the workers: the overhead is per job
            list(run_jobs(_noop, [(i,) for i in range(4)], executor=executor, n_jobs=2))
        _, local_s = timed(lambda: list(run_jobs(_noop, [(i,) for i in range(n)], n_jobs=2)))
        _, dask_s = timed(lambda: list(run_jobs(_noop, [(i,) for i in range(n)], executor=dask)))
        table.add("executors", "per-job overhead, Dask (2 workers)", dask_s / n * 1000, "ms",
                  "local worker processes (2)", local_s / n * 1000, higher=False)  # fmt: skip
        data = {"params": DATA} if quick else None
        wb = prepare(data, {"network": NET, "train": {"epochs": 1}},
                     compute={"progress": False, "cache_dir": ""})  # fmt: skip
        _shared_windows(table, wb.train, dask, "Dask", "sent once")
        _shared_windows(table, wb.train, "local", "local-worker", "stored once")
        rng = np.random.default_rng(0)
        pool = wb.scorer.pool
        cands = [Candidate.from_sites(pool, rng.choice(pool.names, 6, replace=False).tolist())
                 for _ in range(4)]  # fmt: skip
        epochs = 1 if quick else 3
        for kind, secs_one, whole, shared in job_costs(wb, list(cands[0].sites), epochs):
            table.add("job costs", f"{kind} (carries {whole:.0f} MB whole, {shared:.1f} MB "
                      "shared)", secs_one, "s")  # fmt: skip
        secs = {}
        for label, kw in (("one after another", {"n_jobs": 1}), ("2 local", {"n_jobs": 2}),
                          ("2 Dask", {"executor": dask})):  # fmt: skip
            where = replace(
                wb.runtime, cache_dir="", executor=kw.pop("executor", wb.runtime.executor)
            )
            scorer = replace(wb, runtime=where).build_scorer("retrain", epochs=epochs, **kw)
            _, secs[label] = timed(lambda scorer=scorer: scorer.score(cands))
        for label in ("2 local", "2 Dask"):
            table.add("executors", f"retrain rung, 4 trainings of {epochs} epochs: {label} "
                      "workers", secs[label], "s", "one after another", secs["one after another"],
                      higher=False)  # fmt: skip
    finally:
        cluster.close()


SECTIONS = ["scoring", "strategies", "synthesis", "training", "load", "store", "export",
            "streaming", "executors", "main-job"]  # fmt: skip


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="the under-3-minute form")
    p.add_argument("--device", default="auto")
    p.add_argument("--out", default="results/perf.json")
    p.add_argument(
        "--sections",
        nargs="+",
        default=SECTIONS,
        choices=SECTIONS,
    )
    p.add_argument("--cache-dir", default=None, help="trained-model cache ('' disables)")
    args = p.parse_args(argv)
    device = compute.resolve_device(args.device)
    info = machine(device)
    print(f"machine: {info}\n")
    table = Table()
    extra: dict[str, Any] = {}
    start = time.perf_counter()
    if {"scoring", "strategies"} & set(args.sections):
        compute_cfg = {"progress": False, "cache_dir": args.cache_dir, "device": str(device)}
        if args.quick:
            wb = prepare({"params": DATA}, {"network": NET, "train": {"epochs": 3}},
                         compute=compute_cfg)  # fmt: skip
        else:
            wb = prepare(compute=compute_cfg)
        if "scoring" in args.sections:
            scoring(table, wb, device, args.quick)
        if "strategies" in args.sections:
            extra["strategies"] = strategies(table, wb, device, args.quick)
    if "synthesis" in args.sections:
        synthesis(table, args.quick)
    if "training" in args.sections:
        training(table, device, args.quick)
    if "load" in args.sections and device.type == "cpu":
        under_load(table, args.quick)
    if "store" in args.sections:
        window_store(table, args.quick, device)
    if "export" in args.sections:
        export(table, args.quick)
    if "streaming" in args.sections:
        streaming(table, args.quick)
    if "executors" in args.sections:
        executors(table, args.quick)
    if "main-job" in args.sections:
        extra["main_job"] = main_job(table, args.quick)
    seconds = time.perf_counter() - start
    print(f"\n{seconds:.0f} s in all")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    record = {"machine": info, "quick": args.quick, "seconds": seconds, "rows": table.rows, **extra}
    atomic_write_text(out, json.dumps(record, indent=1, default=json_default))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
