"""Near-best placements: which of the placements a search scored are not shown worse than its
choice, and which sites are then core and which interchangeable.

A search returns the placement with the lowest estimated error, but the estimate has noise:
the validation windows are a sample of motion.  Every other placement of ``k`` sites that the
search scored is compared with the chosen one on the same validation windows, paired and
clustered by sequence (:func:`placement.evaluation.stats.paired_difference`, the procedure
verification uses on the test subjects).  A placement whose difference's interval holds 0 is
*near-best*: this estimate cannot tell it from the choice.  The sites in every near-best
placement are *core*; the chosen sites that are not are *interchangeable*, with the sites that
replace them in the other near-best placements as their *alternatives*.

Nothing is trained: the masked scorer keeps the per-window errors of the best placements it
scored, so only a placement it did not keep is scored again (one forward pass each).  Each
comparison is at its own 95 % level, without a correction for the several made: that calls
more placements near-best, never fewer, which errs on the side of saying "tie".
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from placement.core.candidates import Candidate
from placement.core.scoring import Scorer
from placement.core.selection import Selection
from placement.evaluation.stats import PairedComparison, min_sequences, paired_difference

if TYPE_CHECKING:
    from placement.data.windows import Windows
    from placement.sections import ComputeConfig, SurrogateConfig

__all__ = [
    "TOP",
    "describe_sites",
    "near_best",
    "near_best_summary",
    "sensitivity_summary",
    "site_shares",
    "surrogate_sensitivity",
    "tie_line",
]

#: how many of the best other placements of k sites are compared with the chosen one (the
#: masked scorer keeps the per-window errors of as many, so none is scored again)
TOP = 32
#: near-best placements listed one per line in :func:`near_best_summary`, and alternatives
SHOWN, SHOWN_ALTERNATIVES = 5, 6


def near_best(
    selection: Selection, scorer: Scorer, *, top: int = TOP, level: float = 0.95
) -> dict[str, Any]:
    """Compare the ``top`` best other ``k``-site placements a search scored with its choice.

    Parameters
    ----------
    selection : Selection
        A search's result; its ``trace`` holds what it scored.
    scorer : Scorer
        The scorer the search used (its :meth:`~placement.core.scoring.Scorer.window_errors`
        gives the per-window objective).
    top : int
        Runners-up compared, best first by their search score.
    level : float
        Confidence level of each paired interval.

    Returns
    -------
    dict
        ``chosen`` (the search's choice, which every runner-up is compared with),
        ``evaluated`` (other k-site placements the search scored), ``compared`` (one entry per
        runner-up: ``sites``, ``objective``, ``difference`` = runner-up - chosen as a
        :class:`~placement.evaluation.stats.PairedComparison` dict, ``near``), ``placements`` (the
        near-best ones, the chosen first), ``core``, ``interchangeable``, ``alternatives``,
        ``tie``, ``n_sequences``, ``level``, ``rescored`` (placements scored again),
        ``seconds`` and a ``note`` when no comparison could be made.
    """
    start = time.perf_counter()
    chosen = Candidate.from_sites(scorer.pool, selection.sites)
    others = _runners_up(selection, scorer, top)
    out: dict[str, Any] = {
        "chosen": list(chosen.sites),
        "level": level,
        "objective": scorer.objective,
        "evaluated": others["evaluated"],
        "compared": [],
        "placements": [list(chosen.sites)],
        "core": list(chosen.sites),
        "interchangeable": [],
        "alternatives": [],
        "tie": False,
        "n_sequences": None,
        "rescored": 0,
        "note": None,
    }
    rescored = scorer.window_rescores
    if not others["candidates"]:
        out["note"] = (
            f"the search scored no other placement of {selection.k} sites, so none is compared "
            f"with its choice (forward, backward, optuna, random and exhaustive searches score "
            f"many)"
        )
    elif (errors := scorer.window_errors([chosen, *others["candidates"]])) is None:
        out["note"] = f"the {scorer.name} scorer gives no per-window errors to compare on"
    else:
        _compare(out, chosen, others, errors, scorer, level)
    out["rescored"] = scorer.window_rescores - rescored
    out["seconds"] = round(time.perf_counter() - start, 4)
    return out


def _runners_up(selection: Selection, scorer: Scorer, top: int) -> dict[str, Any]:
    """The best ``top`` distinct k-site placements of the trace other than the chosen one."""
    chosen, objective = frozenset(selection.sites), scorer.objective
    best: dict[frozenset[str], tuple[float, list[str]]] = {}
    for entry in selection.trace:
        sites = entry["sites"]
        value = entry.get("score", {}).get(objective)
        members = frozenset(sites)
        if len(members) != selection.k or members == chosen or value is None:
            continue
        if members not in best or value < best[members][0]:
            best[members] = (float(value), list(sites))
    ranked = sorted(best.values(), key=lambda v: (v[0], v[1]))[:top]
    return {
        "evaluated": len(best),
        "candidates": [Candidate.from_sites(scorer.pool, sites) for _, sites in ranked],
        "objectives": [value for value, _ in ranked],
    }


def _compare(out, chosen, others, errors, scorer: Scorer, level: float) -> None:
    sequences = scorer.window_sequences
    base = np.asarray(errors[0], dtype=np.float64)
    near = [chosen]
    for cand, value, err in zip(others["candidates"], others["objectives"], errors[1:]):
        diff = paired_difference(np.asarray(err, dtype=np.float64), base, sequences, level=level)
        is_near = not diff.low > 0  # not shown worse than the choice
        out["compared"].append(
            {"sites": list(cand.sites), "objective": value, "difference": diff.to_dict(),
             "near": is_near}
        )  # fmt: skip
        if is_near:
            near.append(cand)
    out["n_sequences"] = int(len(set(np.asarray(sequences).tolist())))
    out["placements"] = [list(c.sites) for c in near]
    out.update(describe_sites(out["placements"], scorer.pool.names))
    out["tie"] = len(near) > 1
    if out["n_sequences"] < min_sequences(level):
        out["note"] = (
            f"the validation windows come from {out['n_sequences']} sequences, too few for a "
            f"{level:.0%} interval (it needs {min_sequences(level)}): every runner-up counts "
            f"as near-best; give the validation split more subjects"
        )


def describe_sites(placements: Sequence[Sequence[str]], pool: Sequence[str]) -> dict[str, list]:
    """``core`` (in every placement), ``interchangeable`` (the first placement's other
    sites) and ``alternatives`` (the other placements' sites not in the first: the most
    frequent first, then in the order the placements come, best first)."""
    first = list(placements[0])
    core = [s for s in first if all(s in p for p in placements)]
    others = [s for p in placements[1:] for s in p if s not in first]
    counts, first_seen = Counter(others), {}
    for i, s in enumerate(others):
        first_seen.setdefault(s, i)
    alternatives = sorted(counts, key=lambda s: (-counts[s], first_seen[s]))
    return {
        "core": core,
        "interchangeable": [s for s in first if s not in core],
        "alternatives": alternatives,
    }


def tie_line(result: Mapping[str, Any], k: int) -> str | None:
    """One line saying the answer is a tie and what would decide it, or ``None``."""
    if not result.get("tie"):
        return None
    n = len(result["placements"]) - 1
    return (
        f"tie: {n} other placement{'s' if n > 1 else ''} of {k} sites {'are' if n > 1 else 'is'}"
        f" not shown worse than the chosen one; to decide, retrain and compare on the test "
        f"subjects (--verify {min(n + 1, 8)}), add motion, or train a larger surrogate "
        f'(--set surrogate.size="paper")'
    )


def near_best_summary(result: Mapping[str, Any], k: int, unit: str = "") -> str:
    """The near-best analysis as a few lines for a terminal."""
    lines = []
    compared = result["compared"]
    if not compared:
        return f"near-best: {result['note']}" if result.get("note") else "near-best: none"
    near = [c for c in compared if c["near"]]
    which = (
        f"the {len(compared)} other placements of {k} sites the search scored"
        if len(compared) == result["evaluated"]
        else f"the {len(compared)} best of the {result['evaluated']} other placements of {k} "
        f"sites the search scored"
    )
    lines.append(
        f"near-best: {len(near)} of {which} {'is' if len(near) == 1 else 'are'} not shown worse "
        f"than the chosen one (runner-up - chosen, paired {result['level']:.0%} intervals over "
        f"{result['n_sequences']} validation sequences)"
    )
    worse = [c for c in compared if not c["near"]][:1]
    shown = near[:SHOWN]
    for c in shown + worse:
        d = PairedComparison.from_dict(c["difference"])
        ci = f"[{d.low:+.3f}, {d.high:+.3f}]" if d.bounded else "[unbounded]"
        mark = "near " if c["near"] else "worse"
        lines.append(
            f"  {mark} {d.mean:+.3f}{unit} {ci} p={d.p_value:.2g}  {', '.join(c['sites'])}"
        )
        if shown and c is shown[-1] and len(near) > SHOWN:
            lines.append(f"  ... and {len(near) - SHOWN} more near-best (the JSON lists them)")
    core = ", ".join(result["core"]) or "none"
    lines.append(f"core sites (in every near-best placement): {core}")
    if result["interchangeable"]:
        alts, shown = result["alternatives"], SHOWN_ALTERNATIVES
        more = f" or {len(alts) - shown} more" if len(alts) > shown else ""
        lines.append(
            f"interchangeable: {', '.join(result['interchangeable'])} "
            f"(or instead {' or '.join(alts[:shown])}{more})"
        )
    else:
        lines.append("interchangeable: none (every chosen site is in every near-best placement)")
    tie = tie_line(result, k)
    if tie:
        lines.append(tie)
    if result.get("note"):
        lines.append(f"note: {result['note']}")
    return "\n".join(lines)


def site_shares(placements: Sequence[Sequence[str]], pool: Sequence[str]) -> dict[str, float]:
    """Each pool site's share (0..1) of ``placements`` that hold it."""
    n = max(len(placements), 1)
    return {s: sum(s in p for p in placements) / n for s in pool}


def _sensitivity_job(
    train, val, surrogate, compute, seeds, windows, strategy, k, objective: str,
    search: Mapping[str, Any],
) -> dict[str, Any]:  # fmt: skip
    """One more surrogate (trained with ``seeds``), the same search on it, and its near-best
    placements (a module-level function: executors pickle it)."""
    from dataclasses import replace

    from placement import runtime
    from placement.scorers import MaskedScorer
    from placement.scorers.build import whole_pool_surrogate

    # the run's device and cache, resolved in this job's process, with this surrogate's seeds
    with runtime.using(replace(compute.resolve(), seeds=seeds)):
        model, info = whole_pool_surrogate(surrogate, train, val)
        scorer = MaskedScorer.in_runtime(model, windows, objective=objective)
        sel = strategy.select(scorer, k, progress=False, **search)
        found = near_best(sel, scorer)
    return {
        "seed": seeds.training,
        "sites": list(sel.sites),
        "objective": sel.score[scorer.objective],
        "placements": found["placements"],
        "core": found["core"],
        "cached": bool(info.get("cached", False)),
    }


def surrogate_sensitivity(
    selection: Selection,
    train: Windows,
    val: Windows,
    windows: Windows,
    strategy_factory: Any,
    n: int,
    *,
    search: Mapping[str, Any],
    surrogate: SurrogateConfig,
    compute: ComputeConfig,
) -> dict[str, Any]:
    """Repeat a search on ``n - 1`` more surrogates and say which sites survive a new model.

    Parameters
    ----------
    selection : Selection
        The run's own result, with :attr:`~placement.core.selection.Selection.near_best`.
    train, val : Windows
        The windows the run's surrogate was trained on; the others are trained on them too,
        with the seed streams after the run's (:meth:`Seeds.surrogate
        <placement.runtime.Seeds.surrogate>` of the seeds in force), each one job on
        ``compute``'s executor (:mod:`placement.executors`).
    windows : Windows
        The validation windows the run scored on (the same for every surrogate).
    strategy_factory : callable
        Returns a fresh strategy, the run's.
    n : int
        Surrogates in all, the run's included (at least 2).
    search : mapping
        ``pool``, ``constraints``, ``budget`` and ``seed`` of the run's search (the search
        seed stays the run's: only the surrogate changes).
    surrogate : SurrogateConfig
        How the run's surrogate was built and trained.
    compute : ComputeConfig
        The run's compute section, resolved in each job's process (bars off).

    Returns
    -------
    dict
        ``surrogates`` (one entry per surrogate: ``seed``, ``sites``, ``objective``, near-best
        ``placements``, ``core``), ``chosen`` (each site's share of the N chosen placements),
        ``near_best`` (its share of all their near-best placements together), ``core`` (sites
        core under every surrogate) and ``modal_share`` (the share of surrogates that chose the
        most frequent placement).
    """
    from dataclasses import replace

    from placement import runtime
    from placement.executors import run_jobs

    seeds = runtime.current().seeds
    first = {
        "seed": seeds.training,
        "sites": list(selection.sites),
        "objective": selection.score[selection.objective],
        "placements": selection.near_best["placements"],
        "core": selection.near_best["core"],
        "cached": None,
    }
    quiet = replace(compute, progress=False)
    jobs = [
        (train, val, surrogate, quiet, seeds.surrogate(i), windows, strategy_factory(),
         selection.k, selection.objective, dict(search))
        for i in range(1, n)
    ]  # fmt: skip
    runs = [first, *run_jobs(_sensitivity_job, jobs, executor=compute.executor)]
    return _across_surrogates(runs, selection.pool)


def _across_surrogates(runs: list[dict[str, Any]], pool) -> dict[str, Any]:
    """What the searches on each surrogate agree on: each site's share of the chosen and the
    near-best placements, the sites core under every surrogate, the modal placement."""
    pooled = [p for r in runs for p in r["placements"]]
    modal, count = Counter(frozenset(r["sites"]) for r in runs).most_common(1)[0]
    return {
        "n": len(runs),
        "surrogates": runs,
        "chosen": site_shares([r["sites"] for r in runs], pool),
        "near_best": site_shares(pooled, pool),
        "core": [s for s in pool if all(s in r["core"] for r in runs)],
        "modal": [s for s in pool if s in modal],
        "modal_share": count / len(runs),
    }


def sensitivity_summary(result: Mapping[str, Any]) -> str:
    """The sensitivity to the surrogate as a few lines for a terminal."""
    n = result["n"]
    lines = [
        f"over {n} surrogates (seeds {result['surrogates'][0]['seed']}.."
        f"{result['surrogates'][-1]['seed']}): the most frequent placement was chosen by "
        f"{result['modal_share']:.0%} of them",
        f"core under every surrogate: {', '.join(result['core']) or 'none'}",
        f"  {'site':<16} {'chosen':>7} {'near-best':>10}",
    ]
    order = sorted(result["chosen"], key=lambda s: (-result["chosen"][s], -result["near_best"][s]))
    for site in order:
        if result["near_best"][site] > 0 or result["chosen"][site] > 0:
            lines.append(
                f"  {site:<16} {result['chosen'][site]:>7.0%} {result['near_best'][site]:>10.0%}"
            )
    return "\n".join(lines)
