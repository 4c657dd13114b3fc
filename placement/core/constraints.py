"""Placement constraints: required and forbidden sites, groups with counts, site costs."""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from numbers import Real

from placement.core.candidates import Candidate
from placement.core.errors import InputError
from placement.core.sites import SitePool

_KEYS = ("required", "forbidden", "groups", "site_cost", "max_cost")
_GROUP_KEYS = ("name", "sites", "min", "max")


def _site_names(value, what: str) -> frozenset[str]:
    """A set of site names from a name or an iterable of names (a bare string is one site)."""
    if isinstance(value, str):
        return frozenset([value])
    if not isinstance(value, Iterable) or isinstance(value, Mapping):
        raise InputError(f"{what} must be a site name or a list of site names; got {value!r}")
    names = list(value)
    if not all(isinstance(n, str) for n in names):
        raise InputError(f"{what} must hold site names (strings); got {names!r}")
    return frozenset(names)


def _number(value, what: str, *, minimum: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, Real) or not math.isfinite(value):
        raise InputError(f"{what} must be a finite number; got {value!r}")
    if minimum is not None and value < minimum:
        raise InputError(f"{what} must be >= {minimum:g}; got {value!r}")
    return float(value)


def _count(value, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise InputError(f"{what} must be a non-negative integer; got {value!r}")
    return value


@dataclass(frozen=True)
class Group:
    """A named set of sites of which a placement holds between ``min`` and ``max``.

    Raises
    ------
    InputError
        For an empty or non-string name, no sites, or counts that are not
        ``0 <= min <= max``.
    """

    name: str
    sites: frozenset[str]
    min: int = 0
    max: int | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise InputError(f"every group needs a name (a non-empty string); got {self.name!r}")
        object.__setattr__(self, "sites", _site_names(self.sites, f"group {self.name!r} sites"))
        if not self.sites:
            raise InputError(f"group {self.name!r} has no sites")
        _count(self.min, f"group {self.name!r} min")
        if self.max is not None:
            _count(self.max, f"group {self.name!r} max")
            if self.min > self.max:
                raise InputError(
                    f"group {self.name!r} asks for min={self.min} > max={self.max} sites"
                )


@dataclass(frozen=True)
class Constraints:
    """What every strategy must honour.

    Parameters
    ----------
    required : iterable of str
        Sites every placement contains.
    forbidden : iterable of str
        Sites no placement contains.
    groups : iterable of Group
        E.g. ``Group("legs", {...}, min=1)`` for "at least one sensor per leg".
    site_cost : mapping of str to float
        Cost of a sensor at each site (1.0 where absent).
    max_cost : float or None
        Upper bound on the total cost of a placement.
    """

    required: frozenset[str] = frozenset()
    forbidden: frozenset[str] = frozenset()
    groups: tuple[Group, ...] = ()
    site_cost: Mapping[str, float] = field(default_factory=dict)
    max_cost: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "required", _site_names(self.required, "required"))
        object.__setattr__(self, "forbidden", _site_names(self.forbidden, "forbidden"))
        groups = tuple(self.groups)
        if not all(isinstance(g, Group) for g in groups):
            raise InputError("groups must be Group objects (or dicts in Constraints.from_dict)")
        object.__setattr__(self, "groups", groups)
        if not isinstance(self.site_cost, Mapping):
            raise InputError(f"site_cost must map site names to numbers; got {self.site_cost!r}")
        costs = {
            str(k): _number(v, f"site_cost of {k!r}", minimum=0.0)
            for k, v in self.site_cost.items()
        }
        object.__setattr__(self, "site_cost", costs)
        if self.max_cost is not None:
            object.__setattr__(self, "max_cost", _number(self.max_cost, "max_cost", minimum=0.0))
        clash = self.required & self.forbidden
        if clash:
            raise InputError(f"sites both required and forbidden: {sorted(clash)}")

    def __hash__(self) -> int:
        # site_cost is a dict: hash its items so equal constraints hash alike
        return hash(
            (
                self.required,
                self.forbidden,
                self.groups,
                tuple(sorted(self.site_cost.items())),
                self.max_cost,
            )
        )

    @property
    def is_empty(self) -> bool:
        return not (self.required or self.forbidden or self.groups or self.max_cost is not None)

    def cost(self, sites: Iterable[str]) -> float:
        return float(sum(self.site_cost.get(s, 1.0) for s in sites))

    def check_names(self, pool: SitePool) -> None:
        """Raise a clear error for any site name the pool does not hold."""
        names = set(self.required) | set(self.forbidden) | set(self.site_cost)
        for g in self.groups:
            names |= g.sites
        for n in sorted(names):
            pool.index(n)

    def violations(self, candidate: Candidate) -> list[str]:
        """Human-readable reasons why ``candidate`` breaks the constraints (empty if none)."""
        members = candidate.members
        out = []
        if missing := self.required - members:
            out.append(f"missing required sites {sorted(missing)}")
        if banned := self.forbidden & members:
            out.append(f"holds forbidden sites {sorted(banned)}")
        for g in self.groups:
            n = len(g.sites & members)
            if n < g.min or (g.max is not None and n > g.max):
                out.append(f"group {g.name!r} holds {n} sites, allowed {g.min}..{g.max}")
        if self.max_cost is not None and self.cost(members) > self.max_cost + 1e-9:
            out.append(f"total cost {self.cost(members):g} exceeds {self.max_cost:g}")
        return out

    def satisfied(self, candidate: Candidate) -> bool:
        return not self.violations(candidate)

    def swaps(
        self, candidate: Candidate, outs: Iterable[str], ins: Iterable[str]
    ) -> Iterator[Candidate]:
        """The feasible single swaps of ``candidate``: each non-required site of ``outs`` out,
        each non-member of ``ins`` in, in that order (outs outer).  Exchange searches (the swap
        refinement, the Optuna sampler and repair) all enumerate neighbours through this."""
        ins = [s for s in ins if s not in candidate.members]
        for out in outs:
            if out in self.required or out not in candidate.members:
                continue
            for inn in ins:
                alt = candidate.remove(out).add(inn)
                if self.satisfied(alt):
                    yield alt

    def allowed(self, pool: SitePool) -> tuple[str, ...]:
        """Pool sites not forbidden, in pool order."""
        return tuple(n for n in pool.names if n not in self.forbidden)

    def completable(self, partial: Candidate, k: int, allowed: Iterable[str] | None = None) -> bool:
        """Whether ``partial`` can be grown to a feasible k-site placement (from ``allowed``).

        A greedy completion (fill group minimums with the cheapest eligible sites, then the
        cheapest remaining) decides; it is exact without overlapping groups.
        """
        return self.complete(partial, k, partial.pool.names, allowed) is not None

    def complete(
        self,
        partial: Candidate,
        k: int,
        preference: Sequence[str],
        allowed: Iterable[str] | None = None,
    ) -> Candidate | None:
        """Grow ``partial`` to k sites, taking sites in ``preference`` order where feasible.

        Parameters
        ----------
        partial : Candidate
            Sites already chosen.
        k : int
        preference : sequence of str
            Most wanted first; pool sites not listed come after, in pool order.
        allowed : iterable of str, optional
            Only these sites may be added (all non-forbidden pool sites by default).

        Returns
        -------
        Candidate or None
            ``None`` when no feasible completion is found.
        """
        pool = partial.pool
        usable = set(pool.names) - self.forbidden
        if allowed is not None:
            usable &= set(allowed) | partial.members
        if len(partial) > k or self.forbidden & partial.members:
            return None
        if not self.required <= usable | partial.members:
            return None
        for g in self.groups:
            if g.max is not None and len(g.sites & partial.members) > g.max:
                return None
        order = [s for s in preference if s in usable]
        order += [s for s in pool.names if s in usable and s not in set(order)]
        current = partial
        for req in sorted(self.required - current.members):
            current = current.add(req)
        if len(current) > k:
            return None
        while len(current) < k:
            for site in order:
                if site in current.members:
                    continue
                trial = current.add(site)
                if self._can_finish(trial, k, usable):
                    current = trial
                    break
            else:
                return None
        return current if self.satisfied(current) else None

    def _can_finish(self, partial: Candidate, k: int, usable: set[str]) -> bool:
        members = set(partial.members)
        if len(members) > k:
            return False
        for g in self.groups:
            if g.max is not None and len(g.sites & members) > g.max:
                return False
        free = [s for s in partial.pool.names if s not in members and s in usable]
        free.sort(key=lambda s: self.site_cost.get(s, 1.0))
        # satisfy each group's minimum with its cheapest eligible sites
        for g in self.groups:
            need = g.min - len(g.sites & members)
            for s in [s for s in free if s in g.sites and s not in members][: max(need, 0)]:
                members.add(s)
            if len(g.sites & members) < g.min:
                return False
        if len(members) > k:
            return False
        for s in free:
            if len(members) >= k:
                break
            if s in members or any(
                g.max is not None and s in g.sites and len(g.sites & members) >= g.max
                for g in self.groups
            ):
                continue
            members.add(s)
        if len(members) < k:
            return False
        return self.max_cost is None or self.cost(members) <= self.max_cost + 1e-9

    def check_feasible(self, pool: SitePool, k: int) -> None:
        """Raise ``ValueError`` naming the problem when no k-site placement can satisfy these."""
        self.check_names(pool)
        if len(self.required) > k:
            raise InputError(
                f"{len(self.required)} required sites do not fit in k={k}; raise k or drop "
                f"some of {sorted(self.required)}"
            )
        if len(self.allowed(pool)) < k:
            raise InputError(
                f"only {len(self.allowed(pool))} sites are not forbidden, fewer than k={k}"
            )
        if not self.completable(Candidate(pool, self.required), k):
            raise InputError(
                f"no placement of k={k} sites satisfies the constraints ({self.describe()}); "
                f"relax a group count, the cost budget or k"
            )

    def describe(self) -> str:
        parts = []
        if self.required:
            parts.append(f"required={sorted(self.required)}")
        if self.forbidden:
            parts.append(f"forbidden={sorted(self.forbidden)}")
        parts += [f"group {g.name} in {g.min}..{g.max}" for g in self.groups]
        if self.max_cost is not None:
            parts.append(f"max_cost={self.max_cost:g}")
        return ", ".join(parts) or "none"

    def to_dict(self) -> dict:
        return {
            "required": sorted(self.required),
            "forbidden": sorted(self.forbidden),
            "groups": [
                {"name": g.name, "sites": sorted(g.sites), "min": g.min, "max": g.max}
                for g in self.groups
            ],
            "site_cost": dict(self.site_cost),
            "max_cost": self.max_cost,
        }

    @classmethod
    def from_dict(cls, d: Mapping | None) -> Constraints:
        """From ``{"required": [...], "forbidden": [...], "groups": [{"name", "sites", "min",
        "max"}], "site_cost": {site: cost}, "max_cost": x}`` (every key optional).

        Raises
        ------
        InputError
            For anything but a mapping, unknown keys, and values of the wrong kind.
        """
        if d is None:
            return cls()
        if not isinstance(d, Mapping):
            raise InputError(
                f"constraints must be a JSON object with keys {', '.join(_KEYS)}; got "
                f"{type(d).__name__} {d!r}"
            )
        unknown = sorted(set(d) - set(_KEYS))
        if unknown:
            raise InputError(f"unknown constraint keys {unknown}; known: {', '.join(_KEYS)}")
        raw_groups = d.get("groups") or ()
        if isinstance(raw_groups, Mapping) or not isinstance(raw_groups, Sequence):
            raise InputError("constraints 'groups' must be a list of group objects")
        groups = []
        for g in raw_groups:
            if not isinstance(g, Mapping):
                raise InputError(f"each group must be an object with {_GROUP_KEYS}; got {g!r}")
            bad = sorted(set(g) - set(_GROUP_KEYS))
            if bad:
                raise InputError(f"unknown group keys {bad}; known: {', '.join(_GROUP_KEYS)}")
            if "name" not in g:
                raise InputError(f"group {dict(g)} has no 'name'; name every group")
            groups.append(Group(g["name"], g.get("sites", ()), g.get("min", 0), g.get("max")))
        return cls(
            d.get("required") or (),
            d.get("forbidden") or (),
            tuple(groups),
            d.get("site_cost") or {},
            d.get("max_cost"),
        )


def feasible_subsets(pool: SitePool, k: int, constraints: Constraints):
    """Iterate over every feasible k-subset (pool order), for small pools."""
    allowed = constraints.allowed(pool)
    for combo in itertools.combinations(allowed, k):
        cand = Candidate(pool, frozenset(combo))
        if constraints.satisfied(cand):
            yield cand
