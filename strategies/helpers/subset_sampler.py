"""An Optuna sampler for k-subsets: Thompson sampling on a Bayesian linear model of the sites.

TPE models each site's weight on its own and cannot see that a placement is a set: on a
landscape where the pose depends jointly on six sites it found 3 to 5 of them in 60 trials
(docs/strategies.md).  This sampler instead models the objective of a placement as a sum of
per-site effects, ``value ≈ b + Σ_s β_s x_s`` with ``x_s`` = 1 when site s is placed, fitted
by Bayesian ridge regression on every completed trial of the study (all workers' included).
Each trial draws one β from the posterior (Thompson sampling, so uncertain sites get tried)
and proposes whichever unseen placement that draw predicts best among

- every feasible single swap of the incumbent (the best placement so far): one member out,
  one outsider in, the local moves of the exchange algorithm, which reach what the linear
  model misses (interactions) one step at a time; and
- the k sites the draw rates best that together satisfy the constraints (a global jump).

This is the linear case of Bayesian optimisation of combinatorial structures (BOCS; Baptista
and Poloczek, ICML 2018), with the local search of the exchange algorithm in place of
BOCS's simulated annealing.  The first ``n_startup`` trials (the warm start among them) are
random, so the model starts from a spread of placements.  It keeps no state of its own: the
study's trials are the model's data, so journal and RDB studies resume and share it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from optuna.distributions import FloatDistribution
from optuna.samplers import BaseSampler, RandomSampler
from optuna.trial import TrialState

from placement.core.candidates import Candidate
from placement.core.constraints import Constraints
from placement.core.sites import SitePool

#: ridge prior precision, in units of the objective's variance (data standardised first)
RIDGE = 1.0


class SubsetSampler(BaseSampler):
    """Propose k-subsets (as the Optuna strategy's site weights) by Thompson sampling.

    Parameters
    ----------
    pool : SitePool
        The scorer's pool.
    allowed : sequence of str
        Sites a placement may hold (one ``w_<site>`` parameter each).
    k : int
    constraints : Constraints
    seed : int
    n_startup : int
        Completed trials before the model proposes (random ones until then).
    """

    def __init__(
        self,
        pool: SitePool,
        allowed: Sequence[str],
        k: int,
        constraints: Constraints,
        seed: int = 0,
        n_startup: int = 8,
    ):
        self.pool, self.allowed, self.k, self.constraints = pool, list(allowed), k, constraints
        self.seed, self.n_startup = seed, n_startup
        self._random = RandomSampler(seed=seed)

    def reseed_rng(self) -> None:
        self._random.reseed_rng()

    def infer_relative_search_space(self, study, trial) -> dict:
        return {f"w_{s}": FloatDistribution(0.0, 1.0) for s in self.allowed}

    def sample_independent(self, study, trial, param_name, param_distribution):
        return self._random.sample_independent(study, trial, param_name, param_distribution)

    def sample_relative(self, study, trial, search_space) -> dict:
        trials = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
        done = [t for t in trials if "sites" in t.user_attrs]
        if len(done) < self.n_startup or not search_space:
            return {}  # random weights from sample_independent
        running = study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))
        seen = {frozenset(t.user_attrs.get("sites", ())) for t in [*done, *running]}
        index = {s: i for i, s in enumerate(self.allowed)}
        x = np.zeros((len(done), len(self.allowed)))
        for row, t in enumerate(done):
            x[row, [index[s] for s in t.user_attrs["sites"] if s in index]] = 1.0
        y = np.array([t.values[0] for t in done], dtype=float)
        # the seed and trial number fix the draw, so a resumed study proposes the same
        rng = np.random.default_rng([self.seed, trial.number])
        beta = self._thompson(x, y, rng)
        best = done[int(np.argmin(y))]
        proposal = self._propose(frozenset(best.user_attrs["sites"]), beta, seen)
        if proposal is None:
            return {}
        # members first, in the draw's order; outsiders after, so the strategy's decode
        # (the k largest weights that satisfy the constraints) rebuilds the proposal
        order = sorted(self.allowed, key=lambda s: (s not in proposal, beta[index[s]]))
        return {f"w_{s}": 1.0 - r / len(order) for r, s in enumerate(order)}

    @staticmethod
    def _thompson(x: np.ndarray, y: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """One draw of the site effects from the ridge posterior (objective units)."""
        scale = float(np.std(y)) or 1.0
        xc, yc = x - x.mean(0), (y - y.mean()) / scale
        precision = xc.T @ xc + RIDGE * np.eye(x.shape[1])
        cov = np.linalg.inv(precision)
        mean = cov @ xc.T @ yc
        resid = yc - xc @ mean
        noise = max(float(resid @ resid) / max(len(y) - 1, 1), 1e-3)
        draw = rng.multivariate_normal(mean, noise * (cov + cov.T) / 2, method="cholesky")
        return draw * scale

    def _propose(self, incumbent: frozenset, beta: np.ndarray, seen: set) -> frozenset | None:
        """The unseen feasible placement the draw predicts best: a swap of the incumbent or
        the draw's own top k."""
        effect = dict(zip(self.allowed, beta))
        c = self.constraints
        start = Candidate(self.pool, frozenset(c.required))
        options: list[tuple[float, frozenset]] = []
        top = c.complete(start, self.k, sorted(self.allowed, key=effect.get))
        if top is not None and top.members not in seen:
            options.append((sum(effect[s] for s in top.members), top.members))
        base = sum(effect.get(s, 0.0) for s in incumbent)
        current = Candidate(self.pool, incumbent)
        for alt in c.swaps(current, sorted(incumbent), self.allowed):
            if alt.members not in seen:
                (out,), (inn,) = incumbent - alt.members, alt.members - incumbent
                options.append((base - effect[out] + effect[inn], alt.members))
        if not options:
            return None
        return min(options, key=lambda o: (o[0], sorted(o[1])))[1]
