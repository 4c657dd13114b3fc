"""Strategy quality at equal budget, over several seeds.

    python -m benchmarks.strategy_quality [--seeds 5] [--budget 40] [--k 6]

On the quick benchmark's built-in data (8 subjects):

1. **Optuna against random at equal evaluations** (full pool, k sites, masked scorer): the best
   objective each finds with ``--optuna-budget`` evaluations (Optuna's default, 60), per
   seed, and the paired difference across seeds (the sign-flip test and its inverted interval).
2. **Every strategy at equal budget** (full pool, k sites, masked scorer), each result then
   scored by the fine-tune scorer (the high-fidelity middle rung; docs/verification.md): its
   error relative to the best placement any strategy found, mean over seeds.
3. **Gap to the optimum on a reduced pool** (10 sites, k = 3) where exhaustive search is
   affordable, every strategy driven by the fine-tune scorer itself at ``--budget``
   evaluations: the gap between what it returns and the exhaustive optimum.

Every number comes from this one process.  Fine-tuned placements are cached on disk, so a
placement several runs ask for is fine-tuned once; each run still has a fresh scorer, so its
evaluations are counted against its own budget.
"""

from __future__ import annotations

import argparse
import json
import tempfile

import numpy as np

from placement.core import registry
from placement.core.candidates import Candidate
from placement.scorers import MaskedScorer
from placement.stats import paired_difference
from strategies.base import Budget

from .setups import DATA, finetune_scorer, workbenches

REDUCED = (
    "pelvis",
    "spine3",
    "head",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_knee",
    "right_knee",
    "left_ankle",
)
SEARCHES = ("backward", "forward", "optuna", "random")


def _params(name: str, budget: int) -> dict:
    return {"optuna": {"n_trials": budget}, "random": {"n_candidates": budget}}.get(name, {})


def across_seeds(a, b):
    """Paired difference a - b over seeds (each seed one unit)."""
    a, b = np.asarray(a, float)[None], np.asarray(b, float)[None]
    return paired_difference(a, b)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--budget", type=int, default=40, help="evaluations in parts 2 and 3")
    p.add_argument(
        "--optuna-budget", type=int, default=60, help="part 1: Optuna's default n_trials"
    )
    p.add_argument("--k", type=int, default=6)
    p.add_argument(
        "--cache-dir",
        default=None,
        help="disk cache (default: a temporary folder; fine-tuned placements are reused "
        "across runs from it, yet counted as evaluations by each fresh scorer)",
    )
    p.add_argument("--json")
    args = p.parse_args(argv)
    if args.cache_dir is None:
        args.cache_dir = tempfile.mkdtemp(prefix="imuopt-quality-")
    wb, anys = workbenches(DATA, args.cache_dir)
    obj = wb.scorer.objective
    ft = finetune_scorer(anys, 1, args.cache_dir)
    seeds = range(args.seeds)
    out: dict = {"budget": args.budget, "k": args.k, "seeds": list(seeds)}

    # 1. Optuna against random at equal evaluations
    best = {name: [] for name in ("optuna", "random")}
    for seed in seeds:
        for name in best:
            cls = registry.load("strategy", name)
            sel = cls(**_params(name, args.optuna_budget)).select(
                MaskedScorer(wb.surrogate, wb.val), args.k, seed=seed
            )
            best[name].append(sel.score[obj])
    c = across_seeds(best["optuna"], best["random"])
    out["optuna_vs_random"] = {**best, "comparison": c.to_dict()}
    print(f"1. best masked {obj} found with {args.optuna_budget} evaluations, k={args.k}, per seed")
    for name, vals in best.items():
        print(
            f"   {name:<8} " + " ".join(f"{v:6.2f}" for v in vals) + f"   mean {np.mean(vals):.2f}"
        )
    print("   " + c.verdict("optuna", "random", "°"))

    # 2. every strategy at equal budget, results judged by the fine-tune scorer
    judged: dict[str, list[float]] = {}
    chosen: dict[str, list[list[str]]] = {}
    for name in ("ablation", "shapley", *SEARCHES):
        cls = registry.load("strategy", name)
        for seed in seeds:
            params = {"n_samples": 5} if name == "shapley" else _params(name, args.budget)
            sel = cls(**params).select(
                MaskedScorer(wb.surrogate, wb.val),
                args.k,
                seed=seed,
                budget=Budget(evaluations=args.budget),
            )
            cand = Candidate.from_sites(ft.pool, sel.sites)
            judged.setdefault(name, []).append(ft.score_one(cand)[obj])
            chosen.setdefault(name, []).append(list(sel.sites))
    top = min(min(v) for v in judged.values())
    print(
        f"\n2. every strategy with at most {args.budget} masked evaluations (k={args.k}), "
        f"result scored by fine-tuning (1 epoch from the any-subset supernet)"
    )
    print(f"   | strategy | fine-tuned {obj} ° (mean over seeds) | vs best found | distinct |")
    print("   |---|---|---|---|")
    for name, vals in judged.items():
        distinct = len({tuple(x) for x in chosen[name]})
        print(f"   | {name} | {np.mean(vals):.2f} | {np.mean(vals) - top:+.2f} | {distinct} |")
    out["equal_budget"] = {"judged": judged, "chosen": chosen, "best": top}

    # 3. gap to the exhaustive optimum on a reduced pool, driven by the fine-tune scorer
    k3 = 3
    exhaustive = registry.load("strategy", "exhaustive")().select(ft, k3, pool=REDUCED)
    optimum = exhaustive.score[obj]
    budget3 = max(10, args.budget // 2)
    print(
        f"\n3. pool of {len(REDUCED)} sites, k={k3}, fine-tune scorer; exhaustive optimum "
        f"{optimum:.2f}° ({', '.join(exhaustive.sites)}) from {exhaustive.cost['evaluations']} "
        f"evaluations; each strategy at most {budget3} evaluations"
    )
    print("   | strategy | gap to optimum ° (mean [min, max] over seeds) | found the optimum |")
    print("   |---|---|---|")
    gaps: dict[str, list[float]] = {}
    for name in SEARCHES:
        cls = registry.load("strategy", name)
        for seed in seeds:
            fresh = finetune_scorer(anys, 1, args.cache_dir)
            sel = cls(**_params(name, budget3)).select(
                fresh, k3, pool=REDUCED, seed=seed, budget=Budget(evaluations=budget3)
            )
            gaps.setdefault(name, []).append(sel.score[obj] - optimum)
        g = np.array(gaps[name])
        hits = int(np.sum(g <= 1e-9))
        print(f"   | {name} | {g.mean():.2f} [{g.min():.2f}, {g.max():.2f}] | {hits}/{len(g)} |")
    out["reduced_pool"] = {"optimum": optimum, "sites": list(exhaustive.sites), "gaps": gaps}
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1, default=str)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
