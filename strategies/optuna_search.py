"""Optuna search over k-subsets, single- or multi-objective, with persistent studies.

Encoding (docs/reference.md §7): one float in [0, 1] per allowed site; the candidate is the k sites
with the largest floats that, together, satisfy the constraints.  Every trial therefore yields
a valid placement and the search space never changes between trials (Optuna refuses dynamic
categorical choices).  Samplers propose many weight vectors with the same top k; a proposal
whose placement was already evaluated is repaired to its best unseen single-swap neighbour
(weakest member out, strongest outsider in), and pruned when it has none, so every scored
trial is a new placement.

The default sampler is :class:`~strategies.helpers.subset_sampler.SubsetSampler` (Thompson sampling
on a linear model of the sites, proposing swaps of the best placement): TPE, which models each
weight on its own, found 3 to 5 of six jointly acting sites in 60 trials, where it finds all
six in 10 of 10 seeds (docs/strategies.md).
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from math import comb
from pathlib import Path

import optuna

from placement.core.candidates import Candidate
from placement.core.errors import InputError
from placement.core.io import content_hash

from .base import SearchContext, SearchResult, Strategy, check_positive_int
from .helpers.subset_sampler import SubsetSampler

SAMPLERS = ("subset", "tpe", "random", "qmc", "gp", "nsgaii")


#: seconds between a running trial's heartbeats in an RDB storage; a trial silent for
#: GRACE_BEATS of them belongs to a dead worker and is failed, then retried
HEARTBEAT_S, GRACE_BEATS = 10.0, 3


def make_storage(storage: str | None, heartbeat: float = HEARTBEAT_S):
    """``None``: in memory; ``journal:PATH`` or a ``.log``/``.journal`` path: a journal file
    (safe for several processes on one filesystem); anything else: an RDB URL
    (``postgresql://user@host/db``, ``sqlite:///f.db``) with heartbeats, so that a trial whose
    worker died is failed after ``GRACE_BEATS`` missed beats and run again
    (:class:`optuna.storages.RetryHeartbeatStaleTrialCallback`, up to 3 retries)."""
    if storage is None:
        return None
    if storage.startswith("journal:") or storage.endswith((".log", ".journal")):
        from optuna.storages import JournalStorage
        from optuna.storages.journal import JournalFileBackend

        path = storage.removeprefix("journal:")
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        return JournalStorage(JournalFileBackend(path))
    from optuna.storages import RDBStorage

    beats = {"heartbeat_interval": max(1, round(heartbeat)),
             "grace_period": max(2, round(GRACE_BEATS * heartbeat))}  # fmt: skip
    try:
        with warnings.catch_warnings():  # heartbeats are marked experimental by Optuna
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            try:  # Optuna >= 4.9 names the retry after stale heartbeats
                from optuna.storages import RetryHeartbeatStaleTrialCallback

                retry = {"heartbeat_stale_trial_callback": RetryHeartbeatStaleTrialCallback(3)}
            except ImportError:
                from optuna.storages import RetryFailedTrialCallback

                retry = {"failed_trial_callback": RetryFailedTrialCallback(3)}
            return RDBStorage(storage, **beats, **retry)
    except ImportError as exc:  # the URL's database driver
        raise InputError(f"storage {storage.split(':')[0]}: {exc} (PostgreSQL: pip install "
                         f"'imuoptimize[cluster]')") from None  # fmt: skip
    except Exception as exc:  # SQLAlchemy's many kinds: a bad URL, no server there
        raise InputError(f"cannot open the Optuna storage {storage!r}: "
                         f"{type(exc).__name__}: {str(exc).splitlines()[0]}") from None  # fmt: skip


def _claimed_elsewhere(trial, members: frozenset) -> bool:
    """Whether another trial of the study, running or complete, holds this placement.

    Workers sharing a study refresh what was evaluated when a trial starts, so two of them
    can propose one placement at once.  Each trial records its placement before it looks,
    so of two such trials at least the later looker sees the other and stands down (both,
    when they look together): a placement is never evaluated twice."""
    states = (optuna.trial.TrialState.RUNNING, optuna.trial.TrialState.COMPLETE)
    return any(
        t.number != trial.number and frozenset(t.user_attrs.get("sites", ())) == members
        for t in trial.study.get_trials(deepcopy=False, states=states)
    )


def make_sampler(name: str, seed: int):
    if name == "tpe":
        return optuna.samplers.TPESampler(seed=seed, multivariate=True)
    if name == "random":
        return optuna.samplers.RandomSampler(seed=seed)
    if name == "qmc":
        return optuna.samplers.QMCSampler(seed=seed)
    if name == "gp":
        return optuna.samplers.GPSampler(seed=seed)
    if name == "nsgaii":
        return optuna.samplers.NSGAIISampler(seed=seed)
    raise InputError(f"unknown sampler {name!r}; choose from {', '.join(SAMPLERS)}")


def _distinct(study) -> int:
    """Distinct placements among the study's finished trials."""
    done = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
    return len({tuple(t.user_attrs.get("sites", ())) for t in done})


class _StopAtDistinct:
    """Stop once the study (across every worker sharing it) holds n distinct placements."""

    def __init__(self, n: int):
        self.n = n

    def __call__(self, study, trial) -> None:
        if _distinct(study) >= self.n:
            study.stop()


@dataclass(eq=False, repr=False)
class OptunaStrategy(Strategy):
    """Optuna search for the best k-subset.

    Parameters
    ----------
    n_trials : int
        Distinct placements the study evaluates (all workers and resumed runs together; at
        most the number of k-subsets).  A trial that proposes a placement already evaluated
        is pruned without scoring: it does not count, and the sampler learns to look
        elsewhere.  ``max_trials`` bounds all trials.
    max_trials : int or None
        Upper bound on all trials, duplicates included (default ``10 * n_trials``).
    sampler : str
        ``"subset"`` (default: :class:`~strategies.helpers.subset_sampler.SubsetSampler`),
        ``"tpe"``, ``"random"``, ``"qmc"``, ``"gp"``; ``"nsgaii"`` for multi-objective (the
        default there; ``"subset"`` is single-objective).
    warm_start : sequence of str
        Presets or site lists enqueued as the first trials (skipped when they do not fit).
    storage : str or None
        ``None`` (in memory), ``journal:PATH`` (several processes can share it), or an RDB URL.
    study_name : str or None
        Defaults to a name derived from k, pool, constraints and scorer, so the same search
        resumes by itself with ``load_if_exists``.
    multi_objective : None, "count" or "cost"
        Minimise (error, sensor count) or (error, total site cost) over placements of 1..k
        sites; the Pareto front is returned in ``extra["pareto_front"]`` and the Selection
        holds the best k-site placement.
    callbacks : sequence of callables
        Passed to ``study.optimize``.
    worker : int
        Index of this process among several sharing one study: it offsets the sampler's seed
        so the workers do not propose the same placements in lock-step.
    heartbeat : float
        Seconds between a running trial's heartbeats in an RDB storage (a trial that misses
        three is a dead worker's and is retried).
    """

    name = "optuna"
    summary = "Optuna over k-subsets (a subset sampler); resumable/shared studies, Pareto mode"
    cost_hint = "n_trials scorer evaluations (duplicate proposals are free)"

    n_trials: int = 60
    max_trials: int | None = None
    sampler: str | None = None
    warm_start: Sequence[str] = ("dip6",)
    storage: str | None = None
    study_name: str | None = None
    multi_objective: str | None = None
    callbacks: Sequence[Callable] = ()
    worker: int = 0
    heartbeat: float = HEARTBEAT_S

    def check_params(self) -> None:
        check_positive_int(self.n_trials, "n_trials")
        if self.max_trials is not None:
            check_positive_int(self.max_trials, "max_trials")
        if self.multi_objective not in (None, "count", "cost"):
            raise InputError(
                f"multi_objective must be None, 'count' or 'cost'; got {self.multi_objective!r}"
            )
        if self.sampler is not None and self.sampler not in SAMPLERS:
            raise InputError(f"unknown sampler {self.sampler!r}; choose from {', '.join(SAMPLERS)}")
        if self.sampler == "subset" and self.multi_objective:
            raise InputError("the subset sampler is single-objective: for multi_objective use "
                             "sampler='nsgaii' (the default there), 'tpe' or 'random'")  # fmt: skip
        if isinstance(self.worker, bool) or not isinstance(self.worker, int) or self.worker < 0:
            raise InputError(f"worker must be a non-negative integer; got {self.worker!r}")
        if not all(callable(cb) for cb in self.callbacks):
            raise InputError("callbacks must be callables (cb(study, trial))")
        if (
            isinstance(self.heartbeat, bool)
            or not isinstance(self.heartbeat, (int, float))
            or not (self.heartbeat >= 1)
        ):
            raise InputError(f"heartbeat must be a number of seconds, 1 or more; got "
                             f"{self.heartbeat!r}")  # fmt: skip

    @property
    def sampler_name(self) -> str:
        return self.sampler or ("nsgaii" if self.multi_objective else "subset")

    def _sampler(self, ctx: SearchContext, allowed: list[str], seed: int):
        if self.sampler_name == "subset":
            return SubsetSampler(ctx.scorer.pool, allowed, ctx.k, ctx.constraints, seed)
        return make_sampler(self.sampler_name, seed)

    def _default_study_name(self, ctx: SearchContext) -> str:
        key = {
            "k": ctx.k,
            "pool": ctx.pool.names,
            "constraints": ctx.constraints.to_dict(),
            "scorer": ctx.scorer.describe(),
            "multi": self.multi_objective,
            "sampler": self.sampler_name,
            "seed": ctx.seed,
        }
        return "imuopt-" + content_hash(key, 12)

    def search(self, ctx: SearchContext) -> SearchResult:
        # Optuna logs every trial at INFO; quiet it for this search only
        verbosity = optuna.logging.get_verbosity()
        optuna.logging.set_verbosity(optuna.logging.WARNING)
        try:
            return self._search(ctx)
        finally:
            optuna.logging.set_verbosity(verbosity)

    def _search(self, ctx: SearchContext) -> SearchResult:
        c = ctx.constraints
        max_trials = self.max_trials or 10 * self.n_trials
        pool = ctx.scorer.pool
        allowed = list(c.allowed(pool))
        required = Candidate(pool, frozenset(c.required))
        multi = self.multi_objective is not None
        k_min = max(1, len(c.required))
        study = optuna.create_study(
            study_name=self.study_name or self._default_study_name(ctx),
            storage=make_storage(self.storage, self.heartbeat),
            sampler=self._sampler(ctx, allowed, ctx.seed + 7919 * self.worker),
            directions=["minimize", "minimize"] if multi else ["minimize"],
            load_if_exists=True,
        )

        def decode(trial) -> tuple[Candidate | None, bool]:
            """The trial's placement and whether it was repaired to avoid a repeat."""
            weights = {s: trial.suggest_float(f"w_{s}", 0.0, 1.0) for s in allowed}
            n = trial.suggest_int("n_sites", k_min, ctx.k) if multi else ctx.k
            order = sorted(allowed, key=lambda s: -weights[s])
            cand = c.complete(required, n, order)
            if cand is None or cand.members not in seen:
                return cand, False
            # repair: the best single swap (weakest member out, strongest outsider in) that
            # gives a feasible placement not yet evaluated
            weakest_first = sorted(cand.members, key=weights.get)
            for alt in c.swaps(cand, weakest_first, order):
                if alt.members not in seen:
                    return alt, True
            return cand, False

        def objective(trial):
            # other workers sharing the study may have evaluated placements meanwhile
            seen.update(
                frozenset(t.user_attrs["sites"])
                for t in trial.study.get_trials(
                    deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,)
                )
            )
            cand, repaired = decode(trial)
            if cand is None:
                raise optuna.TrialPruned("no feasible placement for these weights")
            trial.set_user_attr("sites", list(cand.sites))
            trial.set_user_attr("repaired", repaired)
            if cand.members in seen or _claimed_elsewhere(trial, cand.members):
                # a repeat teaches nothing; pruned, it steers the sampler to unseen placements
                raise optuna.TrialPruned("placement already evaluated")
            if not ctx.scorer.cached(cand) and not ctx.can_evaluate(1):
                trial.study.stop()
                raise optuna.TrialPruned("budget spent")
            seen.add(cand.members)
            value = ctx.objective([cand])[0]
            trial.set_user_attr("worker", os.getpid())
            if not multi:
                return value
            size = len(cand) if self.multi_objective == "count" else c.cost(cand.members)
            return value, size

        seen = {
            frozenset(t.user_attrs["sites"])
            for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
        }
        target = min(self.n_trials, comb(len(allowed), ctx.k) if not multi else self.n_trials)
        if not study.trials:
            self._enqueue_warm_start(study, ctx, allowed, multi)
        if _distinct(study) < target and len(study.trials) < max_trials:
            study.optimize(
                objective,
                n_trials=max_trials - len(study.trials),
                callbacks=[_StopAtDistinct(target), *self.callbacks],
            )
        return self._result(study, ctx, multi)

    def _result(self, study, ctx: SearchContext, multi: bool) -> SearchResult:
        """The best complete k-site trial, with the study's record (and its Pareto front)."""
        complete = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
        if not complete:
            raise InputError("no Optuna trial completed: raise the budget or n_trials")
        at_k = [t for t in complete if len(t.user_attrs["sites"]) == ctx.k]
        if not at_k:
            raise InputError(f"no trial reached k={ctx.k} sites; raise n_trials")
        best = min(at_k, key=lambda t: t.values[0])
        extra = {
            "study_name": study.study_name,
            "n_trials": len(study.trials),
            "n_complete": len(complete),
            "workers": sorted({t.user_attrs.get("worker") for t in complete}),
        }
        if multi:
            extra["pareto_front"] = sorted(
                (
                    {
                        "sites": t.user_attrs["sites"],
                        "error": t.values[0],
                        self.multi_objective: t.values[1],
                    }
                    for t in study.best_trials
                ),
                key=lambda d: d[self.multi_objective],
            )
        return SearchResult(ctx.candidate(best.user_attrs["sites"]), extra=extra)

    def _enqueue_warm_start(self, study, ctx, allowed, multi) -> None:
        specs = [self.warm_start] if isinstance(self.warm_start, str) else self.warm_start
        for spec in specs:
            named = ctx.scorer.pool.named_presets()
            sites = named.get(spec, spec) if isinstance(spec, str) else spec
            if not set(sites) <= set(allowed):
                continue
            params = {f"w_{s}": (1.0 if s in sites else 0.0) for s in allowed}
            if multi:
                params["n_sites"] = ctx.k
            study.enqueue_trial(params, skip_if_exists=True)
        if multi and not self.warm_start:
            study.enqueue_trial({"n_sites": ctx.k})
