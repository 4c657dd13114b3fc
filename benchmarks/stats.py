"""Statistics for the harness: confidence intervals and rank correlations."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy import stats

from placement.evaluation.stats import paired_difference


def mean_ci(values: Sequence[float], level: float = 0.95) -> tuple[float, float, int]:
    """Mean and half-width of the Student-t confidence interval of the mean.

    Returns ``(mean, half_width, n)``; the half-width is NaN for fewer than two values.
    """
    x = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    n = len(x)
    if n == 0:
        return math.nan, math.nan, 0
    if n == 1:
        return float(x[0]), math.nan, 1
    half = stats.t.ppf(0.5 + level / 2, n - 1) * x.std(ddof=1) / math.sqrt(n)
    return float(x.mean()), float(half), n


def rank_correlations(a: Sequence[float], b: Sequence[float]) -> dict[str, float]:
    """Spearman's rho and Kendall's tau between two scorings of the same candidates."""
    rho = stats.spearmanr(a, b).statistic
    tau = stats.kendalltau(a, b).statistic
    return {"spearman": float(rho), "kendall": float(tau), "n": len(a)}


def fmt_ci(mean: float, half: float, digits: int = 2) -> str:
    if math.isnan(mean):
        return "–"
    if math.isnan(half):
        return f"{mean:.{digits}f}"
    return f"{mean:.{digits}f} ± {half:.{digits}f}"


def paired(errors: dict, a: tuple, b: tuple, metric: str = "loc_rot_err"):
    """:func:`placement.evaluation.stats.paired_difference` of placement ``a`` minus ``b`` over the
    seeds both were retrained with, or ``None`` without per-window errors for both."""
    ea, eb = errors.get(a, {}), errors.get(b, {})
    seeds = sorted(set(ea) & set(eb))
    if not seeds or metric not in ea[seeds[0]]:
        return None
    return paired_difference(
        np.stack([ea[s][metric] for s in seeds]),
        np.stack([eb[s][metric] for s in seeds]),
        ea[seeds[0]]["sequence"],
    )


def fmt_paired(c) -> str:
    if c is None:
        return "–"
    if c.low == c.high == 0:
        return "0 (itself)"
    mark = "" if c.significant else " (n.s.)"
    if not c.bounded:  # too few sequences for the interval's level
        return f"{c.mean:+.2f} [unbounded: {c.n_sequences} sequences] p={c.p_value:.2g}{mark}"
    return f"{c.mean:+.2f} [{c.low:+.2f}, {c.high:+.2f}] p={c.p_value:.2g}{mark}"
