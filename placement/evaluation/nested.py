"""Nested placements: an upgrade path of 1..k sensors where each step adds one sensor.

A product line sells one sensor, then two, then three; a buyer of the two-sensor kit should
not have to move the first one.  :func:`nested_path` builds that path by greedy forward
selection (each step adds the site that lowers the objective most, under the constraints) and,
at every step, runs the requested strategy for that many sensors without the nesting
restriction, so the price of nesting is measured step by step: the paired difference of the
nested placement against the best unconstrained one on the same windows, with its interval
and p-value where the scorer gives per-window errors.
"""

from __future__ import annotations

from typing import Any

from placement import runtime
from placement.core.candidates import Candidate
from placement.core.constraints import Constraints
from placement.core.errors import InputError
from placement.core.scoring import Scorer
from placement.evaluation.stats import paired_difference


def nested_path(
    scorer: Scorer,
    k: int,
    strategy,
    *,
    pool=None,
    constraints: Constraints | None = None,
    seed: int = 0,
    progress: bool | None = None,
) -> list[dict[str, Any]]:
    """The upgrade path 1..k and, at each size, its loss against the best placement.

    Parameters
    ----------
    scorer : Scorer
    k : int
    strategy : Strategy
        What finds the best placement of each size (any registered strategy).
    pool, constraints, seed, progress
        As :meth:`strategies.base.Strategy.select` (``progress``: the setting in force by
        default, :mod:`placement.runtime`).

    The searches of each size run on the executor in force (:mod:`placement.runtime`; a
    run's ``compute.executor``), one job per size, when the scorer holds one trained model
    (:func:`runs_remotely`); a scorer that trains per candidate searches here and sends its
    trainings to its own executor.

    Returns
    -------
    list of dict, one per size j (from the number of required sites, at least 1, up to k)
        ``k``, ``sites`` (the nested placement), ``added`` (its new site), ``score``;
        ``best_sites`` and ``best_score`` (the strategy's placement of j sensors, or ``None``
        where the constraints allow none of that size), and ``loss``: ``objective(nested) -
        objective(best)`` with ``low``, ``high``, ``p_value`` when the scorer has per-window
        errors (a negative loss: nesting found a better placement than the strategy did);
        ``search_evaluations``: the evaluations that size's search made.
    """
    from tqdm.auto import tqdm

    from placement.executors import run_jobs
    from strategies.greedy import ForwardStrategy

    remote = runs_remotely(scorer)
    with runtime.settings(progress=progress):
        forward = ForwardStrategy().select(scorer, k, pool=pool, constraints=constraints,
                                           seed=seed)  # fmt: skip
        order = forward.extra["added_order"]
        n_required = len(constraints.required) if constraints is not None else 0
        sizes = range(max(1, n_required), k + 1)
        # each size's search shows its own bar here; sent away, one bar counts the sizes
        jobs = [(strategy, scorer, j, pool, constraints, seed) for j in sizes]
        found = run_jobs(_best_of_size, jobs, executor=None if remote else "local")
        bar = tqdm(found, total=len(jobs), desc="nested", disable=not (runtime.bars() and remote))
        return [_step(scorer, order[:j], *best) for j, best in zip(sizes, bar)]


def runs_remotely(scorer: Scorer) -> bool:
    """Whether :func:`nested_path` sends its searches to the executor in force: a non-local
    one, and a scorer of one trained model (whose placements score quickly here again)."""
    from placement.core.scoring import ModelScorer
    from placement.executors import is_local

    return not is_local(runtime.current().executor) and isinstance(scorer, ModelScorer)


def _best_of_size(strategy, scorer: Scorer, j: int, pool, constraints,
                  seed: int) -> tuple[list[str] | None, str | None, int]:  # fmt: skip
    """The strategy's placement of ``j`` sensors, or why there is none, and the evaluations
    its search made (a module-level function: executors pickle it)."""
    try:
        best = strategy.select(scorer, j, pool=pool, constraints=constraints, seed=seed)
    except InputError as exc:  # e.g. a group minimum no placement of j sensors meets
        return None, str(exc), 0
    return list(best.sites), None, int(best.cost.get("evaluations", 0))


def _step(scorer: Scorer, sites: list[str], best_sites, error, evaluations) -> dict[str, Any]:
    """One size of the path: the nested placement ``sites`` against the search's best."""
    objective = scorer.objective
    nested = Candidate.from_sites(scorer.pool, sites)
    step: dict[str, Any] = {
        "k": len(sites), "sites": list(nested.sites), "added": sites[-1],
        "score": scorer.score_one(nested), "best_sites": None, "best_score": None,
        "loss": None, "search_evaluations": evaluations,
    }  # fmt: skip
    if best_sites is None:
        step["best_error"] = error
        return step
    best_c = Candidate.from_sites(scorer.pool, best_sites)
    step["best_sites"] = list(best_c.sites)
    step["best_score"] = scorer.score_one(best_c)
    step["loss"] = {"mean": step["score"][objective] - step["best_score"][objective]}
    per_window = getattr(scorer, "per_window", None)
    if callable(per_window) and nested.members != best_c.members:
        a, b = (row[objective] for row in per_window([nested, best_c]))
        diff = paired_difference(a, b, scorer.windows.sequences)
        d = diff.to_dict()  # an unbounded end (too few sequences) is None
        step["loss"].update(low=d["low"], high=d["high"], p_value=diff.p_value)
    return step


def format_path(steps: list[dict[str, Any]], objective: str) -> str:
    """A table of the path: size, added site, nested error, best error, loss with interval."""
    lines = [f"{'k':>2}  {'added':<16} {'nested':>8} {'best':>8}  loss [95% CI]"]
    for s in steps:
        best = s["best_score"][objective] if s["best_score"] else float("nan")
        loss = s["loss"]
        if loss is None:
            text = "no placement of this size meets the constraints"
        elif "low" in loss:
            ci = f"[{loss['low']:+.3f}, {loss['high']:+.3f}]"
            text = f"{loss['mean']:+.3f} {ci} p={loss['p_value']:.3g}"
        else:
            text = (
                f"{loss['mean']:+.3f} (the same placement)"
                if loss["mean"] == 0
                else f"{loss['mean']:+.3f}"
            )
        lines.append(
            f"{s['k']:>2}  {s['added']:<16} {s['score'][objective]:>8.3f} {best:>8.3f}  {text}"
        )
    return "\n".join(lines)
