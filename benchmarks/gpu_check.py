"""Does the accelerator path work? One short run of everything a GPU takes, in one table.

    python -m benchmarks.gpu_check                 # on the GPU ("auto"), about 5 minutes
    python -m benchmarks.gpu_check --device cpu    # the parts a CPU can run (the tests do)

Each row is one check on ``--device`` and what it found; a check that cannot run there says
why (``skipped: ...``) and a check that breaks records the error and the run goes on, so one
run finds every defect.  Checks:

1. training, both architectures, every precision the device runs (fp32, bf16, fp16), with
   any-subset masks and sensor errors; a training interrupted after its first epoch and
   resumed from its checkpoint (the largest weight difference from the uninterrupted one);
   a training streamed from a window store (against the stacked windows);
2. masked scoring at several batch sizes, against the same model's scores on the CPU;
3. the ablation and Shapley strategies: the sites they choose, against the CPU's choice;
4. the retrain scorer with two worker processes, and the fine-tune scorer;
5. host synchronisations per training step (``torch.cuda.set_sync_debug_mode``; CUDA only).

Exit code 1 when a check failed; 2 when the device is not available.
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
import tempfile
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from placement import compute, runtime
from placement.core.candidates import Candidate
from placement.core.errors import InputError
from placement.data.synthetic import synthetic_dataset
from placement.runtime import Runtime
from placement.scorers import MaskedScorer
from placement.scorers.finetune import FinetuneScorer
from placement.scorers.retrain import RetrainScorer
from surrogates.model import build_surrogate
from surrogates.training import TrainConfig, fit

#: the data and networks: small enough for minutes on one GPU, ``tiny`` for the test suite
SETUPS = {
    "default": {
        "data": {"n_subjects": 6, "trials": 1, "duration": 6.0},
        "window": 64,
        "net": {"transformer": {}, "birnn": {}},
        "epochs": 2,
    },
    "tiny": {
        "data": {"n_subjects": 4, "trials": 1, "duration": 2.0, "activities": ["walk", "waving"]},
        "window": 32,
        "net": {
            "transformer": {"d_model": 16, "layers": 1, "heads": 2, "ff": 32},
            "birnn": {"hidden": 16, "layers": 1},
        },
        "epochs": 2,
    },
}


class Checks:
    """The table: each check's row, its errors recorded rather than raised."""

    def __init__(self) -> None:
        self.rows: list[dict[str, Any]] = []

    def run(self, check: str, setting: str, fn: Callable[[], str]) -> None:
        start = time.perf_counter()
        try:
            result = fn()
        except Exception as exc:  # a defect to report, not a reason to stop
            result = f"FAILED: {type(exc).__name__}: {exc}"[:300]
        row = {"check": check, "setting": setting, "result": result}
        self.rows.append({**row, "seconds": round(time.perf_counter() - start, 2)})

    def skip(self, check: str, setting: str, why: str) -> None:
        self.rows.append({"check": check, "setting": setting, "result": f"skipped: {why}"})

    @property
    def failed(self) -> list[dict[str, Any]]:
        return [r for r in self.rows if r["result"].startswith("FAILED")]

    def text(self) -> str:
        widths = [max(len(str(r.get(c, ""))) for r in self.rows) for c in ("check", "setting")]
        lines = []
        for r in self.rows:
            secs = f"{r['seconds']:7.1f} s" if "seconds" in r else " " * 9
            lines.append(
                f"{r['check']:<{widths[0]}}  {r['setting']:<{widths[1]}}  {secs}  {r['result']}"
            )
        return "\n".join(lines)


def windows(setup: dict, store: str | None = None):
    """Training and validation windows (frame-backed, under ``store``, when given)."""
    data = synthetic_dataset(**setup["data"], seed=0)
    w = setup["window"]
    train, val, _, _ = data.split_windows(w, w, split=(0.25, 0.25), store=store)
    return train, val


