"""Placements under ideal and realistic sensors, with paired statistics.

    python -m experiments.sensor_profiles [--quick] [--k 6] [--draws 2] [--train-real watch]

One whole-pool surrogate (the main job's, or the quick benchmark's with ``--quick``) scores
every placement with the masked scorer on ``--draws`` error-model draws of the validation
windows per device profile (:mod:`placement.body.sensor_profiles`).  Per profile:

1. the paper's one-shot feature ablation chooses k sites on that profile's readings;
2. its error beside dip6's on the same windows and draws: the paired difference with its 95 %
   bootstrap interval over sequences and the sign-flip p-value;
3. what ignoring realism costs: the placement chosen on ideal signals, scored on this
   profile's readings, against the one chosen on them (paired again);
4. the error of the top-1..k sites of each profile's ranking (figure: error vs k per profile),
   and the chosen sites on the body (figure: one panel per profile).

``--train-real PROFILE`` also trains a second surrogate on that profile's readings
(``TrainConfig.sensors``) and compares "trained ideal / tested real" with "trained real /
tested real" for all 24 sites, paired.  Scores here come from the masked scorer, not from
retraining each placement; docs/sensors.md says what that does and does not show.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from benchmarks.figures import body_diagram, error_vs_k
from benchmarks.setups import DATA, NET
from benchmarks.stats import fmt_paired
from placement.core import registry
from placement.core.candidates import Candidate
from placement.core.io import atomic_write_text, json_default
from placement.core.sites import PRESETS
from placement.evaluation.stats import mean_interval, paired_difference
from placement.run.api import prepare
from placement.scorers import MaskedScorer

PROFILE_ORDER = ("ideal", "xsens", "watch", "phone_pocket", "earbud")
QUICK = {"data": {"params": DATA}, "surrogate": {"network": NET, "train": {"epochs": 3}}}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true")
    p.add_argument("--k", type=int, default=6)
    p.add_argument("--draws", type=int, default=2)
    p.add_argument("--metric", default="loc_rot_err")
    p.add_argument("--train-real", default=None, metavar="PROFILE")
    p.add_argument("--out", default="results/sensor-profiles")
    p.add_argument("--cache-dir", default=None)
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    kw = dict(QUICK) if args.quick else {}
    compute = {"progress": False, "cache_dir": args.cache_dir}
    wb = prepare(**kw, compute=compute)
    pool = wb.scorer.pool
    seqs = None
    chosen, rankings, per_window, record = {}, {}, {}, {"config": vars(args), "profiles": {}}
    ablation = registry.load("strategy", "ablation")
    dip6 = Candidate.from_sites(pool, PRESETS["dip6"])
    print(f"| profile | chosen (k={args.k}) | {args.metric} | dip6 | chosen - dip6 [95% CI] p |")
    print("|---|---|---|---|---|")
    scorers = {}
    for name in PROFILE_ORDER:
        sensors = None if name == "ideal" else name
        sc = MaskedScorer(wb.surrogate, wb.val, sensors=sensors, draws=args.draws, seed=0)
        scorers[name] = sc
        seqs = sc.windows.sequences
        sel = ablation().select(sc, args.k, seed=0)
        chosen[name] = Candidate.from_sites(pool, sel.sites)
        rankings[name] = list(sel.ranking_)
        a, b = (sc.per_window([c])[0][args.metric] for c in (chosen[name], dip6))
        per_window[name] = a
        diff = paired_difference(a, b, seqs)
        sites = ", ".join(sel.sites)
        print(
            f"| {name} | {sites} | {a.mean():.2f} | {b.mean():.2f} | {fmt_paired(diff)} |",
            flush=True,
        )
        record["profiles"][name] = {
            "sites": list(sel.sites),
            "ranking": rankings[name],
            "chosen": float(a.mean()),
            "dip6": float(b.mean()),
            "chosen_minus_dip6": diff.__dict__,
        }
    print("\nthe placement chosen on ideal signals, scored on each profile's readings:\n")
    print("| profile | ideal's choice | own choice | ideal's - own [95% CI] p |")
    print("|---|---|---|---|")
    for name in PROFILE_ORDER[1:]:
        sc = scorers[name]
        a = sc.per_window([chosen["ideal"]])[0][args.metric]
        diff = paired_difference(a, per_window[name], sc.windows.sequences)
        record["profiles"][name]["ideal_choice"] = float(a.mean())
        record["profiles"][name]["ideal_choice_minus_own"] = diff.__dict__
        print(f"| {name} | {a.mean():.2f} | {per_window[name].mean():.2f} | {fmt_paired(diff)} |")
    curves = {}
    for name in PROFILE_ORDER:
        sc = scorers[name]
        cands = [Candidate.from_sites(pool, rankings[name][:j]) for j in range(1, args.k + 1)]
        rows = sc.per_window(cands)
        pts = []
        for j, row in enumerate(rows, start=1):
            m, lo, hi = mean_interval(row[args.metric], sc.windows.sequences)
            pts.append((j, m, (hi - lo) / 2))
        curves[name] = pts
    error_vs_k(
        curves,
        {},
        out / "error-vs-k.png",
        f"{args.metric} (masked scorer, {args.draws} draws)",
        "top-k of each profile's ablation ranking",
    )
    body_diagram({n: chosen[n].sites for n in PROFILE_ORDER}, out / "placements.png")
    if args.train_real:
        real = args.train_real
        net = dict(kw.get("surrogate", {}))
        net["train"] = {**net.get("train", {}), "sensors": real}
        wb_real = prepare(kw.get("data"), net, compute=compute)
        everything = Candidate.from_sites(pool, pool.names)
        test = scorers[real]
        other = MaskedScorer(wb_real.surrogate, wb.val, sensors=real, draws=args.draws, seed=0)
        a = test.per_window([everything])[0][args.metric]
        b = other.per_window([everything])[0][args.metric]
        diff = paired_difference(a, b, test.windows.sequences)
        print(
            f"\nall 24 sites on {real} readings: trained ideal {a.mean():.2f}, trained {real} "
            f"{b.mean():.2f}; ideal - real {fmt_paired(diff)}"
        )
        record["train_real"] = {
            "profile": real,
            "trained_ideal": float(a.mean()),
            "trained_real": float(b.mean()),
            "ideal_minus_real": diff.__dict__,
        }
    record["seconds"] = time.perf_counter() - start
    atomic_write_text(
        out / "sensor-profiles.json", json.dumps(record, indent=1, default=json_default)
    )
    print(
        f"\n{record['seconds']:.0f} s; wrote sensor-profiles.json, error-vs-k.png and "
        f"placements.png to {out}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
