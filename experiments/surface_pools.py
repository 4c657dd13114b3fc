"""Surface pools: what each strategy costs at 24 / 100 / 400 sites, and the best six on the
joint pool against the surface pool and the zone-restricted surface pool, retrained.

    python -m experiments.surface_pools [--sizes 24 100 400] [--seeds 2] [--out results/surface]

On the quick benchmark's data (8 subjects; the same motions for every pool, so test windows
pair across pools):

1. **Cost**: per pool size, one whole-pool surrogate; each strategy's wall time and scorer
   evaluations for k = 6, run where its projected time fits ``--limit`` and otherwise
   projected: its evaluation count (e.g. ``(N^2 - k^2) / 2 + k`` for exact backward, ``k N``
   for forward, ``N`` Captum passes for ablation) times the seconds per evaluation measured on
   that pool.
2. **Quality**: the best 6 chosen by backward elimination (screened) on the 24 joints, on
   ``surface:100``, and on ``surface:100`` restricted to the zones wrist, pocket, head, shoe
   (at most one per zone); each retrained with ``--seeds`` seeds and tested on the held-out
   subjects; paired differences (95 % bootstrap CI over test sequences and seeds, sign-flip
   p-value) against the joint pool's choice.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from benchmarks.setups import DATA, NET
from benchmarks.stats import fmt_paired
from placement.body.pools import zone_constraints
from placement.core import registry
from placement.core.candidates import Candidate
from placement.core.constraints import Constraints
from placement.core.io import atomic_write_text, json_default
from placement.evaluation.stats import mean_interval, paired_difference
from placement.run.api import prepare
from placement.scorers.retrain import RetrainScorer
from surrogates.training import TrainConfig

STRATEGIES = {
    "ablation": {},
    "shapley": {"n_samples": 5},
    "forward": {},
    "backward (screened 65 windows)": {"screen": 65, "screen_keep": 3},
    "optuna (100 trials)": {"n_trials": 100},
    "random (100)": {"n_candidates": 100},
}
ZONES = ["wrist", "pocket", "head", "shoe"]


def _workbench(pool: str):
    return prepare(
        {"params": {**DATA, "pool": pool}},
        {"network": NET, "train": {"epochs": 8}},
        compute={"progress": False},
    )


def _evaluations(label: str, n: int, k: int) -> float:
    """About how many full-validation evaluations (or Captum passes) a strategy makes."""
    if label.startswith("ablation"):
        return n
    if label.startswith("shapley"):
        return STRATEGIES[label]["n_samples"] * n
    if label.startswith("forward"):
        return k * n - k * k / 2
    if label.startswith("backward (screened"):  # on a quarter of the windows, plus the keeps
        return (n * n - k * k) / 2 / 4 + STRATEGIES[label]["screen_keep"] * (n - k)
    if label.startswith("backward"):
        return (n * n - k * k) / 2 + k
    return 100


def cost(sizes, k: int, limit_s: float) -> list[dict]:
    """Each strategy run where its projection fits ``limit_s``; otherwise its projected time
    from the seconds per evaluation measured on the same pool (random search's)."""
    rows = []
    labels = [*STRATEGIES, "backward (exact)"]
    for n in sizes:
        wb = _workbench("joints" if n == 24 else f"surface:{n}")
        start = time.perf_counter()
        registry.load("strategy", "random")(n_candidates=30).select(wb.scorer, k, seed=1)
        per_eval = (time.perf_counter() - start) / max(wb.scorer.cost.evaluations, 1)
        for label in labels:
            params = STRATEGIES.get(label, {})
            name = label.split(" ")[0]
            guess = _evaluations(label, n, k) * per_eval
            if guess > limit_s:
                row = {"seconds": guess, "evaluations": round(_evaluations(label, n, k)),
                       "projected": True}  # fmt: skip
            else:
                wb.scorer.clear_cache()  # every strategy pays for its own evaluations
                before = wb.scorer.cost.evaluations
                start = time.perf_counter()
                registry.load("strategy", name)(**params).select(wb.scorer, k, seed=0)
                row = {
                    "seconds": time.perf_counter() - start,
                    "evaluations": wb.scorer.cost.evaluations - before,
                    "projected": False,
                }
            rows.append({"pool": n, "strategy": label, **row})
            tag = " (projected)" if row["projected"] else ""
            print(f"| {n} | {label} | {row['seconds']:.1f} s{tag} | {row['evaluations']} |",
                  flush=True)  # fmt: skip
        print(f"| {n} | (seconds per evaluation) | {per_eval:.3f} s | |", flush=True)
    return rows


def quality(k: int, seeds: int) -> dict:
    picks = {}
    setups = {
        "24 joints": ("joints", None),
        "surface:100": ("surface:100", None),
        "surface:100, zones wrist/pocket/head/shoe": ("surface:100", ZONES),
    }
    benches = {}
    for label, (pool, zones) in setups.items():
        wb = benches.get(pool) or _workbench(pool)
        benches[pool] = wb
        constraints = None
        if zones:
            constraints = Constraints.from_dict(zone_constraints(wb.scorer.pool, zones))
        strategy = registry.load("strategy", "backward")(screen=65, screen_keep=3)
        sel = strategy.select(wb.scorer, k, constraints=constraints, seed=0)
        retrain = RetrainScorer(
            wb.train, wb.val, "transformer", surrogate_params=NET,
            train_config=TrainConfig(epochs=3),
        )  # fmt: skip
        cand = Candidate.from_sites(wb.scorer.pool, sel.sites)
        errors = retrain.per_window([cand], wb.test, list(range(seeds)))[0]["loc_rot_err"]
        picks[label] = {"sites": list(sel.sites), "errors": errors, "seqs": wb.test.sequences}
        m, lo, hi = mean_interval(errors, wb.test.sequences)
        print(f"| {label} | {', '.join(sel.sites)} | {m:.2f} [{lo:.2f}, {hi:.2f}] |", flush=True)
    base = picks["24 joints"]
    out = {}
    for label, p in picks.items():
        m, lo, hi = mean_interval(p["errors"], p["seqs"])
        entry = {"sites": p["sites"], "mean": m, "low": lo, "high": hi}
        if label != "24 joints":
            assert list(p["seqs"]) == list(base["seqs"])  # the same test windows, paired
            diff = paired_difference(p["errors"], base["errors"], p["seqs"])
            entry["minus_joints"] = diff.to_dict()
            print(f"  {label} - 24 joints: {fmt_paired(diff)}")
        out[label] = entry
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", type=int, nargs="+", default=[24, 100, 400])
    p.add_argument("--k", type=int, default=6)
    p.add_argument("--seeds", type=int, default=2)
    p.add_argument("--limit", type=float, default=240.0, metavar="S",
                   help="run a strategy only if its projected time is below this")  # fmt: skip
    p.add_argument("--skip-cost", action="store_true")
    p.add_argument("--skip-quality", action="store_true")
    p.add_argument("--out", default="results/surface")
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    record = {"config": vars(args)}
    start = time.perf_counter()
    if not args.skip_cost:
        print("| pool | strategy | wall time | evaluations |\n|---|---|---|---|")
        record["cost"] = cost(args.sizes, args.k, args.limit)
    if not args.skip_quality:
        print("\n| pool | best 6 (screened backward) | retrained loc_rot_err [95% CI] |")
        print("|---|---|---|")
        record["quality"] = quality(args.k, args.seeds)
    record["seconds"] = time.perf_counter() - start
    atomic_write_text(out / "surface.json", json.dumps(record, indent=1, default=json_default))
    print(f"\n{record['seconds']:.0f} s; wrote {out / 'surface.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
