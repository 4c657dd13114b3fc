"""Candidates: immutable sets of sites drawn from a pool."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from placement.core.sites import SitePool


@dataclass(frozen=True)
class Candidate:
    """An immutable set of sites from a pool; hashable, so scores can be cached by it.

    Parameters
    ----------
    pool : SitePool
        The pool the sites come from (fixes the mask layout).
    members : frozenset of str
        Site names, a subset of ``pool.names``.
    """

    pool: SitePool
    members: frozenset[str]

    def __post_init__(self) -> None:
        unknown = set(self.members) - set(self.pool.names)
        if unknown:
            for name in unknown:
                self.pool.index(name)  # raises with suggestions

    @classmethod
    def from_sites(cls, pool: SitePool, sites: str | Iterable[str | int]) -> Candidate:
        """From names, indices or a preset name."""
        return cls(pool, frozenset(pool.resolve(sites)))

    @classmethod
    def from_mask(cls, pool: SitePool, mask: np.ndarray) -> Candidate:
        """From a boolean mask of shape (len(pool),)."""
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != (len(pool),):
            raise ValueError(f"mask must have shape ({len(pool)},); got {mask.shape}")
        return cls(pool, frozenset(n for n, m in zip(pool.names, mask) if m))

    @property
    def sites(self) -> tuple[str, ...]:
        """Member names in pool order."""
        return tuple(n for n in self.pool.names if n in self.members)

    @property
    def mask(self) -> np.ndarray:
        """Boolean mask over the pool, shape (len(pool),)."""
        return np.array([n in self.members for n in self.pool.names])

    def __len__(self) -> int:
        return len(self.members)

    def __contains__(self, site: object) -> bool:
        return site in self.members

    def add(self, site: str) -> Candidate:
        """A new candidate with ``site`` added (an unknown name raises ``KeyError``)."""
        return Candidate(self.pool, self.members | {self.pool.names[self.pool.index(site)]})

    def remove(self, site: str) -> Candidate:
        """A new candidate without ``site``; an unknown name, or a pool site that is not a
        member, raises ``KeyError`` (a silent no-op would hide a typo)."""
        name = self.pool.names[self.pool.index(site)]
        if name not in self.members:
            raise KeyError(f"site {name!r} is not in {list(self.sites)}")
        return Candidate(self.pool, self.members - {name})

    def __repr__(self) -> str:
        return f"Candidate({list(self.sites)})"
