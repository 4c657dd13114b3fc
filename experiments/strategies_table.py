"""Compare every registered strategy at one k on the built-in data with the masked scorer.

    python -m experiments.strategies_table --k 6 [--surrogate transformer] [--seed 0]

Prints a Markdown table: strategy, chosen sites, masked score (loc_rot_err, ang_err), scorer
evaluations and seconds, with ``dip6`` as the reference.  All strategies share one trained
surrogate and are timed in the same process.
"""

from __future__ import annotations

import argparse
import json
import time

from placement.core import registry
from placement.run.api import prepare
from placement.scorers import MaskedScorer

DEFAULT_PARAMS = {"fixed": {"sites": "dip6"}, "optuna": {"n_trials": 100}}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--k", type=int, default=6)
    p.add_argument("--surrogate", default="transformer")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--strategies", nargs="+", default=None)
    p.add_argument("--json", help="also write the rows here")
    args = p.parse_args(argv)
    wb = prepare("synthetic", args.surrogate, seed=args.seed, compute={"progress": False})
    print(
        f"k={args.k}, surrogate={args.surrogate}, seed={args.seed}, val windows={len(wb.val)}",
        flush=True,
    )
    print("| strategy | sites | loc_rot_err ° | ang_err ° | evaluations | forward passes | s |")
    print("|---|---|---|---|---|---|---|", flush=True)
    rows = []
    for name in args.strategies or registry.names("strategy"):
        params = DEFAULT_PARAMS.get(name, {})
        scorer = MaskedScorer(wb.surrogate, wb.val)  # fresh cache: each pays its own way
        start = time.perf_counter()
        label = "fixed (dip6)" if name == "fixed" else name
        try:
            sel = registry.load("strategy", name)(**params).select(scorer, args.k, seed=args.seed)
        except ValueError as exc:
            rows.append({"strategy": label, "error": str(exc)})
            print(f"| {label} | refused: {exc} | | | | | |", flush=True)
            continue
        r = {
            "strategy": label,
            "sites": ", ".join(sel.sites),
            "loc_rot_err": sel.score["loc_rot_err"],
            "ang_err": sel.score["ang_err"],
            "evaluations": sel.cost["evaluations"],
            "forward_passes": sel.cost.get("forward_passes", 0),
            "seconds": time.perf_counter() - start,
        }
        rows.append(r)
        print(
            f"| {r['strategy']} | {r['sites']} | {r['loc_rot_err']:.2f} | {r['ang_err']:.2f} "
            f"| {r['evaluations']} | {r['forward_passes']} | {r['seconds']:.1f} |",
            flush=True,
        )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
