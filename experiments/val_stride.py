"""Validation windows every 64 frames (each frame scored once) against every 32 (each frame
twice, the windows overlapping by half), on the main job's data and surrogate.

    python -m experiments.val_stride [--data quick|main] [--placements 20] [--retrain-epochs 10]

One process, one surrogate and two masked scorers on the same validation subjects, their
windows every 32 and every 64 frames.  ``--data main`` is the main job's data and surrogate;
``quick`` (the default) the fidelity benchmark's (:mod:`benchmarks.fidelity`: 6 subjects,
6-second trials, the small network trained 8 epochs), where a retraining takes seconds, not
minutes.  Prints:

- forward selection (``screen="auto"``) with each: seconds, evaluations, the chosen six;
- over ``--placements`` six-site placements (half from the search's trace, half random) the
  fidelity of each scorer, the Spearman of its errors against retraining's (each placement
  retrained once, scored on the stride-32 windows), with the paired bootstrap difference of
  the two Spearmans (:func:`benchmarks.fidelity.spearman_difference`);
- the Spearman between the two masked scorers over the same placements.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy import stats

from benchmarks.fidelity import DATA, correlation_interval, spearman_difference
from benchmarks.setups import NET
from placement import runtime
from placement.core.candidates import Candidate
from placement.run.api import prepare
from placement.scorers import MaskedScorer
from placement.scorers.retrain import RetrainScorer
from strategies.greedy import ForwardStrategy
from surrogates.training import TrainConfig


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cache-dir", default=None)
    p.add_argument("--placements", type=int, default=20)
    p.add_argument("--retrain-epochs", type=int, default=10)
    p.add_argument("--data", choices=("quick", "main"), default="quick")
    args = p.parse_args(argv)
    quick = args.data == "quick"
    data = {"val_stride": 32, **({"params": DATA} if quick else {})}
    network = {"network": NET, "train": {"epochs": 8}} if quick else None
    wb = prepare(data=data, surrogate=network,
                 compute={"progress": False, "cache_dir": args.cache_dir})  # fmt: skip
    val_split = wb.dataset.subset(wb.config["split_subjects"]["val"])
    windows = {32: wb.scorer.windows, 64: val_split.windows(64, 64)}
    scorers = {s: MaskedScorer(wb.scorer.model, w) for s, w in windows.items()}
    traces = {}
    for stride, scorer in scorers.items():
        start = time.perf_counter()
        sel = ForwardStrategy().select(scorer, 6, seed=0)
        seconds = time.perf_counter() - start
        traces[stride] = sel.trace
        print(f"validation windows every {stride} frames: {len(windows[stride])} windows; "
              f"forward {seconds:.1f} s, {sel.cost['evaluations']} evaluations, chose "
              f"{', '.join(sel.sites)}")  # fmt: skip
    pool = wb.scorer.pool
    seen: list[Candidate] = []
    for t in traces[32]:
        c = Candidate.from_sites(pool, t["sites"])
        if len(c) == 6 and c not in seen and len(seen) < args.placements // 2:
            seen.append(c)
    rng = np.random.default_rng(0)
    while len(seen) < args.placements:
        c = Candidate(pool, frozenset(rng.choice(pool.names, 6, replace=False)))
        if c not in seen:
            seen.append(c)
    metric = wb.scorer.objective
    masked = {s: [r[metric] for r in sc.score(seen)] for s, sc in scorers.items()}
    with runtime.settings(cache_dir=args.cache_dir):
        retrain = RetrainScorer(wb.train, windows[32], "transformer",
                                surrogate_params=NET if quick else None,
                                train_config=TrainConfig(epochs=args.retrain_epochs))  # fmt: skip
    start = time.perf_counter()
    truth = [r[metric] for r in retrain.score(seen)]
    print(f"\n{len(seen)} six-site placements retrained ({args.retrain_epochs} epochs) in "
          f"{time.perf_counter() - start:.0f} s; {metric} on the stride-32 windows")  # fmt: skip
    for stride in (32, 64):
        rho = correlation_interval(masked[stride], truth, stats.spearmanr)
        print(f"  masked, windows every {stride}: Spearman against retraining "
              f"{rho[0]:.3f} [{rho[1]:.3f}, {rho[2]:.3f}]")  # fmt: skip
    d, lo, hi = spearman_difference(masked[64], masked[32], truth)
    shown = "shown" if lo > 0 or hi < 0 else "not shown (the interval holds 0)"
    print(f"  every 64 - every 32: {d:+.3f} [{lo:+.3f}, {hi:+.3f}] {shown}")
    between = stats.spearmanr(masked[32], masked[64]).statistic
    print(f"  Spearman between the two masked scorers: {between:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
