"""Strategy quality: every strategy with and without the swap refinement, over seeds, on a
planted problem and on the built-in data, then the placements retrained.

    python -m benchmarks.strategy_quality [--seeds 6] [--budget 450] [--k 6] [--json F]
        [--executor dask://HOST:PORT]

1. **Interacting planted problem** (:func:`placement.testing.interacting_dataset`, its exact
   oracle): per strategy at its defaults, plain and ``refine="swap"``, every run capped at
   ``--budget`` evaluations: the planted sites it recovered, its gap to the planted six,
   evaluations and seconds.
2. **Built-in data** (the quick benchmark's, 8 subjects; the full-pool surrogate's masked
   scorer): the same table, the gap taken to the best placement any run found.
3. **Equal evaluations**: Optuna at forward selection's evaluation count, and at its own
   default, against forward, paired across seeds (the sign-flip test and its inverted
   interval; forward is the same every seed).
4. **Retrained**: the distinct placements of the paper's ablation, of Optuna (seed 0), of
   forward and backward, each with and without the refinement, and DIP-IMU's six, each
   retrained ``--verify-seeds`` times on the training subjects and scored on the test
   subjects; the refinement's effect paired per test sequence.

Strategies that draw no random numbers (ablation, backward, forward, fixed; the shipped
determinism check holds them to it) run once and stand for every seed.  Intervals over seeds
are bootstrap intervals of the mean (:func:`placement.evaluation.stats.mean_interval`).
Every number comes from this one run.  With ``--executor`` each strategy run of parts 1 and 2
and each retraining of part 4 is a job there (the answers are the same; the seconds are then
each worker's, beside the others).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time

import numpy as np

from placement import runtime
from placement.core import registry
from placement.core.candidates import Candidate
from placement.core.scoring import Scorer
from placement.evaluation.stats import mean_interval, paired_difference
from placement.executors import check_executor, executor_forms, run_jobs
from placement.scorers import MaskedScorer, RetrainScorer
from placement.testing import INTERACTING_SIGNAL, interacting_scorer
from strategies.base import Budget
from strategies.helpers.refine import build_strategy
from surrogates.training import TrainConfig

from .setups import DATA, NET, workbenches

STRATEGIES = ("ablation", "shapley", "backward", "forward", "optuna", "random", "fixed")
#: strategies that use no random numbers: one run is every seed's
DETERMINISTIC = {"ablation", "backward", "forward", "fixed"}


def run_table(
    scorer: Scorer, k: int, seeds: range, budget: int, label: str, executor: str = "local"
) -> dict[str, dict]:
    """Every strategy, plain and refined, per seed, each run on ``scorer`` with nothing cached
    (one job each, on ``executor``): sites, objective, evaluations, seconds."""
    keys, jobs = [], []
    for name in STRATEGIES:
        for refine in (None, "swap"):
            keys.append((name, name + (" + swap" if refine else "")))
            for seed in [seeds[0]] if name in DETERMINISTIC else seeds:
                jobs.append((scorer, name, refine, k, seed, budget))
    done = iter(run_jobs(_one_run, jobs, executor=executor))
    runs: dict[str, dict] = {}
    for name, key in keys:
        rows = [next(done) for _ in ([seeds[0]] if name in DETERMINISTIC else seeds)]
        runs[key] = {"runs": rows * (len(seeds) if name in DETERMINISTIC else 1)}
        print(f"   [{label}] {key}: {np.mean([r['score'] for r in rows]):.3f}", flush=True)
    return runs


def _one_run(scorer: Scorer, name: str, refine, k: int, seed: int, budget: int) -> dict:
    """One strategy run on ``scorer`` with nothing cached, so each run pays for its own
    evaluations (a job: module level; a cluster's job gets its own copy of the scorer)."""
    scorer.clear_cache()
    start = time.perf_counter()
    sel = build_strategy(registry.load("strategy", name), {"refine": refine}).select(
        scorer, k, seed=seed, budget=Budget(evaluations=budget)
    )
    return {
        "seed": seed, "sites": list(sel.sites), "score": sel.score[sel.objective],
        "evaluations": sel.cost["evaluations"], "seconds": time.perf_counter() - start,
    }  # fmt: skip


def _interval(values) -> str:
    mean, low, high = mean_interval(np.asarray(values, float)[None])
    return f"{mean:.2f} [{low:.2f}, {high:.2f}]"


def print_table(runs: dict[str, dict], best: float, planted: set[str] | None) -> None:
    head = "| strategy | " + ("planted sites found | exact |" if planted else "")
    print(head + " gap to best ° | evaluations | seconds |")
    print("|---" * (6 if planted else 4) + "|")
    for key, r in runs.items():
        rows = r["runs"]
        cells = []
        if planted:
            found = [len(set(x["sites"]) & planted) for x in rows]
            cells += [_interval(found), f"{sum(f == len(planted) for f in found)}/{len(rows)}"]
        gaps = [x["score"] - best for x in rows]
        cells += [_interval(gaps), f"{np.mean([x['evaluations'] for x in rows]):.0f}",
                  f"{np.mean([x['seconds'] for x in rows]):.1f}"]  # fmt: skip
        r["gap"] = gaps
        print(f"| {key} | " + " | ".join(cells) + " |")


def equal_evaluations(wb, k: int, seeds: range) -> dict:
    """Optuna at forward's evaluations and at its default, against forward, across seeds."""
    forward = registry.load("strategy", "forward")().select(MaskedScorer(wb.surrogate, wb.val), k)
    n = int(forward.cost["evaluations"])
    out = {"forward": {"sites": list(forward.sites), "score": forward.score[forward.objective],
                       "evaluations": n}}  # fmt: skip
    for trials in (n, 60):
        best = []
        for seed in seeds:
            sel = registry.load("strategy", "optuna")(n_trials=trials).select(
                MaskedScorer(wb.surrogate, wb.val), k, seed=seed
            )
            best.append(sel.score[sel.objective])
        ref = np.full((1, len(best)), out["forward"]["score"])
        c = paired_difference(np.array(best)[None], ref)
        out[f"optuna_{trials}"] = {"scores": best, "comparison": c.to_dict()}
        per_seed = " ".join(f"{v:.3f}" for v in best)
        verdict = c.verdict("optuna", "forward", "°")
        print(f"   optuna at {trials} evaluations, per seed: {per_seed}; forward ({n}): "
              f"{out['forward']['score']:.3f}\n   {verdict}")  # fmt: skip
    return out


def retrained(
    wb, runs: dict, k: int, epochs: int, n_seeds: int, cache_dir, executor: str = "local"
) -> dict:
    """Retrain each strategy's seed-0 placement (plain and refined) and dip6; pair each
    refinement with its start per test sequence."""
    pool = wb.scorer.pool
    named = {key: runs[key]["runs"][0]["sites"] for key in runs
             if key.split(" ")[0] in ("ablation", "optuna", "forward", "backward")}  # fmt: skip
    named["dip6"] = list(pool.named_presets()["dip6"])
    cands = {key: Candidate.from_sites(pool, sites) for key, sites in named.items()}
    unique = list(dict.fromkeys(cands.values()))
    config = TrainConfig(epochs=epochs)
    with runtime.settings(cache_dir=cache_dir, executor=executor):
        retrain = RetrainScorer(wb.train, wb.val, surrogate_params=NET, train_config=config)
    errors = dict(zip(unique, retrain.per_window(unique, wb.test, list(range(n_seeds)))))
    obj, seqs = wb.scorer.objective, wb.test.sequences
    out: dict = {"placements": {}, "comparisons": {}}
    for key, c in cands.items():
        out["placements"][key] = {"sites": list(c.sites), "mean": float(errors[c][obj].mean())}
        print(f"   {key}: {errors[c][obj].mean():.3f}° retrained ({', '.join(c.sites)})")
    pairs = [(f"{n} + swap", n) for n in ("ablation", "optuna", "forward", "backward")]
    pairs += [(key, "dip6") for key in cands if key != "dip6"]
    for a, b in pairs:
        if cands[a] == cands[b]:
            continue  # the same placement: a difference of zero by construction
        d = paired_difference(errors[cands[a]][obj], errors[cands[b]][obj], seqs)
        out["comparisons"][f"{a} - {b}"] = d.to_dict()
        print("   " + d.verdict(a, b, "°"))
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=6, help="search seeds (6 bound a 95%% interval)")
    p.add_argument("--budget", type=int, default=450, help="evaluations every run may spend")
    p.add_argument("--k", type=int, default=6)
    p.add_argument("--retrain-epochs", type=int, default=8)
    p.add_argument("--verify-seeds", type=int, default=2)
    p.add_argument("--cache-dir", default=None, help="disk cache (default: a temporary folder)")
    p.add_argument("--executor", default="local", help=f"where the runs go: {executor_forms()}")
    p.add_argument("--json")
    args = p.parse_args(argv)
    check_executor(args.executor)
    cache = args.cache_dir or tempfile.mkdtemp(prefix="imuopt-quality-")
    seeds = range(args.seeds)
    out: dict = {"args": vars(args)}
    print(f"1. interacting planted problem: six of 24 sites, k=6, every run <= {args.budget} "
          "evaluations")  # fmt: skip
    oracle = interacting_scorer()
    planted = run_table(oracle, 6, seeds, args.budget, "planted", args.executor)
    six = Candidate.from_sites(oracle.pool, INTERACTING_SIGNAL)
    print_table(planted, oracle.objective_of(six), set(INTERACTING_SIGNAL))
    out["planted"] = planted
    wb, _ = workbenches(DATA, cache)
    print(f"\n2. built-in data (quick), masked scorer, k={args.k}, every run <= {args.budget}")
    builtin = run_table(MaskedScorer(wb.surrogate, wb.val), args.k, seeds, args.budget,
                        "built-in", args.executor)  # fmt: skip
    best = min(r["score"] for v in builtin.values() for r in v["runs"])
    print_table(builtin, best, None)
    out["builtin"] = {"best": best, "runs": builtin}
    print("\n3. equal evaluations on the built-in data (masked)")
    out["equal_evaluations"] = equal_evaluations(wb, args.k, seeds)
    print(f"\n4. retrained {args.retrain_epochs} epochs x {args.verify_seeds} seeds, test subjects")
    out["retrained"] = retrained(wb, builtin, args.k, args.retrain_epochs, args.verify_seeds, cache,
                                 args.executor)  # fmt: skip
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1, default=str)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
