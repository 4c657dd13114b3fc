"""Verified placements: successive halving from cheap to expensive scorers, ending in
retraining with several seeds and paired statistics against reference placements.

A search's cheap scorer ranks placements only loosely like retraining does, so its answer is a
shortlist, not a verdict.  :func:`verify` takes the N best distinct placements the search
evaluated and promotes them through rungs of rising fidelity, keeping the best ``1/eta`` at
each (at least two, so there is always a runner-up):

1. ``finetune``: a copy of the any-subset supernet trained a few epochs on each candidate's
   sites (:class:`~placement.scorers.finetune.FinetuneScorer`);
2. ``retrain``: a fresh surrogate per candidate, trained on only its sites
   (:class:`~placement.scorers.retrain.RetrainScorer`), scored on the validation subjects;
3. the winner, the runner-up and the references are retrained with every seed and scored
   window by window on the held-out *test* subjects; each reference is compared with the
   winner by :func:`placement.evaluation.stats.paired_difference`.

Rungs compare different scorers, not epochs of one training, so the synchronous halving is
written out here (a dozen lines) rather than driven through Optuna's per-epoch pruners, which
assume one trial whose intermediate values rise in fidelity step by step.  Every rung's work
is cached on disk by its scorer, so an interrupted verification resumes where it stopped.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

from tqdm.auto import tqdm

from placement import runtime
from placement.conventions import CONVENTIONS
from placement.core.candidates import Candidate
from placement.core.constraints import Constraints
from placement.core.errors import InputError
from placement.core.metric_names import SUMMARY_METRICS, unit_symbol
from placement.core.scoring import Scorer
from placement.core.selection import Selection
from placement.core.sites import site_list
from placement.data.windows import Windows
from placement.evaluation.stats import PairedComparison, mean_interval, paired_difference
from placement.sections import DataConfig, ScorerConfig, SurrogateConfig, VerifyConfig

__all__ = ["Rung", "VerifyConfig", "candidates_from_selection", "successive_halving", "verify"]


@dataclass
class Rung:
    """One fidelity level: a name and the scorer that ranks candidates there."""

    name: str
    scorer: Scorer


def successive_halving(
    candidates: Sequence[Candidate],
    rungs: Sequence[Rung],
    *,
    eta: float = 2.0,
    min_keep: int = 2,
) -> tuple[list[Candidate], list[dict[str, Any]]]:
    """Score the survivors at each rung and keep the best ``ceil(n / eta)`` (>= ``min_keep``).

    Returns
    -------
    survivors : list of Candidate
        Ranked by the last rung, best first.
    history : list of dict
        Per rung: its name, every candidate scored there (ranked) and how many went on.
    """
    if eta <= 1:
        raise InputError(f"eta must be > 1 (the fraction kept is 1/eta); got {eta}")
    alive = list(dict.fromkeys(candidates))  # distinct, order kept
    history = []
    for i, rung in enumerate(tqdm(rungs, desc="verify", disable=not runtime.bars(), leave=False)):
        scores = rung.scorer.score(alive)
        obj = rung.scorer.objective
        order = sorted(range(len(alive)), key=lambda j: scores[j][obj])
        ranked = [alive[j] for j in order]
        last = i == len(rungs) - 1
        keep = len(ranked) if last else max(min_keep, math.ceil(len(ranked) / eta))
        history.append(
            {
                "rung": rung.name,
                "scorer": rung.scorer.describe(),
                "ranked": [{"sites": list(alive[j].sites), "score": scores[j]} for j in order],
                "kept": min(keep, len(ranked)),
            }
        )
        alive = ranked[:keep]
    return alive, history


def candidates_from_selection(
    selection: Selection, scorer: Scorer, n: int, constraints: Constraints | None = None
) -> list[Candidate]:
    """The ``n`` best distinct k-site placements a search evaluated (by its own score).

    A search that evaluated fewer (ablation scores one placement) is topped up with single
    swaps of its choice, the weakest member out and the next site of its ranking (or pool
    order) in, keeping the constraints; those are scored with ``scorer`` (the search's).
    """
    pool, k, obj = scorer.pool, selection.k, selection.objective
    constraints = constraints or Constraints()
    best: dict[frozenset[str], float] = {}
    for t in selection.trace:
        sites = frozenset(t["sites"])
        if len(sites) == k and obj in t["score"]:
            best[sites] = t["score"][obj]
    chosen = Candidate.from_sites(pool, selection.sites)
    best.setdefault(chosen.members, selection.score[obj])
    if len(best) < n:
        order = list(selection.ranking or selection.pool)
        members = [s for s in order if s in chosen.members][::-1]  # weakest first
        outsiders = [s for s in order if s not in chosen.members and s in selection.pool]
        extra = []
        for out in members:
            for inn in outsiders:
                alt = Candidate(pool, (chosen.members - {out}) | {inn})
                if alt.members not in best and constraints.satisfied(alt):
                    extra.append(alt)
        for cand, s in zip(extra[: n - len(best)], scorer.score(extra[: n - len(best)])):
            best[cand.members] = s[obj]
    ranked = sorted(best, key=lambda m: (best[m], sorted(m)))
    return [Candidate(pool, m) for m in ranked[:n]]


def verify(
    selection: Selection,
    cheap: Scorer,
    test: Windows,
    config: VerifyConfig | None = None,
    *,
    train: Windows,
    val: Windows,
    data: DataConfig,
    surrogate: SurrogateConfig,
    scorer: ScorerConfig,
    constraints: Constraints | None = None,
    progress: bool | None = None,
) -> dict[str, Any]:
    """Promote a search's best placements through rising fidelities and compare the winner
    with references on held-out test windows.

    The fine-tune and retrain scorers are built from the run's sections in the runtime in
    force (:mod:`placement.runtime`: device, cache, executor; the retraining seeds are
    :attr:`Seeds.verification <placement.runtime.Seeds.verification>` unless
    ``config.seeds`` names them).

    Parameters
    ----------
    selection : Selection
        What the search returned (its trace supplies the candidates).
    cheap : Scorer
        The search's scorer (to score top-up candidates).
    test : Windows
        Held-out test windows over the same pool.
    config : VerifyConfig, optional
    train, val : Windows
        The main path's training and validation windows (the fine-tune and retrain scorers
        train on them).
    data, surrogate, scorer : DataConfig, SurrogateConfig, ScorerConfig
        The run's sections: the sensors scored on, how surrogates are built and trained, the
        objective.
    constraints : Constraints, optional
        The search's constraints (top-up candidates keep them).
    progress : bool, optional
        Progress bars (default: the setting in force, :mod:`placement.runtime`).

    Returns
    -------
    dict
        ``winner``, ``runner_up``, ``rungs`` (successive-halving history), ``placements``
        (retrained test metrics with intervals per placement), ``comparisons`` (winner minus
        each other placement, per metric: mean, interval, p-value), ``config``,
        ``search_choice``, ``cost``.
    """
    config = config or VerifyConfig()
    streams = runtime.current().seeds
    seeds = list(config.seeds) if config.seeds is not None else list(streams.verification)
    pool = cheap.pool
    cands = candidates_from_selection(selection, cheap, config.n, constraints)
    rungs = _rungs(train, val, dict(data=data, surrogate=surrogate, scorer=scorer), config, test)
    retrain = rungs[-1].scorer
    with runtime.settings(progress=progress):
        survivors, history = successive_halving(cands, rungs, eta=config.eta, min_keep=2)
        winner, runner_up = survivors[0], survivors[1] if len(survivors) > 1 else None
        final, skipped = _final_placements(pool, winner, runner_up, config.references)
        unique = list(dict.fromkeys(final.values()))
        errors = dict(zip(unique, retrain.per_window(unique, test, seeds)))
    placements, comparisons = _compare(final, errors, test.sequences)
    return {
        "winner": list(winner.sites),
        "runner_up": list(runner_up.sites) if runner_up is not None else None,
        "search_choice": list(selection.sites),
        "objective": selection.objective,
        "rungs": history,
        "placements": placements,
        "comparisons": comparisons,
        "test": _test_record(test),
        "config": _recorded(config, seeds, skipped),
        "cost": {
            "candidates": len(cands),
            "trainings": sum(r.scorer.cost.trainings for r in rungs),
        },
    }


def _test_record(test: Windows) -> dict[str, Any]:
    """How much held-out data the comparison stands on: windows, subjects, sequences."""
    return {
        "windows": len(test),
        "subjects": sorted(set(test.subjects.tolist())),
        "sequences": len(set(test.sequences.tolist())),
    }


def _recorded(config: VerifyConfig, seeds: list[int], skipped: list[str]) -> dict[str, Any]:
    """The verification's settings as its result records them (seeds resolved, the
    references the pool could not hold named)."""
    return {
        "n": config.n,
        "eta": config.eta,
        "finetune_epochs": config.finetune_epochs,
        "supernet_epochs": config.supernet_epochs,
        "retrain_epochs": config.retrain_epochs,
        "seeds": seeds,
        "references": list(config.references),
        "references_skipped": skipped,
    }


def _rungs(
    train: Windows, val: Windows, sections: dict[str, Any], config: VerifyConfig, test: Windows
) -> list[Rung]:
    """The fidelities a verification climbs: fine-tuning (unless 0 epochs), then retraining
    (the last rung; its models' test errors wait for the final round)."""
    from placement.scorers.finetune import FinetuneScorer
    from placement.scorers.retrain import RetrainScorer

    rungs = []
    if config.finetune_epochs:
        supernet = sections
        if config.supernet_epochs is not None:
            s = sections["surrogate"]
            train_opts = {**s.train, "epochs": config.supernet_epochs}
            supernet = {**sections, "surrogate": replace(s, train=train_opts)}
        fine = FinetuneScorer.from_sections(train, val, **supernet, epochs=config.finetune_epochs)
        rungs.append(Rung("finetune", fine))
    retrain = RetrainScorer.from_sections(
        train, val, **sections, epochs=config.retrain_epochs, n_jobs=config.n_jobs, holdout=test
    )
    rungs.append(Rung("retrain", retrain))
    return rungs


def _final_placements(
    pool, winner, runner_up, references
) -> tuple[dict[str, Candidate], list[str]]:
    """The placements the final round retrains (winner, runner-up and the named references),
    and the references left out because the pool lacks their sites."""
    named = {**pool.named_presets(), f"all{len(pool)}": pool.names}
    final = {"winner": winner}
    if runner_up is not None:
        final["runner_up"] = runner_up
    skipped = []
    for ref in references:
        ref = f"all{len(pool)}" if ref == "all" else ref
        if ref in named:
            final[ref] = Candidate.from_sites(pool, named[ref])
        else:
            skipped.append(ref)
    return final, skipped


def _compare(final: dict[str, Candidate], errors, seqs):
    """Each placement's test metrics with intervals, and the winner minus each other one."""
    placements = {
        label: {
            "sites": list(cand.sites),
            "metrics": {
                m: dict(zip(("mean", "low", "high"), mean_interval(errors[cand][m], seqs)))
                for m in SUMMARY_METRICS
            },
        }
        for label, cand in final.items()
    }
    winner = final["winner"]
    comparisons = {
        label: {
            m: paired_difference(errors[winner][m], errors[cand][m], seqs).to_dict()
            for m in SUMMARY_METRICS
        }
        for label, cand in final.items()
        if label != "winner"
    }
    return placements, comparisons


def verification_table(
    verification: dict[str, Any], metric: str | None = None, pool: Sequence[str] | None = None
) -> str:
    """The verification as text: each placement's retrained test error with its interval
    (a placement of the whole ``pool`` named as such), then one line per comparison with the
    winner."""
    metric = metric or verification["objective"]
    unit = unit_symbol(metric)
    cfg, test = verification["config"], verification["test"]
    lines = [
        f"verification: {len(cfg['seeds'])} retraining seeds x {cfg['retrain_epochs']} epochs, "
        f"tested on {len(test['subjects'])} held-out subject(s) ({test['sequences']} sequences, "
        f"{test['windows']} windows); {metric} {unit}, mean [95 % CI]",
    ]
    for label, p in verification["placements"].items():
        m = p["metrics"][metric]
        lines.append(
            f"  {label:<12} {m['mean']:8.2f} [{m['low']:.2f}, {m['high']:.2f}]  "
            f"{site_list(p['sites'], pool)}"
        )
    for label, comp in verification["comparisons"].items():
        c = PairedComparison.from_dict(comp[metric])
        lines.append("  " + c.verdict("winner", label, unit))
        if label == "runner_up" and c.low > 0:
            # the test subjects judge the choice, they do not make it
            lines.append(
                "    the runner-up did better on the test subjects; the winner stays the one "
                "the validation subjects chose (the test set is not used to pick)"
            )
    skipped = cfg.get("references_skipped") or []
    if skipped:
        lines.append(f"  not compared: {', '.join(skipped)} (the pool lacks its sites)")
    # paired statistics need a unit per window: the means weigh every window the same
    lines.append("  " + CONVENTIONS["per_window"].describe())
    return "\n".join(lines)
