"""The interacting planted problem through a *trained* surrogate instead of its exact oracle.

    python -m benchmarks.planted_surrogate [--seeds 5]

A small Transformer (d_model 64, 2 layers, 30 epochs) learns :func:`placement.testing.
interacting_dataset` (240 sequences of 24 frames); forward selection, the paper's ablation and
Optuna (the default ``subset`` sampler and TPE, 60 trials, ``--seeds`` seeds) then search its
masked scorer for six of the 24 sites.  Prints, per run, how many of the planted six it found,
its masked error, evaluations and seconds.
"""

from __future__ import annotations

import argparse
import tempfile
import time

from placement.core import registry
from placement.core.candidates import Candidate
from placement.run.api import prepare
from placement.scorers import MaskedScorer
from placement.testing import INTERACTING_SIGNAL, interacting_dataset

NET = {"d_model": 64, "layers": 2, "heads": 4, "ff": 128}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=5)
    args = p.parse_args(argv)
    start = time.perf_counter()
    wb = prepare(
        {"source": interacting_dataset(n=240, t=24), "window": 24, "stride": 24},
        {"network": NET, "train": {"epochs": 30}},
        compute={"cache_dir": tempfile.mkdtemp(prefix="imuopt-planted-"), "progress": False},
    )
    scorer = MaskedScorer(wb.surrogate, wb.val)
    six = scorer.objective_of(Candidate.from_sites(scorer.pool, INTERACTING_SIGNAL))
    habit = scorer.pool.named_presets()["dip6"]
    dip6 = scorer.objective_of(Candidate.from_sites(scorer.pool, habit))
    print(f"trained in {time.perf_counter() - start:.0f} s; masked error of the planted six "
          f"{six:.2f}°, of dip6 {dip6:.2f}°")  # fmt: skip
    print("| strategy | seed | planted found | masked ° | evaluations | seconds |")
    print("|---|---|---|---|---|---|")
    seeds = range(args.seeds)
    runs = [("forward", {}, [0]), ("ablation", {}, [0]),
            ("optuna", {}, seeds), ("optuna", {"sampler": "tpe"}, seeds)]  # fmt: skip
    for name, params, run_seeds in runs:
        for seed in run_seeds:
            t = time.perf_counter()
            sel = registry.load("strategy", name)(**params).select(
                MaskedScorer(wb.surrogate, wb.val), len(INTERACTING_SIGNAL), seed=seed
            )
            label = name + (f" ({params['sampler']})" if params else "")
            found = len(set(sel.sites) & set(INTERACTING_SIGNAL))
            print(f"| {label} | {seed} | {found}/6 | {sel.score[sel.objective]:.2f} | "
                  f"{sel.cost['evaluations']} | {time.perf_counter() - t:.1f} |")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
