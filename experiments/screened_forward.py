"""Forward selection screened on a share of the validation windows (``screen="auto"``: a
quarter, the last step's 18 best scored on every window), against the exact search, on the
main job's data and surrogate.

    python -m experiments.screened_forward [--cache-dir DIR]

One process, one scorer per variant (nothing shared between them): each variant's seconds,
full evaluations, chosen six, objective gap to the exact search's six (full windows), and how
many runners-up the near-best analysis can compare (the placements scored on every window).
"""

from __future__ import annotations

import argparse
import time

from placement.core.candidates import Candidate
from placement.evaluation.near_best import near_best
from placement.run.api import prepare
from placement.scorers import MaskedScorer
from strategies.greedy import ForwardStrategy


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cache-dir", default=None)
    args = p.parse_args(argv)
    wb = prepare(compute={"progress": False, "cache_dir": args.cache_dir})
    n_val = len(wb.scorer.windows)
    objective = wb.scorer.objective
    rows = []
    variants = {
        "exact": {"screen": None},
        "auto": {"screen": "auto"},
        "eighth, keep 2": {"screen": n_val // 8, "screen_keep": 2},
    }
    for label, params in variants.items():
        scorer = MaskedScorer(wb.scorer.model, wb.scorer.windows)
        start = time.perf_counter()
        sel = ForwardStrategy(**params).select(scorer, 6, seed=0)
        seconds = time.perf_counter() - start
        found = near_best(sel, scorer)
        rows.append((label, seconds, scorer.cost.evaluations, sel, found))
    exact = rows[0][3]
    print(f"main job's data: {n_val} validation windows; objective {objective}")
    for label, seconds, evals, sel, found in rows:
        full = wb.scorer.score_one(Candidate.from_sites(wb.scorer.pool, sel.sites))[objective]
        gap = full - exact.score[objective]
        print(
            f"{label:>16}: {seconds:6.1f} s, {evals:4d} evaluations, gap {gap:+.4f} deg, "
            f"{len(found['compared'])} runners-up, same six: "
            f"{sorted(sel.sites) == sorted(exact.sites)}  {', '.join(sel.sites)}"
        )
        print(f"{'':>18}core: {', '.join(found['core'])}; interchangeable: "
              f"{', '.join(found['interchangeable'])}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
