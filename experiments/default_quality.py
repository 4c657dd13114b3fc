"""Whether one placement is worse than another on the main job's data: both retrained per
seed on the training subjects and compared on the test subjects, paired.

    python -m experiments.default_quality --a left_hip,right_hip,... --b left_hip,... \
        [--seeds 0,1] [--epochs 12]

This is the quality guard of a change of defaults: ``--a`` is the new default's choice,
``--b`` the old one's.  Each is retrained with the same seeds and network (the default
surrogate) and scored window by window on the test subjects; the paired difference ``a - b``
of ``loc_rot_err`` (degrees) comes with its interval and p-value over test sequences
(:func:`placement.evaluation.stats.paired_difference`).  An interval that holds 0 or lies below it
means the new choice is not shown worse.
"""

from __future__ import annotations

import argparse

from placement import runtime
from placement.core.candidates import Candidate
from placement.evaluation.stats import paired_difference
from placement.run.api import load_data, split_data
from placement.run.config import DataConfig
from placement.scorers.retrain import RetrainScorer
from surrogates.training import TrainConfig


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--a", required=True, help="comma-separated sites (the new choice)")
    parser.add_argument("--b", required=True, help="comma-separated sites (the old choice)")
    parser.add_argument("--seeds", default="0,1")
    parser.add_argument("--epochs", type=int, default=12)
    parser.add_argument("--metric", default="loc_rot_err")
    args = parser.parse_args(argv)
    data = DataConfig()
    train, val, test, _ = split_data(load_data(data, seed=0), data, seed=0)
    with runtime.settings(cache_dir=""):
        scorer = RetrainScorer(train, val, "transformer",
                               train_config=TrainConfig(epochs=args.epochs))  # fmt: skip
    placements = [Candidate.from_sites(scorer.pool, s.split(",")) for s in (args.a, args.b)]
    seeds = [int(s) for s in args.seeds.split(",")]
    a, b = (r[args.metric] for r in scorer.per_window(placements, test, seeds))
    result = paired_difference(a, b, test.sequences)
    print(f"a: {args.a}\nb: {args.b}")
    print(f"{args.metric} on the test subjects, mean over {len(seeds)} seeds: "
          f"a {a.mean():.3f}, b {b.mean():.3f}")  # fmt: skip
    print(result.verdict("a", "b", "°"))


if __name__ == "__main__":
    main()
