"""Shipped contract checks for plug-ins, as scikit-learn's ``estimator_checks``.

A strategy, surrogate, scorer or executor from any package can be checked against the
contract of its kind (exporters: :mod:`placement.deploy.checks`)::

    from placement.testing import check_strategy
    check_strategy(MyStrategy)            # raises AssertionError naming the broken rule

or, in a pytest suite, one test per (plug-in, check)::

    from placement.testing import parametrize_with_checks

    @parametrize_with_checks("strategy", ["mine"])
    def test_contract(name, check):
        check(name, None)           # every kind's checks: check(name, params)

Strategy checks run on built-in problems whose answer is known: :func:`signal_dataset`
(only two sites carry the pose) scored through :class:`OracleModel`, an exact pose model
that reads each joint's rotation from the sensor that carries it; and, for recovery at the
strategy's defaults, :func:`interacting_dataset` (six of 24 sites act jointly, each with a
look-alike neighbour) through :class:`InteractingOracle`.  No training is needed, so the
checks take seconds; pass ``scorer_factory`` to run them on your own scorer instead.
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable, Iterable, Sequence
from itertools import combinations
from math import comb
from pathlib import Path
from typing import Any

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from placement import runtime
from placement.compute import seeded_cpu_rng
from placement.core import registry
from placement.core.candidates import Candidate
from placement.core.constraints import Constraints, Group
from placement.core.errors import ImuoptError, InputError
from placement.core.metric_names import METRICS
from placement.core.scoring import Scorer
from placement.core.sites import N_JOINTS, SMPL_SITES, SitePool
from placement.data.datasets import PoseDataset, from_arrays
from placement.data.windows import Windows
from placement.runtime import Runtime
from placement.scorers.masked import MaskedScorer
from placement.sections import ComputeConfig, SurrogateConfig
from strategies.base import Budget, BudgetExhausted, Strategy
from strategies.helpers.refine import build_strategy
from surrogates.model import PoseSurrogate, build_surrogate

__all__ = [
    "OracleModel",
    "SIGNAL_POOL",
    "check_executor_plugin",
    "check_scorer",
    "check_strategy",
    "check_surrogate",
    "interacting_dataset",
    "interacting_scorer",
    "InteractingOracle",
    "oracle_scorer",
    "parametrize_with_checks",
    "scorer_checks",
    "executor_checks",
    "signal_dataset",
    "strategy_checks",
    "surrogate_checks",
]

#: The sites of the built-in check problem.
SIGNAL_POOL = (
    "pelvis",
    "spine3",
    "head",
    "left_wrist",
    "right_wrist",
    "left_knee",
    "right_knee",
    "left_foot",
)
#: The two sites that carry the pose in :func:`signal_dataset` by default.
SIGNAL = ("left_wrist", "right_knee")


def _owners(pool: Sequence[str], signal: Sequence[str], shares: Sequence[int] | None) -> list[int]:
    idx = [list(pool).index(name) for name in signal]
    if shares is None:
        return [idx[j % len(idx)] for j in range(N_JOINTS)]
    if sum(shares) != N_JOINTS:
        raise InputError(f"shares must add up to {N_JOINTS}; got {list(shares)}")
    return [i for i, n_j in zip(idx, shares) for _ in range(n_j)]


def signal_dataset(
    signal: Sequence[str] = SIGNAL,
    shares: Sequence[int] | None = None,
    n: int = 60,
    t: int = 24,
    seed: int = 0,
    pool: Sequence[str] = SIGNAL_POOL,
) -> PoseDataset:
    """A user-array dataset where only the sites in ``signal`` determine the pose.

    Joint j's local rotation is the orientation of one signal site: round-robin by default,
    or the first ``shares[0]`` joints from ``signal[0]``, the next ``shares[1]`` from
    ``signal[1]``, ...  Every other sensor reads independent random rotations and
    accelerations.  ``n`` sequences of ``t`` frames over 10 subjects.
    """
    rng = np.random.default_rng(seed)
    s = len(pool)
    ori = Rotation.random(n * t * s, random_state=seed).as_matrix().reshape(n, t, s, 3, 3)
    acc = rng.normal(0, 5, size=(n, t, s, 3))
    owner = _owners(pool, signal, shares)
    poses = np.stack([ori[:, :, owner[j]] for j in range(N_JOINTS)], axis=2)
    subjects = [f"p{i % 10}" for i in range(n)]
    return from_arrays(
        poses, pool, orientation=ori, acceleration=acc, subjects=subjects, name="signal"
    )


class OracleModel(torch.nn.Module):
    """An exact pose model for :func:`signal_dataset`: joint j's rotation is the orientation
    its signal site reads, or the identity when that site is absent (zeroed).

    It keeps the :class:`~placement.core.scoring.PoseModel` protocol (``predict``,
    ``loss_per_example``, ``any_subset``), so masked scoring and Captum attribution run on it
    exactly as on a trained surrogate.
    """

    any_subset = True

    def __init__(
        self,
        pool: Sequence[str] = SIGNAL_POOL,
        signal: Sequence[str] = SIGNAL,
        shares: Sequence[int] | None = None,
    ):
        super().__init__()
        self.n_sites = len(pool)
        self.register_buffer("owner", torch.tensor(_owners(pool, signal, shares)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, T, S*12) -> (B, T, 24, 3, 3)."""
        ori = x.unflatten(-1, (self.n_sites, 12))[..., :9].unflatten(-1, (3, 3))
        rot = ori[:, :, self.owner]
        absent = rot.abs().sum(dim=(-1, -2), keepdim=True) == 0
        return torch.where(absent, torch.eye(3, dtype=x.dtype, device=x.device), rot)

    @torch.no_grad()
    def predict(self, x: torch.Tensor) -> torch.Tensor:
        return self(x)

    def loss_per_example(self, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        return ((self(x) - y) ** 2).mean(dim=(1, 2, 3, 4))


#: The six sites that carry the pose in :func:`interacting_dataset`, none of them a habit.
INTERACTING_SIGNAL = ("spine2", "neck", "left_collar", "right_elbow", "right_hip", "left_ankle")
#: Each signal site's distractor: its neighbour, reading the signal site's orientation turned
#: by a random ~25° error, so it correlates with the signal but adds nothing of its own.
DISTRACTORS = {
    "spine2": "spine3",
    "neck": "head",
    "left_collar": "left_shoulder",
    "right_elbow": "right_wrist",
    "right_hip": "right_knee",
    "left_ankle": "left_foot",
}
#: Signal sites per joint in :func:`interacting_dataset`.
FACTORS_PER_JOINT = 3


def _factors(n_signal: int) -> list[tuple[int, ...]]:
    """Joint j's signal sites (indices into the signal): the j-th of the 3-subsets, in turn."""
    subsets = list(combinations(range(n_signal), FACTORS_PER_JOINT))
    return [subsets[j % len(subsets)] for j in range(N_JOINTS)]


def interacting_dataset(
    n: int = 40, t: int = 12, seed: int = 0, signal_deg: float = 45.0, distractor_deg: float = 25.0
) -> PoseDataset:
    """A 24-site dataset where the pose is a joint function of six sites, with decoys.

    Joint j's local rotation is the product of the orientations of three of the six
    :data:`INTERACTING_SIGNAL` sites (every 3-subset in turn, so each site moves ten joints
    and no site explains a joint alone).  Each signal site's orientation is a random rotation
    of about ``signal_deg`` per frame; its :data:`DISTRACTORS` neighbour reads it turned by a
    random rotation of about ``distractor_deg``; the other twelve sites read uniform random
    rotations.  The six are the unique optimum at k = 6, a distractor in place of its site
    costs accuracy, and a search led by sites that look alike must still tell them apart.

    Parameters
    ----------
    n, t : int
        Sequences and frames per sequence (10 subjects).
    seed : int
    signal_deg, distractor_deg : float
        RMS rotation angle, degrees, of a signal reading and of a distractor's error.
    """
    rng = np.random.default_rng(seed)
    names = SMPL_SITES.names
    s = len(names)
    ori = Rotation.random(n * t * s, random_state=seed).as_matrix().reshape(n, t, s, 3, 3)

    def turns(deg: float) -> np.ndarray:
        rotvec = rng.normal(0, np.radians(deg) / math.sqrt(3), size=(n * t, 3))
        return Rotation.from_rotvec(rotvec).as_matrix().reshape(n, t, 3, 3)

    idx = [names.index(x) for x in INTERACTING_SIGNAL]
    for site, i in zip(INTERACTING_SIGNAL, idx):
        ori[:, :, i] = turns(signal_deg)
        ori[:, :, names.index(DISTRACTORS[site])] = ori[:, :, i] @ turns(distractor_deg)
    poses = np.empty((n, t, N_JOINTS, 3, 3))
    for j, factors in enumerate(_factors(len(idx))):
        rot = np.broadcast_to(np.eye(3), (n, t, 3, 3))
        for f in factors:
            rot = rot @ ori[:, :, idx[f]]
        poses[:, :, j] = rot
    acc = rng.normal(0, 5, size=(n, t, s, 3))
    subjects = [f"p{i % 10}" for i in range(n)]
    return from_arrays(
        poses, names, orientation=ori, acceleration=acc, subjects=subjects, name="interacting"
    )


class InteractingOracle(torch.nn.Module):
    """The exact pose model of :func:`interacting_dataset`: each joint the product of its
    signal sites' orientations, a missing signal site read from its distractor when that is
    present (the best guess it allows), else taken as the identity.

    Keeps the :class:`~placement.core.scoring.PoseModel` protocol, as :class:`OracleModel`.
    """

    any_subset = True

    def __init__(self) -> None:
        super().__init__()
        names = SMPL_SITES.names
        self.n_sites = len(names)
        signal = [names.index(x) for x in INTERACTING_SIGNAL]
        self.register_buffer("signal", torch.tensor(signal))
        self.register_buffer(
            "distractor", torch.tensor([names.index(DISTRACTORS[x]) for x in INTERACTING_SIGNAL])
        )
        self.factors = _factors(len(signal))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, T, 24*12) -> (B, T, 24, 3, 3)."""
        ori = x.unflatten(-1, (self.n_sites, 12))[..., :9].unflatten(-1, (3, 3))
        eye = torch.eye(3, dtype=x.dtype, device=x.device)

        def present(r: torch.Tensor) -> torch.Tensor:
            return r.abs().sum(dim=(-1, -2), keepdim=True) > 0

        sig, dis = ori[:, :, self.signal], ori[:, :, self.distractor]
        read = torch.where(present(sig), sig, torch.where(present(dis), dis, eye))
        joints = []
        for factors in self.factors:
            rot = read[:, :, factors[0]]
            for f in factors[1:]:
                rot = rot @ read[:, :, f]
            joints.append(rot)
        return torch.stack(joints, dim=2)

    @torch.no_grad()
    def predict(self, x: torch.Tensor) -> torch.Tensor:
        return self(x)

    def loss_per_example(self, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        return ((self(x) - y) ** 2).mean(dim=(1, 2, 3, 4))


def interacting_scorer(**kwargs: Any) -> MaskedScorer:
    """A fresh masked scorer of :class:`InteractingOracle` on :func:`interacting_dataset`
    windows (``kwargs`` go to the dataset): the six signal sites score zero error."""
    return MaskedScorer(InteractingOracle(), interacting_dataset(**kwargs).windows(12, 12))


def _signal_windows(**kwargs: Any) -> Windows:
    return signal_dataset(**kwargs).windows(12, 12)


def oracle_scorer(**kwargs: Any) -> MaskedScorer:
    """A fresh masked scorer of :class:`OracleModel` on :func:`signal_dataset` windows: the
    placements holding both signal sites score (near) zero error, every other one worse."""
    windows = _signal_windows(**kwargs)
    model = OracleModel(windows.pool.names, kwargs.get("signal", SIGNAL), kwargs.get("shares"))
    return MaskedScorer(model, windows)


# -- strategies ------------------------------------------------------------------------------

K = 3
#: Constraints every searching strategy must honour on the check problem.
CONSTRAINTS = {
    "required": Constraints(required={"pelvis"}),
    "forbidden": Constraints(forbidden={"left_wrist", "right_knee"}),
    "group": Constraints(
        groups=[Group("legs", frozenset({"left_knee", "right_knee", "left_foot"}), min=2)]
    ),
    "group_max": Constraints(
        groups=[Group("arms", frozenset({"left_wrist", "right_wrist"}), max=0)]
    ),
    "cost": Constraints(site_cost={"left_wrist": 5.0, "right_knee": 5.0}, max_cost=7.0),
}


def _zone_constraints() -> Constraints:
    """Wearability zones on the check pool: wrists, shins, head only, one sensor per zone."""
    from placement.body.pools import zone_constraints

    pool = SMPL_SITES.subset(SIGNAL_POOL)
    return Constraints.from_dict(zone_constraints(pool, ["wrist", "shin", "head"]))


CONSTRAINTS["zones"] = _zone_constraints()


def _strategy_class(strategy: str | type[Strategy]) -> tuple[str, type[Strategy]]:
    if isinstance(strategy, str):
        return strategy, registry.load("strategy", strategy)
    return strategy.name, strategy


def _make(strategy: str | type[Strategy], params: dict | None) -> Strategy:
    return build_strategy(_strategy_class(strategy)[1], params)


def check_strategy_describes_itself(strategy, params=None, scorer_factory=None) -> None:
    """A Strategy subclass with ``name``, ``summary``, ``cost_hint`` and a scorer type."""
    name, cls = _strategy_class(strategy)
    assert issubclass(cls, Strategy), f"{cls} is not a strategies.base.Strategy"
    assert cls.name == name and cls.summary and cls.cost_hint, f"{name}: describe yourself"
    assert issubclass(cls.requires, Scorer), f"{name}: requires must be a Scorer subclass"


def check_strategy_params(strategy, params=None, scorer_factory=None) -> None:
    """sklearn parameters: get_params mirrors ``__init__``, set_params and clone work, and
    construction does not rewrite what it is given."""
    from sklearn.base import clone

    name, cls = _strategy_class(strategy)
    s = _make(strategy, params)
    init = cls._get_param_names()
    got = s.get_params(deep=False)
    assert sorted(got) == sorted(init), f"{name}: get_params {sorted(got)} != __init__ {init}"
    for key, value in (params or {}).items():
        assert got[key] is value or got[key] == value, f"{name}: {key} was rewritten in __init__"
    twin = clone(s)
    assert type(twin) is cls and twin.get_params(deep=False).keys() == got.keys()
    if got:
        key = next(iter(got))
        assert s.set_params(**{key: got[key]}) is s


def check_strategy_returns_k_sites(strategy, params=None, scorer_factory=None) -> None:
    """k distinct pool sites, a score with the objective, cost, trace and config."""
    name, _ = _strategy_class(strategy)
    scorer = (scorer_factory or oracle_scorer)()
    sel = _make(strategy, params).select(scorer, K, seed=0)
    assert len(sel.sites) == K == len(set(sel.sites)) and set(sel.sites) <= set(sel.pool)
    assert sel.strategy == name and sel.seed == 0 and sel.k == K
    assert sel.score and sel.objective in sel.score
    for key in ("evaluations", "cache_hits", "trainings", "seconds"):
        assert key in sel.cost, f"{name}: cost lacks {key}"
    assert sel.cost["evaluations"] >= 1 and sel.cost["seconds"] > 0
    assert sel.trace and all(set(t["sites"]) <= set(sel.pool) for t in sel.trace)
    assert list(sel.sites) in [t["sites"] for t in sel.trace], f"{name}: result not traced"
    assert sel.config["strategy"] == name and sel.config["k"] == K
    if sel.ranking is not None:  # every pool site, each once, best first
        assert sorted(sel.ranking) == sorted(sel.pool), f"{name}: ranking must cover the pool"
    if sel.importances is not None:
        assert set(sel.importances) <= set(sel.pool)


def check_strategy_deterministic(strategy, params=None, scorer_factory=None) -> None:
    """The same seed gives the same placement, ranking, trace and cost."""
    factory = scorer_factory or oracle_scorer
    a = _make(strategy, params).select(factory(), K, seed=7)
    b = _make(strategy, params).select(factory(), K, seed=7)
    assert a.sites == b.sites and a.ranking == b.ranking
    assert [t["sites"] for t in a.trace] == [t["sites"] for t in b.trace]
    assert a.cost["evaluations"] == b.cost["evaluations"]


def check_strategy_constraints(strategy, params=None, scorer_factory=None) -> None:
    """Every satisfiable constraint is honoured; only a strategy that does not search
    (``searches = False``) may refuse one, with a message about the constraint."""
    name, cls = _strategy_class(strategy)
    factory = scorer_factory or oracle_scorer
    for kind, c in CONSTRAINTS.items():
        try:
            sel = _make(strategy, params).select(factory(), K, constraints=c, seed=0)
        except InputError as exc:
            assert not getattr(cls, "searches", True), f"{name} refused {kind}: {exc}"
            assert "constraint" in str(exc), f"{name}: refusal must name the constraint"
            continue
        cand = Candidate.from_sites(factory().pool, sel.sites)
        assert c.satisfied(cand), (name, kind, sel.sites, c.violations(cand))
        assert sel.config["constraints"] == c.to_dict()


def check_strategy_scorer_requirements(strategy, params=None, scorer_factory=None) -> None:
    """A site the scorer needs in every placement (:attr:`Scorer.required_sites`, e.g. the
    pelvis for root-relative features) is in the placement, and in the recorded
    constraints, even when no constraint asks for it; forbidding it is refused up front."""
    name, cls = _strategy_class(strategy)
    factory = scorer_factory or oracle_scorer
    scorer = factory()
    need = next(n for n in scorer.pool.names if n not in SIGNAL)
    scorer.required_sites = frozenset({need})
    try:
        sel = _make(strategy, params).select(scorer, K, seed=0)
    except InputError as exc:
        assert not getattr(cls, "searches", True), f"{name} refused a scorer's site: {exc}"
        assert "constraint" in str(exc), f"{name}: refusal must name the constraint"
    else:
        assert need in sel.sites, f"{name} left out {need!r}, which the scorer needs"
        assert need in sel.config["constraints"]["required"]
    scorer = factory()
    scorer.required_sites = frozenset({need})
    try:
        _make(strategy, params).select(scorer, K, constraints=Constraints(forbidden={need}))
    except InputError as exc:
        assert need in str(exc) and "forbidden" in str(exc)
    else:
        raise AssertionError(f"{name} searched with a forbidden site the scorer needs")


def check_strategy_search_pool(strategy, params=None, scorer_factory=None) -> None:
    """Only sites of the search pool are chosen."""
    pool = ["pelvis", "spine3", "head", "left_knee", "left_foot"]
    sel = _make(strategy, params).select((scorer_factory or oracle_scorer)(), K, pool=pool)
    assert set(sel.sites) <= set(pool) and sel.pool == tuple(pool)


def check_strategy_budget(strategy, params=None, scorer_factory=None) -> None:
    """A small budget is kept, or refused up front with a message naming the budget;
    :class:`BudgetExhausted` never leaks."""
    name, _ = _strategy_class(strategy)
    budget = Budget(evaluations=6)
    try:
        sel = _make(strategy, params).select(
            (scorer_factory or oracle_scorer)(), K, budget=budget, seed=0
        )
    except BudgetExhausted as exc:
        raise AssertionError(f"{name} leaked BudgetExhausted: {exc}") from exc
    except InputError as exc:
        assert "budget" in str(exc).lower(), f"{name}: refusal must name the budget: {exc}"
        return
    assert sel.cost["evaluations"] <= 6, f"{name} spent {sel.cost['evaluations']} > 6"
    assert sel.config["budget"] == {"evaluations": 6, "seconds": None}


def check_strategy_exact_budget(strategy, params=None, scorer_factory=None) -> None:
    """A budget of exactly C(n, k) evaluations lets every strategy finish on an n-site pool
    (exhaustive search included: it needs no evaluation held back for the final score)."""
    name, cls = _strategy_class(strategy)
    if not cls.searches:  # a given placement: nothing to search, no budget to spend
        return
    pool = ["pelvis", "head", "left_wrist", "right_knee", "left_foot"]
    k = 2
    budget = Budget(evaluations=comb(len(pool), k))
    scorer = (scorer_factory or oracle_scorer)()
    try:
        sel = _make(strategy, params).select(scorer, k, pool=pool, budget=budget, seed=0)
    except InputError as exc:
        raise AssertionError(f"{name} failed under a budget of C(n, k): {exc}") from exc
    except BudgetExhausted as exc:
        raise AssertionError(f"{name} leaked BudgetExhausted: {exc}") from exc
    assert sel.cost["evaluations"] <= budget.evaluations
    if name == "exhaustive":
        best = min(
            (Candidate(scorer.pool, frozenset(c)) for c in combinations(pool, k)),
            key=scorer.objective_of,
        )
        assert set(sel.sites) == set(best.sites), f"exhaustive missed {best.sites}"


def check_strategy_k_range(strategy, params=None, scorer_factory=None) -> None:
    """k outside 1..pool size, or not an integer, is refused naming k."""
    scorer = (scorer_factory or oracle_scorer)()
    for k in (0, len(scorer.pool) + 1, 2.5):
        try:
            _make(strategy, params).select(scorer, k)
        except (ImuoptError, ValueError, TypeError) as exc:
            assert "k" in str(exc)
        else:
            raise AssertionError(f"k={k} was accepted")


def check_strategy_refine(strategy, params=None, scorer_factory=None) -> None:
    """Wrapped in the swap refinement (:class:`~strategies.helpers.refine.Refined`, what
    ``params.refine = "swap"`` builds), the strategy keeps its name and parameters in the
    record, never gets a worse placement, starts from its own, and honours every constraint
    (zones included) and a small budget."""
    name, cls = _strategy_class(strategy)
    assert "refine" not in cls._get_param_names(), (
        f"{name}: drop the refine parameter: Refined wraps any strategy (params.refine)"
    )
    factory = scorer_factory or oracle_scorer
    refined = {**(params or {}), "refine": "swap"}
    kinds = ("required", "cost", "zones")  # zones are groups: one of each constraint form
    for kind, c in {"none": Constraints(), **{x: CONSTRAINTS[x] for x in kinds}}.items():
        try:
            plain = _make(strategy, params).select(factory(), K, constraints=c, seed=0)
        except InputError:
            assert not cls.searches, f"{name} refused {kind}"
            continue
        sel = _make(strategy, refined).select(factory(), K, constraints=c, seed=0)
        assert sel.strategy == name and sel.config["params"]["refine"] == "swap", sel.config
        report = sel.extra.get("refine")
        assert report and report["method"] == "swap", f"{name}: no extra['refine'] report"
        assert set(report["start"]) == set(plain.sites), f"{name}: refinement's start moved"
        objective = sel.objective
        assert sel.score[objective] <= plain.score[objective] + 1e-9, (name, kind)
        cand = Candidate.from_sites(factory().pool, sel.sites)
        assert c.satisfied(cand), (name, kind, sel.sites, c.violations(cand))
    try:
        sel = _make(strategy, refined).select(factory(), K, budget=Budget(evaluations=6), seed=0)
    except InputError as exc:
        assert "budget" in str(exc).lower(), f"{name}: refusal must name the budget: {exc}"
    else:
        assert sel.cost["evaluations"] <= 6, f"{name} with refine spent {sel.cost['evaluations']}"


#: How close to the planted six's error a strategy must come on the interacting problem, in
#: degrees (one distractor in place of its site costs about 10°).
RECOVERY_TOLERANCE_DEG = 0.5


def check_strategy_recovers(strategy, params=None, scorer_factory=None) -> None:
    """At its default parameters, the strategy finds the planted six of 24 sites on the
    interacting problem (:func:`interacting_dataset`, exact oracle): its placement's error is
    within :data:`RECOVERY_TOLERANCE_DEG` of theirs.

    Skipped for a strategy that returns a given placement or declares ``recovers = False``
    (the random baseline), and when ``scorer_factory`` is given (the problem is its own).  A
    strategy that refuses a problem this size up front (exhaustive: 134,596 placements) is
    checked on the twelve signal and distractor sites instead."""
    name, cls = _strategy_class(strategy)
    if scorer_factory is not None or not cls.searches or not getattr(cls, "recovers", True):
        return
    scorer = interacting_scorer()
    six = Candidate.from_sites(scorer.pool, INTERACTING_SIGNAL)
    target = scorer.objective_of(six)
    try:
        sel = _make(strategy, None).select(scorer, len(INTERACTING_SIGNAL), seed=0)
    except InputError:
        pool = [*INTERACTING_SIGNAL, *DISTRACTORS.values()]
        sel = _make(strategy, None).select(scorer, len(INTERACTING_SIGNAL), pool=pool, seed=0)
    got = sel.score[sel.objective]
    assert got <= target + RECOVERY_TOLERANCE_DEG, (
        f"{name} at its defaults found {sorted(sel.sites)} ({got:.2f}° against {target:.2f}° "
        f"for the planted {sorted(INTERACTING_SIGNAL)}) in {sel.cost['evaluations']} evaluations"
    )


def strategy_checks() -> list[Callable]:
    """Every strategy check, in the order :func:`check_strategy` runs them."""
    return [
        check_strategy_describes_itself,
        check_strategy_params,
        check_strategy_returns_k_sites,
        check_strategy_deterministic,
        check_strategy_constraints,
        check_strategy_scorer_requirements,
        check_strategy_search_pool,
        check_strategy_budget,
        check_strategy_exact_budget,
        check_strategy_k_range,
        check_strategy_refine,
        check_strategy_recovers,
    ]


def check_strategy(
    strategy: str | type[Strategy],
    params: dict | None = None,
    scorer_factory: Callable[[], Scorer] | None = None,
) -> None:
    """Run every strategy check; raises ``AssertionError`` naming the first broken rule.

    Parameters
    ----------
    strategy : str or Strategy subclass
        A registered name or the class itself.
    params : dict, optional
        Constructor parameters (keep them small: the checks run the strategy ~20 times).
    scorer_factory : callable, optional
        Returns a fresh scorer over a pool holding :data:`SIGNAL_POOL`'s sites (the default
        is :func:`oracle_scorer`).
    """
    for check in strategy_checks():
        check(strategy, params, scorer_factory)


# -- surrogates ------------------------------------------------------------------------------

N_SITES = 5


def _surrogate(name: str | type, params: dict | None, **kw: Any) -> PoseSurrogate:
    """A registered surrogate by name, or a surrogate class, seeded and small."""
    kwargs = {**(params or {}), **kw}
    if isinstance(name, type):
        with seeded_cpu_rng(0):
            return name(N_SITES, **kwargs)
    return build_surrogate(name, N_SITES, seed=0, **kwargs)


def _inputs(seed: int = 0) -> torch.Tensor:
    return torch.randn(3, 8, N_SITES * 12, generator=torch.Generator().manual_seed(seed))


def check_surrogate_shapes(name: str | type, params: dict | None = None) -> None:
    """(B, T, S*12) -> (B, T, 24, 3, 3) rotation matrices; a wrong width is refused."""
    model = _surrogate(name, params)
    arch = name if isinstance(name, str) else name.arch
    assert model.arch == arch and model.config["arch"] == arch
    out = model.predict(_inputs())
    assert tuple(out.shape) == (3, 8, 24, 3, 3), f"{name}: output shape {tuple(out.shape)}"
    eye = torch.eye(3)
    assert torch.allclose(out.transpose(-1, -2) @ out, eye.expand_as(out), atol=1e-4)
    try:
        model.predict(torch.zeros(3, 8, N_SITES * 12 + 1))
    except (ValueError, ImuoptError):
        pass
    else:
        raise AssertionError(f"{name} accepted features of the wrong width")


def check_surrogate_loss(name: str | type, params: dict | None = None) -> None:
    """``loss_per_example`` is (B,), finite, and differentiable."""
    model = _surrogate(name, params)
    x, y = _inputs(), torch.eye(3).expand(3, 8, 24, 3, 3)
    loss = model.loss_per_example(x, y)
    assert tuple(loss.shape) == (3,) and torch.isfinite(loss).all()
    loss.mean().backward()
    grads = [p.grad for p in model.parameters() if p.requires_grad]
    assert grads and any(g is not None and g.abs().sum() > 0 for g in grads)


def check_surrogate_masking(name: str | type, params: dict | None = None) -> None:
    """Absent sites are zeros; an any-subset model sees which are missing (the output
    changes when a site's features are zeroed, and stays finite)."""
    model = _surrogate(name, params, any_subset=True)
    x = _inputs()
    masked = x.clone()
    masked[..., :12] = 0
    a, b = model.predict(x), model.predict(masked)
    assert torch.isfinite(b).all() and not torch.allclose(a, b)


def check_surrogate_seeded(name: str | type, params: dict | None = None) -> None:
    """The same seed builds the same weights, without touching the global random state."""
    before = torch.random.get_rng_state()
    a, b = _surrogate(name, params), _surrogate(name, params)
    assert torch.equal(torch.random.get_rng_state(), before), f"{name} used the global RNG"
    for (ka, va), (kb, vb) in zip(a.state_dict().items(), b.state_dict().items()):
        assert ka == kb and torch.equal(va, vb), f"{name}: {ka} differs between seeded builds"


def check_surrogate_roundtrip(name: str | type, params: dict | None = None) -> None:
    """save -> load through the registry gives the same class and the same predictions."""
    model = _surrogate(name, params)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "model.pt"
        model.save(path, note="check")
        loaded, extra = PoseSurrogate.load(path)
    assert type(loaded) is type(model) and extra.get("note") == "check"
    x = _inputs(1)
    assert torch.allclose(model.predict(x), loaded.predict(x), atol=1e-6)


def surrogate_checks() -> list[Callable]:
    return [
        check_surrogate_shapes,
        check_surrogate_loss,
        check_surrogate_masking,
        check_surrogate_seeded,
        check_surrogate_roundtrip,
    ]


def check_surrogate(name: str | type, params: dict | None = None) -> None:
    """Run every surrogate check on the registered surrogate ``name`` (or a surrogate class);
    ``params`` are network overrides that keep it small."""
    for check in surrogate_checks():
        check(name, params)


# -- scorers ---------------------------------------------------------------------------------


def _candidates(scorer: Scorer) -> list[Candidate]:
    names = scorer.pool.names
    return [
        Candidate(scorer.pool, frozenset(names[:2])),
        Candidate(scorer.pool, frozenset(names[-3:])),
    ]


def check_scorer_metrics(
    scorer: str | type | Callable[[], Scorer], params: dict | None = None
) -> None:
    """One dict per candidate with every metric and the objective (a robust one included),
    finite and non-negative, in order."""
    factory = _scorer_factory(scorer, params)
    scorer = factory()
    cands = _candidates(scorer)
    scores = scorer.score(cands)
    assert len(scores) == len(cands)
    for s in scores:
        assert set(METRICS) <= set(s), f"missing metrics {set(METRICS) - set(s)}"
        assert scorer.objective in s, f"the objective {scorer.objective!r} is not scored"
        for m in METRICS:
            assert math.isfinite(s[m]) and s[m] >= 0, (m, s[m])
    assert scorer.score(cands[::-1]) == scores[::-1]


def check_scorer_cache(
    scorer: str | type | Callable[[], Scorer], params: dict | None = None
) -> None:
    """Repeats (within a call and across calls) cost no evaluation and count as hits."""
    scorer = _scorer_factory(scorer, params)()
    a, b = _candidates(scorer)
    scorer.score([a, a, b])
    assert scorer.cost.evaluations == 2, scorer.cost
    scorer.score([a])
    assert scorer.cost.evaluations == 2 and scorer.cost.cache_hits >= 1
    assert scorer.cached(a) and scorer.cached(b)


def check_scorer_metric_subsets(
    scorer: str | type | Callable[[], Scorer], params: dict | None = None
) -> None:
    """A request for the objective alone gives at least the objective, with the value a full
    request gives; the full request afterwards holds every metric and is not a new
    evaluation."""
    factory = _scorer_factory(scorer, params)
    scorer, full = factory(), factory()
    a, b = _candidates(scorer)
    part = scorer.score([a, b], metrics=(scorer.objective,))
    assert all(scorer.objective in s for s in part), part
    assert scorer.cost.evaluations == 2, scorer.cost
    assert scorer.score([a, b], metrics=(scorer.objective,)) == part
    assert scorer.cost.evaluations == 2 and scorer.cost.cache_hits >= 2
    whole = scorer.score([a, b])
    assert scorer.cost.evaluations == 2, "completing a cached placement is not a new evaluation"
    reference = full.score([Candidate(full.pool, c.members) for c in (a, b)])
    for p, w, r in zip(part, whole, reference):
        assert set(METRICS) <= set(w)
        for m in p:
            assert math.isclose(p[m], r[m], rel_tol=1e-5, abs_tol=1e-6), (m, p[m], r[m])
            assert math.isclose(w[m], r[m], rel_tol=1e-5, abs_tol=1e-6), (m, w[m], r[m])


def check_scorer_refusals(
    scorer: str | type | Callable[[], Scorer], params: dict | None = None
) -> None:
    """An empty placement and a candidate of another pool are refused."""
    scorer = _scorer_factory(scorer, params)()
    for bad in (
        Candidate(scorer.pool, frozenset()),
        Candidate(SitePool(list(scorer.pool)[:2]), frozenset([scorer.pool.names[0]])),
    ):
        try:
            scorer.score([bad])
        except (ValueError, ImuoptError):
            continue
        raise AssertionError(f"scored {bad}")


def check_scorer_deterministic(
    scorer: str | type | Callable[[], Scorer], params: dict | None = None
) -> None:
    """Two fresh scorers give the same metrics; ``describe`` names scorer and objective."""
    factory = _scorer_factory(scorer, params)
    a, b = factory(), factory()
    cands = _candidates(a)
    assert a.score(cands) == b.score([Candidate(b.pool, c.members) for c in cands])
    d = a.describe()
    assert d["name"] == a.name and d["objective"] == a.objective
    if a.name in registry.names("scorer"):
        assert isinstance(a, registry.load("scorer", a.name))


def check_scorer_window_errors(
    scorer: str | type | Callable[[], Scorer], params: dict | None = None
) -> None:
    """Where a scorer gives per-window errors (:meth:`Scorer.window_errors`, which the
    near-best analysis pairs), they are one finite value per labelled window, and their mean
    is the objective it scores; ``None`` is allowed (the analysis then says so)."""
    scorer = _scorer_factory(scorer, params)()
    cands = _candidates(scorer)
    scores = scorer.score(cands, metrics=(scorer.objective,))
    errors = scorer.window_errors(cands)
    if errors is None:
        return
    labels = scorer.window_sequences
    assert labels is not None, "window_errors needs window_sequences to pair them"
    for cand, err, score in zip(cands, errors, scores):
        err = np.asarray(err, dtype=np.float64)
        assert err.shape == (len(labels),), (err.shape, len(labels))
        assert np.isfinite(err).all(), f"non-finite window errors for {cand.sites}"
        assert math.isclose(float(err.mean()), score[scorer.objective], rel_tol=1e-9), (
            f"window errors average {err.mean()}, the objective is {score[scorer.objective]}"
        )


def scorer_checks() -> list[Callable]:
    return [
        check_scorer_metrics,
        check_scorer_cache,
        check_scorer_metric_subsets,
        check_scorer_refusals,
        check_scorer_deterministic,
        check_scorer_window_errors,
    ]


def check_scorer(scorer: str | type | Callable[[], Scorer], params: dict | None = None) -> None:
    """Run every scorer check.

    Parameters
    ----------
    scorer : str, Scorer subclass or callable
        A registered scorer name or a scorer class: each check builds it from
        :func:`scorer_sections` (a tiny transformer on :func:`signal_dataset`, 1 training
        epoch) with :func:`placement.scorers.kinds.build_scorer`, in :func:`scorer_runtime`.
        Or a factory that returns a fresh scorer over a pool of at least 3 sites (then
        ``params`` must be empty).
    params : dict, optional
        The scorer's options (for ``retrain``, ``{"epochs": 1}`` keeps it quick).
    """
    for check in scorer_checks():
        check(scorer, params)


def scorer_sections() -> dict[str, Any]:
    """What a registered scorer is built from in the checks: :func:`signal_dataset`'s windows
    as ``train`` and ``val``, and a ``surrogate`` section of a tiny transformer trained for one
    epoch (the other sections their defaults)."""
    w = signal_dataset(n=30, t=12).windows(12, 12)
    surrogate = SurrogateConfig(
        "transformer", network={"d_model": 16, "layers": 1, "heads": 2, "ff": 32},
        train={"epochs": 1, "batch_size": 16},
    )  # fmt: skip
    return {"train": w, "val": w, "surrogate": surrogate}


def scorer_runtime() -> Runtime:
    """The runtime the checks build scorers in: the CPU, no cache, no bars, seed 0."""
    return ComputeConfig(device="cpu", cache_dir="", progress=False).resolve(seed=0)


def scorer_setup():
    """The earlier contract's :class:`~placement.scorers.setup.ScorerSetup` over
    :func:`scorer_sections` (deprecated: making one warns)."""
    from placement.scorers.setup import ScorerSetup

    s = scorer_sections()
    compute = ComputeConfig(device="cpu", cache_dir="", progress=False)
    return ScorerSetup(s["train"], s["val"], surrogate=s["surrogate"], compute=compute)


def _scorer_factory(scorer, params: dict | None) -> Callable[[], Scorer]:
    """A fresh-scorer factory from a name, a class or a factory (see :func:`check_scorer`)."""
    from placement.scorers.kinds import build_scorer

    if isinstance(scorer, str):
        scorer = registry.load("scorer", scorer)
    if isinstance(scorer, type):
        cls, options = scorer, dict(params or {})

        def make() -> Scorer:
            s = scorer_sections()
            with runtime.using(scorer_runtime()):
                return build_scorer(cls, s.pop("train"), s.pop("val"), **s, **options)

        return make
    if params:
        raise TypeError("params are for a scorer name or class; a factory takes none")
    return scorer


# -- executors -------------------------------------------------------------------------------


def _square(x: int) -> int:
    return x * x


def _fail(x: int) -> int:
    raise ValueError(f"job {x} failed")


def check_executor_describes_itself(spec: str, params: dict | None = None) -> None:
    """The spec builds an :class:`~placement.executors.Executor` whose ``name`` is the
    spec's name, with a ``usage`` form and a boolean ``remote``."""
    from placement.executors import Executor, executor_for

    ex = executor_for(spec)
    assert isinstance(ex, Executor), f"{spec}: {type(ex).__name__} is not an Executor"
    assert ex.name == spec.partition(":")[0], f"{spec}: name is {ex.name!r}"
    assert isinstance(ex.usage, str) and ex.usage, f"{spec}: no usage form"
    assert isinstance(ex.remote, bool), f"{spec}: remote must be a bool"


def check_executor_keeps_the_jobs_order(spec: str, params: dict | None = None) -> None:
    """Every job runs, equal jobs each once, and results come back in the jobs' order."""
    from placement.executors import run_jobs

    jobs = [(3,), (1,), (2,), (2,), (0,)]
    got = list(run_jobs(_square, jobs, executor=spec, n_jobs=2))
    assert got == [9, 1, 4, 4, 0], f"{spec}: results {got} for jobs {jobs}"
    assert list(run_jobs(_square, [], executor=spec)) == []


def check_executor_raises_a_jobs_error(spec: str, params: dict | None = None) -> None:
    """A job's exception reaches the caller (it is never swallowed into a missing result)."""
    from placement.executors import run_jobs

    try:
        list(run_jobs(_fail, [(1,), (2,)], executor=spec))
    except Exception as exc:  # engines wrap it in their own kinds; the text survives
        assert "failed" in str(exc) or "failed" in repr(exc.__cause__), exc
    else:
        raise AssertionError(f"{spec}: a failing job's error did not reach the caller")


def executor_checks() -> list[Callable]:
    return [
        check_executor_describes_itself,
        check_executor_keeps_the_jobs_order,
        check_executor_raises_a_jobs_error,
    ]


def check_executor_plugin(spec: str, params: dict | None = None) -> None:
    """Run every executor check on the executor ``spec`` names (``"local"``,
    ``"dask://HOST:PORT"`` of a running scheduler, or a plug-in's ``"NAME:TARGET"``)."""
    for check in executor_checks():
        check(spec, params)


# -- objectives ------------------------------------------------------------------------------


def check_objective_describes_itself(name: str, params: dict | None = None) -> None:
    """Registered under its own ``name`` (the registry refuses another), an
    :class:`~placement.scorers.objectives.Objective` with a summary and a boolean ``drops``."""
    from placement.scorers.objectives import Objective

    cls = registry.load("objective", name)
    assert isinstance(cls, type) and issubclass(cls, Objective), f"{name}: not an Objective"
    assert cls.summary.strip(), f"{name}: no summary (imuopt select --help shows it)"
    assert isinstance(cls.drops, bool), f"{name}: drops must be True or False"


def check_objective_gives_per_window_values(name: str, params: dict | None = None) -> None:
    """``per_window`` gives one finite value per window, the same for the same errors, and
    the masked scorer searches on it: its objective is those values' mean."""
    from placement.scorers import objectives

    objective = objectives.load(name)
    rng = np.random.default_rng(0)
    whole = rng.gamma(2.0, 5.0, 40)
    dropped = [whole + rng.gamma(1.0, 3.0, 40) for _ in range(3)] if objective.drops else []
    values = np.asarray(objective.per_window(whole, dropped), dtype=np.float64)
    assert values.shape == whole.shape and np.isfinite(values).all(), f"{name}: {values.shape}"
    again = objective.per_window(whole.copy(), [d.copy() for d in dropped])
    assert np.array_equal(values, again), f"{name}: per_window differs on the same errors"
    oracle = oracle_scorer()
    scorer = MaskedScorer(oracle.model, oracle.windows, objective=f"{name}:loc_rot_err")
    c = Candidate.from_sites(scorer.pool, scorer.pool.names[:3])
    mean = float(scorer.per_window([c])[0][scorer.objective].mean(dtype=np.float64))
    got = scorer.score_one(c)[scorer.objective]
    assert math.isclose(got, mean, rel_tol=1e-9), f"{name}: {got} is not its per-window mean"


def objective_checks() -> list[Callable]:
    return [check_objective_describes_itself, check_objective_gives_per_window_values]


def check_objective_plugin(name: str, params: dict | None = None) -> None:
    """Run every objective check on the registered robust objective ``name``."""
    for check in objective_checks():
        check(name, params)


# -- pytest ----------------------------------------------------------------------------------

_CHECKS = {
    "strategy": strategy_checks,
    "surrogate": surrogate_checks,
    "scorer": scorer_checks,
    "executor": executor_checks,
    "objective": objective_checks,
}


def parametrize_with_checks(kind: str, names: Iterable[str] | None = None):
    """A ``pytest.mark.parametrize("name, check", ...)`` over every (plug-in, check) pair of
    ``kind`` (``"strategy"``, ``"surrogate"``, ``"scorer"``, ``"executor"``,
    ``"objective"``); all
    registered plug-ins by default (executors: give the specs to check, such as ``local``).
    Exporters have theirs in :mod:`placement.deploy.checks`.  Test ids read
    ``ablation-check_strategy_budget``.

    Every check of every kind is called the same way, ``check(name, params)``: ``name`` a
    registered name (or the plug-in's class, or for scorers a factory), ``params`` the
    plug-in's own parameters (``None`` for the defaults)."""
    import pytest

    if names is None:  # the other executors need a target (a scheduler, a folder)
        names = ["local"] if kind == "executor" else registry.names(kind)
    names = list(names)
    checks = _CHECKS[kind]()
    pairs = [(n, c) for n in names for c in checks]
    return pytest.mark.parametrize(
        "name, check", pairs, ids=[f"{n}-{c.__name__}" for n, c in pairs]
    )
