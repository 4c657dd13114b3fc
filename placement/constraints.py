"""Placement constraints: required and forbidden sites, groups with counts, site costs."""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

from .candidates import Candidate
from .sites import SitePool


@dataclass(frozen=True)
class Group:
    """A named set of sites of which a placement holds between ``min`` and ``max``."""

    name: str
    sites: frozenset[str]
    min: int = 0
    max: int | None = None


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
        object.__setattr__(self, "required", frozenset(self.required))
        object.__setattr__(self, "forbidden", frozenset(self.forbidden))
        object.__setattr__(self, "groups", tuple(self.groups))
        clash = self.required & self.forbidden
        if clash:
            raise ValueError(f"sites both required and forbidden: {sorted(clash)}")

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
            raise ValueError(
                f"{len(self.required)} required sites do not fit in k={k}; raise k or drop "
                f"some of {sorted(self.required)}"
            )
        if len(self.allowed(pool)) < k:
            raise ValueError(
                f"only {len(self.allowed(pool))} sites are not forbidden, fewer than k={k}"
            )
        if not self.completable(Candidate(pool, self.required), k):
            raise ValueError(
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
        if not d:
            return cls()
        groups = tuple(
            Group(g["name"], frozenset(g["sites"]), g.get("min", 0), g.get("max"))
            for g in d.get("groups", ())
        )
        return cls(
            frozenset(d.get("required", ())),
            frozenset(d.get("forbidden", ())),
            groups,
            dict(d.get("site_cost", {})),
            d.get("max_cost"),
        )


def feasible_subsets(pool: SitePool, k: int, constraints: Constraints):
    """Iterate over every feasible k-subset (pool order), for small pools."""
    allowed = constraints.allowed(pool)
    for combo in itertools.combinations(allowed, k):
        cand = Candidate(pool, frozenset(combo))
        if constraints.satisfied(cand):
            yield cand
