"""A fixed placement (a preset or a list of sites) as a strategy, to score habits beside
searches."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from placement.core.errors import InputError

from .base import SearchContext, SearchResult, Strategy


@dataclass(eq=False, repr=False)
class FixedStrategy(Strategy):
    """Return a given placement.

    Parameters
    ----------
    sites : str or sequence of str
        A preset name (``"dip6"``, ``"imuposer"``, ``"paper_birnn6"``,
        ``"paper_transformer6"``) or site names.
    """

    name = "fixed"
    summary = "a preset or given placement (e.g. DIP-IMU's six), to score beside searches"
    cost_hint = "1 scorer evaluation"
    searches = False

    sites: str | Sequence[str] = "dip6"

    def check_params(self) -> None:
        ok = isinstance(self.sites, str) or (
            isinstance(self.sites, Sequence) and all(isinstance(s, str) for s in self.sites)
        )
        if not ok:
            raise InputError(
                f"sites must be a preset name or a list of site names; got {self.sites!r}"
            )

    def search(self, ctx: SearchContext) -> SearchResult:
        cand = ctx.candidate(ctx.pool.resolve(self.sites))
        if len(cand) != ctx.k:
            raise InputError(
                f"fixed placement {list(cand.sites)} has {len(cand)} sites but k={ctx.k}; "
                f"pass k={len(cand)}"
            )
        if bad := ctx.constraints.violations(cand):
            raise InputError(
                f"fixed placement {list(cand.sites)} breaks the constraints: " + "; ".join(bad)
            )
        return SearchResult(cand)
