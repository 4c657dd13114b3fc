"""Scorer fidelity: how well cheap scorers rank placements the way retraining does.

    python -m benchmarks.fidelity [--candidates 30] [--retrain-epochs 10] [--finetune-epochs 1]

On the quick benchmark's built-in data (6 subjects), scores the same candidates (half from a
forward-selection trace, half random, 2..12 sites) with the masked scorer on a full-pool and on
an any-subset surrogate, the fine-tune scorer, and the retrain scorer (the reference), then
prints Spearman and Kendall correlations with bootstrap 95 % intervals (resampling
candidates), and each scorer's cost per candidate measured in this one process.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from scipy import stats

from placement import runtime
from placement.core.candidates import Candidate
from placement.scorers import MaskedScorer
from placement.scorers.retrain import RetrainScorer
from strategies.greedy import ForwardStrategy
from surrogates.training import TrainConfig

from .setups import NET, finetune_scorer, workbenches

DATA = {"n_subjects": 6, "trials": 1, "duration": 6.0}


def correlation_interval(a, b, fn, n_boot=2000, seed=0):
    a, b = np.asarray(a), np.asarray(b)
    point = float(fn(a, b).statistic)
    rng = np.random.default_rng(seed)
    boots = []
    for _ in range(n_boot):
        i = rng.integers(0, len(a), len(a))
        if len(set(i)) > 2:
            boots.append(fn(a[i], b[i]).statistic)
    low, high = np.nanquantile(boots, [0.025, 0.975])
    return point, float(low), float(high)


def spearman_difference(a, b, truth, n_boot=4000, seed=0) -> tuple[float, float, float]:
    """Spearman(a, truth) - Spearman(b, truth), with a bootstrap interval resampling the
    candidates jointly for both scorers."""
    a, b, truth = map(np.asarray, (a, b, truth))

    def rho(x, i):
        return stats.spearmanr(x[i], truth[i]).statistic

    every = np.arange(len(truth))
    point = float(rho(a, every) - rho(b, every))
    rng = np.random.default_rng(seed)
    diffs = [
        rho(a, i) - rho(b, i) for i in (rng.integers(0, len(a), len(a)) for _ in range(n_boot))
    ]
    low, high = np.nanquantile(diffs, [0.025, 0.975])
    return point, float(low), float(high)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--candidates", type=int, default=30)
    p.add_argument("--retrain-epochs", type=int, default=10)
    p.add_argument("--finetune-epochs", type=int, default=1)
    p.add_argument("--metric", default="loc_rot_err")
    p.add_argument("--cache-dir", default="")
    p.add_argument("--json", help="also write the results here")
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    full, anys = workbenches(DATA, args.cache_dir)
    t_both = time.perf_counter() - t0
    pool = full.scorer.pool
    rng = np.random.default_rng(0)
    trace = ForwardStrategy().select(MaskedScorer(full.surrogate, full.val), 12, seed=0).trace
    seen: list[Candidate] = []
    for t in trace:
        c = Candidate.from_sites(pool, t["sites"])
        if len(c) >= 2 and c not in seen and len(seen) < args.candidates // 2:
            seen.append(c)
    while len(seen) < args.candidates:
        k = int(rng.integers(2, 13))
        c = Candidate(pool, frozenset(rng.choice(pool.names, k, replace=False)))
        if c not in seen:
            seen.append(c)
    with runtime.settings(cache_dir=args.cache_dir):
        scorers = {
            "masked full-pool": MaskedScorer(full.surrogate, full.val),
            "masked any-subset": MaskedScorer(anys.surrogate, anys.val),
            "fine-tune": finetune_scorer(anys, args.finetune_epochs),
            "retrain": RetrainScorer(
                full.train,
                full.val,
                surrogate_params=NET,
                train_config=TrainConfig(epochs=args.retrain_epochs),
            ),
        }
    values, seconds = {}, {}
    for name, scorer in scorers.items():
        start = time.perf_counter()
        values[name] = [s[args.metric] for s in scorer.score(seen)]
        seconds[name] = (time.perf_counter() - start) / len(seen)
        print(f"scored {len(seen)} candidates with {name}: {seconds[name]:.2f} s each", flush=True)
    truth = values["retrain"]
    print(
        f"\n{len(seen)} candidates (2..12 sites), metric {args.metric}, reference: retrain "
        f"{args.retrain_epochs} epochs; both surrogates trained in {t_both:.0f} s"
    )
    print("| scorer | Spearman [95 % CI] | Kendall [95 % CI] | s per candidate | cost vs retrain |")
    print("|---|---|---|---|---|")
    rows = []
    for name in ("masked full-pool", "masked any-subset", "fine-tune"):
        rho = correlation_interval(values[name], truth, stats.spearmanr)
        tau = correlation_interval(values[name], truth, stats.kendalltau)
        ratio = seconds[name] / seconds["retrain"]
        rows.append({"scorer": name, "spearman": rho, "kendall": tau, "seconds": seconds[name]})
        print(
            f"| {name} | {rho[0]:.2f} [{rho[1]:.2f}, {rho[2]:.2f}] | {tau[0]:.2f} "
            f"[{tau[1]:.2f}, {tau[2]:.2f}] | {seconds[name]:.2f} | {ratio:.1%} |"
        )
    print("\npaired differences of Spearman (same bootstrap resamples of candidates):")
    for a, b in (
        ("masked any-subset", "masked full-pool"),
        ("fine-tune", "masked any-subset"),
        ("fine-tune", "masked full-pool"),
    ):
        d, lo, hi = spearman_difference(values[a], values[b], truth)
        shown = "shown" if lo > 0 or hi < 0 else "not shown (interval holds 0)"
        print(f"  {a} - {b}: {d:+.2f} [{lo:+.2f}, {hi:+.2f}] {shown}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(
                {"rows": rows, "values": values, "candidates": [list(c.sites) for c in seen]},
                f,
                indent=1,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
