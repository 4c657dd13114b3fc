"""Screening: rank a wide step's candidates on a seeded subset of the validation windows, and
score only the most promising on all of them.

A greedy step over a pool of N sites tries N candidates; on the subset each costs
``n_windows / len(windows)`` of a full evaluation.  The ``keep`` best by the subset go on to
the full scorer, and only full scores decide, so screening can change the result only when the
subset's ranking misses the true best by more than ``keep`` places.  Each subset mean comes
with its standard error (std of the per-window objective / sqrt(n_windows)), reported in the
search result so that a user can see how sharp the screen was.

The last step of a search, whose candidates are k-site placements, sends at least
:data:`FINAL_KEEP` of them to the full scorer: the near-best analysis compares the search's
choice with the placements it scored on every window, so a screened search leaves it as many
runners-up as an exact one.  ``screen="auto"`` screens on a quarter of the windows where the
scorer can and holds at least :data:`AUTO_MIN_WINDOWS` of them, and not at all otherwise.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from placement.core.candidates import Candidate
from placement.core.errors import IncompatibleError, InputError
from strategies.base import SearchContext, check_positive_int

#: candidates of a search's last step (k-site placements) scored on every window, at least
FINAL_KEEP = 18
#: ``screen="auto"``: a quarter (1 / AUTO_SHARE) of the windows, where there are this many
AUTO_MIN_WINDOWS, AUTO_SHARE = 256, 4


def check_screen_params(screen: int | str | None, keep: int) -> None:
    """Validate a strategy's ``screen`` (windows, ``"auto"``, or ``None`` for no screening)
    and ``screen_keep``."""
    if (
        screen is not None
        and screen != "auto"
        and (isinstance(screen, bool) or not isinstance(screen, int) or screen < 2)
    ):
        raise InputError(f"screen must be a number of windows >= 2, 'auto' or None; got {screen!r}")
    check_positive_int(keep, "screen_keep")


def resolve_screen(ctx: SearchContext, screen: int | str | None) -> int | None:
    """The windows a search screens on: ``screen`` itself, or for ``"auto"`` a quarter of the
    scorer's windows where it can score a subset and holds :data:`AUTO_MIN_WINDOWS` or more
    (else ``None``: no screening)."""
    if screen != "auto":
        return screen
    windows = getattr(ctx.scorer, "windows", None)
    if not callable(getattr(ctx.scorer, "subset", None)) or windows is None:
        return None
    return len(windows) // AUTO_SHARE if len(windows) >= AUTO_MIN_WINDOWS else None


def screened_objective(ctx: SearchContext, screen: int | str | None, keep: int):
    """``(Screen or None, objective)``: the step objective a greedy search calls, screened
    when ``screen`` asks (:func:`resolve_screen`)."""
    screen = resolve_screen(ctx, screen)
    if not screen:
        return None, ctx.objective
    s = Screen(ctx, screen, keep)
    return s, s.objective


class Screen:
    """Screen candidates on a subset scorer before the full one.

    Parameters
    ----------
    ctx : SearchContext
        Its scorer must offer ``subset(n_windows, seed)`` (the masked scorer does).
    n_windows : int
        Validation windows in the seeded subset (at least 2).
    keep : int
        Candidates of each step rescored on the full scorer.
    """

    def __init__(self, ctx: SearchContext, n_windows: int, keep: int = 3):
        check_screen_params(n_windows, keep)
        subset = getattr(ctx.scorer, "subset", None)
        if not callable(subset):
            raise IncompatibleError(
                f"screening needs a scorer that can score a subset of its windows (the masked "
                f"scorer); {type(ctx.scorer).__name__} cannot: drop screen="
            )
        self.ctx, self.keep = ctx, keep
        self.scorer = subset(n_windows, seed=ctx.seed)
        self.n_windows = len(self.scorer.windows)
        self._se: list[float] = []
        self._steps = 0
        self._missed = 0  # steps where the full scores' best was not the subset's best

    def objective(self, candidates: Sequence[Candidate]) -> list[float]:
        """Full-scorer objective for the ``keep`` candidates best on the subset, ``inf`` for
        the others (so a ``min`` over the result never picks an unverified one)."""
        candidates = list(candidates)
        keep = self.keep
        if candidates and len(candidates[0]) == self.ctx.k:  # the last step: k-site placements
            keep = max(keep, FINAL_KEEP)
        if len(candidates) <= keep or self.scorer is self.ctx.scorer:
            return self.ctx.objective(candidates)
        objective = self.scorer.objective
        rows = self.scorer.per_window(candidates, metrics=(objective,))  # the rank needs no more
        means = [float(np.mean(r[objective], dtype=np.float64)) for r in rows]
        self._se += [float(np.std(r[objective], ddof=1)) / math.sqrt(self.n_windows) for r in rows]
        self.scorer.cost.evaluations += len(candidates)
        best = list(np.argsort(means, kind="stable")[:keep])
        full = self.ctx.objective([candidates[i] for i in best])
        self._steps += 1
        self._missed += int(int(np.argmin(full)) != 0)
        out = [math.inf] * len(candidates)
        for i, v in zip(best, full):
            out[i] = v
        return out

    def report(self) -> dict[str, float]:
        """What the screen did: windows, subset evaluations, the median standard error of a
        subset mean (objective units), and the steps where the subset's best lost on the full
        windows."""
        return {
            "windows": self.n_windows,
            "keep": self.keep,
            "subset_evaluations": int(self.scorer.cost.evaluations),
            "median_se": float(np.median(self._se)) if self._se else float("nan"),
            "steps": self._steps,
            "steps_reordered": self._missed,
        }