def _from_store(setup, train, val, dev) -> str:
    """The frame-backed path (batches gathered on the host, page-locked on a GPU) trains to
    the weights the stacked windows give."""
    cfg = TrainConfig(epochs=1, patience=1, device=str(dev))
    net = setup["net"]["transformer"]
    stacked = build_surrogate("transformer", len(train.pool), seed=0, **net)
    fit(stacked, train, val, cfg, progress=False)
    with tempfile.TemporaryDirectory() as folder:
        s_train, s_val = windows(setup, store=folder)
        streamed = build_surrogate("transformer", len(train.pool), seed=0, **net)
        fit(streamed, s_train, s_val, cfg, progress=False)
    pairs = zip(stacked.parameters(), streamed.parameters())
    diff = max(float((a - b).detach().abs().max()) for a, b in pairs)
    return f"ok, max |weight difference from stacked windows| {diff:.2g}"


def precisions(dev: torch.device) -> dict[str, str | None]:
    """Each precision and why the device cannot run it (None: it can)."""
    out: dict[str, str | None] = {}
    for p in ("fp32", "bf16", "fp16"):
        try:
            Runtime.resolve(dev, p)
            out[p] = None
        except InputError as exc:
            out[p] = str(exc).split(";")[0]
    return out


def check_training(t: Checks, setup, train, val, dev) -> dict[str, Any]:
    models = {}
    epochs = setup["epochs"]
    for arch, net in setup["net"].items():
        for p, why in precisions(dev).items():
            if why:
                t.skip("train", f"{arch} {p}", why)
                continue

            def train_one(arch=arch, net=net, p=p) -> str:
                model = build_surrogate(arch, len(train.pool), seed=0, any_subset=True, **net)
                cfg = TrainConfig(epochs=epochs, patience=epochs, any_subset=True,
                                  sensors="watch", precision=p, device=str(dev))  # fmt: skip
                info = fit(model, train, val, cfg, progress=False)
                models[arch, p] = model
                loss = info["history"][-1]["val_loss"]
                if not np.isfinite(loss):
                    return "FAILED: the validation loss is not finite"
                return f"ok, val loss {loss:.6g}"

            t.run("train (any-subset, watch errors)", f"{arch} {p}", train_one)
        resume = lambda a=arch, n=net: _resumed(a, n, train, val, dev, epochs)  # noqa: E731
        t.run("train, interrupted and resumed", f"{arch} fp32", resume)
    t.run("train from a window store", "transformer fp32",
          lambda: _from_store(setup, train, val, dev))  # fmt: skip
    return models


class _Stop(Exception):
    pass


def _resumed(arch, net, train, val, dev, epochs) -> str:
    cfg = TrainConfig(epochs=epochs, patience=epochs, device=str(dev))
    whole = build_surrogate(arch, len(train.pool), seed=0, **net)
    fit(whole, train, val, cfg, progress=False)

    def stop(epoch, _losses):
        if epoch == 0:
            raise _Stop

    with tempfile.TemporaryDirectory() as folder:
        ckpt = Path(folder) / "run.pt"
        resumed = build_surrogate(arch, len(train.pool), seed=0, **net)
        try:
            fit(resumed, train, val, cfg, progress=False, checkpoint=ckpt, callbacks=[stop])
        except _Stop:
            pass
        fit(resumed, train, val, cfg, progress=False, checkpoint=ckpt)
    pairs = zip(whole.parameters(), resumed.parameters())
    diff = max(float((a - b).detach().abs().max()) for a, b in pairs)
    return f"ok, max |weight difference| {diff:.2g}"


def check_scoring(t: Checks, model, val, dev) -> None:
    rng = np.random.default_rng(0)
    names = val.pool.names
    cands = [Candidate.from_sites(val.pool, rng.choice(names, 6, replace=False)) for _ in range(8)]
    ref = [s["loc_rot_err"] for s in MaskedScorer(model, val, device="cpu").score(cands)]
    for batch in (16, 64, 256):

        def score(batch=batch) -> str:
            got = MaskedScorer(model, val, batch_size=batch, device=dev).score(cands)
            diff = max(abs(g["loc_rot_err"] - r) for g, r in zip(got, ref))
            return f"ok, max |score - CPU score| {diff:.2g}°"

        t.run("masked scoring", f"batch {batch}", score)


