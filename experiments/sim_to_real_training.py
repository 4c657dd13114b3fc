"""How much of the sim-to-real error is training length: all 24 sites of one sim-to-real
entry retrained for several epoch counts, tested on its synthetic test subjects and on the
held-out clips.

    python -m experiments.sim_to_real_training [--config sim_to_real_root]
        [--entry extended_clips_n4_root] [--epochs 4 16 40] [--seeds 0 1]
        [--out sim_to_real_training.json]

The config (default ``sim_to_real_root``) gives the data, windows and surrogate size; every
run uses the same windows and seeds, so the epoch counts are compared paired (real error
minus that of the fewest epochs, bootstrap over clips) and each gap ratio has its
cluster-bootstrap interval (:func:`benchmarks.sim_to_real.gap_ratio`).  Early stopping is off
(``patience = epochs``): the runs differ in length only.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from benchmarks.harness import extra_and_real_windows
from benchmarks.sim_to_real import gap_ratio
from benchmarks.stats import fmt_paired
from experiments.common import errors_json, load_entry
from placement.evaluation.stats import paired_difference
from placement.metrics import per_window_errors
from surrogates.evaluation import predict_batched
from surrogates.model import build_surrogate
from surrogates.training import TrainConfig, fit

METRICS = ("loc_rot_err", "sip_err")


def run(
    entry: str, epochs: list[int], seeds: list[int], log=print, config: str = "sim_to_real_root"
) -> dict:
    """Per-window errors ``{epochs: {group: {metric: (seeds, windows)}}}`` and sequences."""
    cfg, ds, _, (train_w, val_w, test_w) = load_entry(config, entry)
    train_w, val_w, real_w = extra_and_real_windows(cfg, ds, train_w, val_w, log)
    params = cfg.surrogate_params.get("transformer", {})
    groups = {"synthetic": test_w, "real": real_w}
    errors = {e: {g: {m: [] for m in METRICS} for g in groups} for e in epochs}
    for n_epochs in epochs:
        for seed in seeds:
            start = time.perf_counter()
            model = build_surrogate(
                "transformer", len(train_w.pool), seed=seed, size=cfg.size, **params
            )
            config = TrainConfig(epochs=n_epochs, seed=seed, patience=n_epochs)
            fit(model, train_w, val_w, config, progress=False)
            for g, w in groups.items():
                per = per_window_errors(
                    predict_batched(model, w.flat), w.y, fps=w.fps, metrics=METRICS
                )
                for m in METRICS:
                    errors[n_epochs][g][m].append(per[m].cpu().numpy())
            log(f"{n_epochs} epochs, seed {seed}: {time.perf_counter() - start:.0f} s")
    seqs = {g: w.sequences for g, w in groups.items()}
    return {"errors": errors, "sequences": seqs}


def table(result: dict, epochs: list[int]) -> list[str]:
    errors, seqs = result["errors"], result["sequences"]
    lines = [
        "| epochs | metric | synthetic | real | gap ratio [95 % CI] | real minus "
        f"{epochs[0]} epochs (paired) |",
        "|---|---|---|---|---|---|",
    ]
    for metric in METRICS:
        for n_epochs in epochs:
            e = errors[n_epochs]
            synth, real = np.mean(e["synthetic"][metric], 0), np.mean(e["real"][metric], 0)
            g, lo, hi = gap_ratio((real, seqs["real"]), (synth, seqs["synthetic"]))
            diff = (
                fmt_paired(
                    paired_difference(
                        np.stack(e["real"][metric]),
                        np.stack(errors[epochs[0]]["real"][metric]),
                        seqs["real"],
                    )
                )
                if n_epochs != epochs[0]
                else "–"
            )
            lines.append(
                f"| {n_epochs} | {metric} | {synth.mean():.2f} | {real.mean():.2f} | "
                f"{g:.2f} [{lo:.2f}, {hi:.2f}] | {diff} |"
            )
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default="sim_to_real_root")
    ap.add_argument("--entry", default="extended_clips_n4_root")
    ap.add_argument("--epochs", type=int, nargs="+", default=[4, 16, 40])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--out", default="sim_to_real_training.json")
    args = ap.parse_args(argv)
    epochs = sorted(args.epochs)
    result = run(args.entry, epochs, args.seeds, config=args.config)
    print("\n".join(table(result, epochs)))
    with open(args.out, "w") as f:
        json.dump(
            {
                "config": vars(args),
                "errors": errors_json(result["errors"]),
                "sequences": {g: s.tolist() for g, s in result["sequences"].items()},
            },
            f,
        )
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