def check_strategies(t: Checks, model, val, dev) -> None:
    from placement.core import registry

    for name, params in (("ablation", {}), ("shapley", {"n_samples": 2})):

        def choose(name=name, params=params) -> str:
            strategy = registry.load("strategy", name).from_params(params)
            sites = [
                strategy.select(MaskedScorer(model, val, device=d), 4, seed=0).sites
                for d in (dev, "cpu")
            ]
            same = "the CPU's" if sites[0] == sites[1] else f"not the CPU's {list(sites[1])}"
            return f"ok, {list(sites[0])} ({same})"

        t.run("strategy", name, choose)


def check_scorers(t: Checks, setup, base, train, val, dev) -> None:
    cand = [Candidate.from_sites(val.pool, val.pool.names[:4])]
    cfg = TrainConfig(epochs=1, patience=1, device=str(dev))
    net = setup["net"]["transformer"]

    def retrain() -> str:
        with tempfile.TemporaryDirectory() as cache, runtime.settings(cache_dir=cache):
            two = Candidate.from_sites(val.pool, val.pool.names[4:8])
            scorer = RetrainScorer(train, val, surrogate_params=net, train_config=cfg, n_jobs=2)
            got = scorer.score([*cand, two])
        return f"ok, {got[0]['loc_rot_err']:.4g}° and {got[1]['loc_rot_err']:.4g}°"

    def finetune() -> str:
        with tempfile.TemporaryDirectory() as cache, runtime.settings(cache_dir=cache):
            scorer = FinetuneScorer(copy.deepcopy(base), train, val, train_config=cfg)
            return f"ok, {scorer.score(cand)[0]['loc_rot_err']:.4g}°"

    t.run("retrain scorer", "2 workers", retrain)
    t.run("fine-tune scorer", "1 epoch", finetune)


def check_syncs(t: Checks, setup, train, val, dev) -> None:
    if dev.type != "cuda":
        t.skip("host syncs per training step", "transformer fp32", "needs a CUDA GPU")
        return

    def count() -> str:
        model = build_surrogate("transformer", len(train.pool), **setup["net"]["transformer"])
        cfg = TrainConfig(epochs=1, patience=1, device=str(dev))
        steps = -(-len(train) // cfg.batch_size)
        with warnings.catch_warnings(record=True) as seen:
            warnings.simplefilter("always")
            torch.cuda.set_sync_debug_mode("warn")
            try:
                fit(model, train, val, cfg, progress=False)
            finally:
                torch.cuda.set_sync_debug_mode("default")
        syncs = sum("synchroniz" in str(w.message) for w in seen)
        return f"ok, {syncs / steps:.1f} per step ({syncs} in {steps} steps and validation)"

    t.run("host syncs per training step", "transformer fp32", count)


def run_checks(device: str = "auto", setup: str = "default") -> Checks:
    dev = compute.resolve_device(device)
    s = SETUPS[setup]
    t = Checks()
    train, val = windows(s)
    models = check_training(t, s, train, val, dev)
    base = models.get(("transformer", "fp32"))
    if base is None:
        t.skip("masked scoring, strategies, scorers", "", "no fp32 transformer trained")
        return t
    check_scoring(t, base, val, dev)
    check_strategies(t, base, val, dev)
    check_scorers(t, s, base, train, val, dev)
    check_syncs(t, s, train, val, dev)
    return t


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default="auto", help="auto (default), cuda, cuda:N, mps or cpu")
    p.add_argument("--tiny", action="store_true", help="the test suite's tiny data and networks")
    p.add_argument("--out", help="also write the rows as JSON here")
    args = p.parse_args(argv)
    try:
        dev = compute.resolve_device(args.device)
    except InputError as exc:
        print(f"gpu_check: error: {exc}", file=sys.stderr)
        return 2
    info = f"torch {torch.__version__}, device {dev}"
    if dev.type == "cuda":
        info += f" ({torch.cuda.get_device_name(dev)})"
    print(info)
    t = run_checks(str(dev), "tiny" if args.tiny else "default")
    print(t.text())
    if args.out:
        Path(args.out).write_text(json.dumps({"machine": info, "rows": t.rows}, indent=1))
    return 1 if t.failed else 0


if __name__ == "__main__":
    sys.exit(main())
