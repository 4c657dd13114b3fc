"""Paired comparison of two placements evaluated on the same test windows and seeds.

Why paired: two placements retrained with the same seeds and scored on the same windows share
most of their error (hard windows are hard for both), so the interval of their *difference* is
far narrower than the difference of two independent intervals.  Why clustered: windows cut
from one sequence are not independent, so resampling and the test work on sequences
(subject/activity), never on windows.

One procedure gives the p-value, the interval and the verdict of a paired comparison:

* The p-value is a sign-flip permutation test on the per-sequence mean differences (each
  sequence's difference, averaged over seeds, keeps or flips its sign; exact enumeration up to
  2^16 sign patterns, the same random flips beyond): under "no difference" every sign is
  equally likely.
* The interval is that test inverted: every shift ``δ`` for which the test of
  ``difference - δ`` does not reject at ``1 - level``.  For one sign pattern, "as extreme as
  observed" is a concave quadratic inequality in ``δ`` that holds at the observed mean, so it
  holds on an interval around it; the p-value of a shift is the share of patterns whose
  interval covers it, which falls monotonically away from the mean, and the endpoints are
  order statistics of the patterns' endpoints (computed exactly, no search).
* The verdict reads the interval.  The interval excludes 0 exactly when ``p <= 1 - level``,
  so "the interval holds 0" and "p > 0.05" always agree.

With few sequences the test cannot reject (five sequences: the smallest two-sided p-value
is 2/32 = 0.0625); then no shift is rejected either, the interval is the whole line
(:attr:`PairedComparison.bounded` is false, its ends are ``None`` in JSON) and the verdict
says how many sequences that level needs (:func:`min_sequences`: 6 at 95 %).  A difference whose
interval holds 0 is not a result: :meth:`PairedComparison.verdict` says so.
:func:`mean_interval` (one placement's mean error, no comparison) bootstraps sequences and
seeds.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from placement.core.errors import InputError

__all__ = ["PairedComparison", "mean_interval", "min_sequences", "paired_difference"]


@dataclass(frozen=True)
class PairedComparison:
    """``a - b`` for one metric (negative: ``a`` has the lower error).

    Attributes
    ----------
    mean : float
        Mean difference over windows and seeds.
    low, high : float
        Confidence interval of the mean difference: the sign-flip test inverted.
    p_value : float
        Two-sided sign-flip permutation test over sequences (``<= 1 - level`` exactly when
        the interval excludes 0).
    level : float
        Confidence level of the interval.
    n_sequences, n_seeds, n_windows : int
    """

    mean: float
    low: float
    high: float
    p_value: float
    level: float
    n_sequences: int
    n_seeds: int
    n_windows: int

    @property
    def half_width(self) -> float:
        return (self.high - self.low) / 2

    @property
    def significant(self) -> bool:
        """Whether the interval excludes zero."""
        return self.low > 0 or self.high < 0

    @property
    def bounded(self) -> bool:
        """Whether the interval is finite: with too few sequences the test cannot reject at
        this level for any shift (five sequences at 95 %), and the interval is the whole
        line."""
        return bool(np.isfinite(self.low) and np.isfinite(self.high))

    def to_dict(self) -> dict:
        """Plain JSON values: an unbounded end is ``None``."""
        d = {**asdict(self), "significant": self.significant}
        for end in ("low", "high"):
            if not np.isfinite(d[end]):
                d[end] = None
        return d

    @classmethod
    def from_dict(cls, d: dict) -> PairedComparison:
        """The inverse of :meth:`to_dict` (derived keys are ignored)."""
        values = {k: d[k] for k in cls.__dataclass_fields__}
        values["low"] = -np.inf if values["low"] is None else values["low"]
        values["high"] = np.inf if values["high"] is None else values["high"]
        return cls(**values)

    def verdict(self, name_a: str, name_b: str, unit: str = "") -> str:
        """One line, e.g. ``"winner beats dip6 by 1.80° (95% CI 1.20° to 2.40°, p = 0.003)"``,
        or that the data show no difference (the interval holds 0)."""
        level, p = f"{self.level:.0%} CI", f"p = {self.p_value:.3g}"
        if not self.bounded:
            need = min_sequences(self.level)
            return (
                f"no difference shown between {name_a} and {name_b}: {name_a} - {name_b} = "
                f"{self.mean:+.2f}{unit} ({self.n_sequences} test sequences are too few for a "
                f"{level}: it needs {need}; {p})"
            )
        if self.high < 0:
            ci = f"{level} {-self.high:.2f}{unit} to {-self.low:.2f}{unit}"
            return f"{name_a} beats {name_b} by {-self.mean:.2f}{unit} ({ci}, {p})"
        ci = f"{level} {self.low:.2f}{unit} to {self.high:.2f}{unit}"
        if self.low > 0:
            return f"{name_a} is worse than {name_b} by {self.mean:.2f}{unit} ({ci}, {p})"
        return (
            f"no difference shown between {name_a} and {name_b}: {name_a} - {name_b} = "
            f"{self.mean:+.2f}{unit} ({ci} holds 0, {p})"
        )


def min_sequences(level: float = 0.95) -> int:
    """The fewest sequences whose sign-flip test can reject at ``1 - level`` (the smallest
    two-sided p-value of S sequences is 2 / 2^S), so that the interval is bounded."""
    return int(np.ceil(np.log2(2.0 / (1.0 - level)) - 1e-12))


def _as_2d(x, name: str) -> np.ndarray:
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[None]
    if arr.ndim != 2:
        raise InputError(f"{name} must be (seeds, windows) per-window errors; got {arr.shape}")
    if not np.isfinite(arr).all():
        raise InputError(f"{name} holds NaN or inf errors")
    return arr


def paired_difference(
    a: Sequence[Sequence[float]] | np.ndarray,
    b: Sequence[Sequence[float]] | np.ndarray,
    sequences: Sequence[str] | np.ndarray | None = None,
    *,
    level: float = 0.95,
    n_boot: int = 4000,
    n_flips: int = 20000,
    seed: int = 0,
) -> PairedComparison:
    """Paired difference ``a - b`` of per-window errors with its interval and p-value.

    Parameters
    ----------
    a, b : array, shape (n_seeds, n_windows) or (n_windows,)
        The same windows and seeds for both (a retrained model per seed).
    sequences : array of str, shape (n_windows,), optional
        The sequence each window comes from (see ``Windows.sequences``); every window its own
        sequence when omitted.
    level : float
        Confidence level.
    n_boot : int
        Unused (the interval is the inverted test); kept so existing calls still work.
    n_flips : int
        Random sign flips when exact enumeration (up to 16 sequences) is too large.
    seed : int

    Returns
    -------
    PairedComparison
    """
    a, b = _as_2d(a, "a"), _as_2d(b, "b")
    if a.shape != b.shape:
        raise InputError(
            f"a and b must be paired (same seeds and windows); got {a.shape}, {b.shape}"
        )
    if not 0 < level < 1:
        raise InputError(f"level must be between 0 and 1; got {level}")
    rng = np.random.default_rng(seed)
    diff = a - b
    sums, counts = _sequence_sums(diff, sequences)
    per_seq = sums.sum(0) / (counts * diff.shape[0])  # each sequence's mean difference
    p, low, high = _sign_flip(per_seq, counts, level, n_flips, rng)
    return PairedComparison(
        float(diff.mean()), low, high, p, level, len(counts), diff.shape[0], diff.shape[1]
    )


def _sequence_sums(x: np.ndarray, sequences) -> tuple[np.ndarray, np.ndarray]:
    """Per (seed, sequence) sums of ``x`` (seeds, windows) and windows per sequence, so any
    resample's mean is a ratio of sums."""
    n_seeds, n_windows = x.shape
    labels = np.arange(n_windows).astype(str) if sequences is None else np.asarray(sequences)
    if labels.shape != (n_windows,):
        raise InputError(f"sequences needs one label per window ({n_windows}); got {labels.shape}")
    _, inverse = np.unique(labels, return_inverse=True)
    counts = np.bincount(inverse).astype(float)
    sums = np.zeros((n_seeds, len(counts)))
    for s in range(n_seeds):
        np.add.at(sums[s], inverse, x[s])
    return sums, counts


def _bootstrap(sums, counts, level: float, n_boot: int, rng) -> tuple[float, float]:
    """Percentile interval of the mean, resampling sequences and seeds with replacement."""
    n_seeds, n_seq = sums.shape
    boots = np.empty(n_boot)
    for i in range(n_boot):
        seq = rng.integers(0, n_seq, n_seq)
        sd = rng.integers(0, n_seeds, n_seeds)
        boots[i] = sums[np.ix_(sd, seq)].sum() / (counts[seq].sum() * n_seeds)
    alpha = (1 - level) / 2
    low, high = np.quantile(boots, [alpha, 1 - alpha])
    return float(low), float(high)


def _sign_flip(d: np.ndarray, w: np.ndarray, level: float, n_flips: int, rng):
    """``(p, low, high)``: the two-sided sign-flip test of the ``w``-weighted mean of ``d``
    (one entry per sequence) and its inversion into an interval (module docstring)."""
    n, total = len(d), float(w.sum())
    mean = float(np.dot(w, d)) / total
    if n <= 16:
        signs, extra = np.array(list(itertools.product((1.0, -1.0), repeat=n))), 0
    else:  # the observed pattern counts as one of the permutations, so p is never 0
        signs, extra = rng.choice((1.0, -1.0), size=(n_flips, n)), 1
    lo, hi = _extreme_intervals(signs @ (w * d), signs @ w, total, mean)
    # a shift's p-value: (patterns whose interval covers it + extra) / (patterns + extra)
    scale = np.abs(d).max() if n else 0.0
    tol = 1e-9 * (scale + 1e-300)
    covering = np.count_nonzero((lo <= tol) & (hi >= -tol))
    p = (covering + extra) / (len(signs) + extra)
    alpha = 1 - level
    # the shifts with p > alpha: those covered by at least k patterns' intervals
    k = int(np.floor(alpha * (len(signs) + extra) - extra + 1e-9)) + 1
    k = min(max(k, 1), len(signs))
    low = float(np.sort(lo)[k - 1])
    high = float(np.sort(hi)[::-1][k - 1])
    return float(p), low, high


def _extreme_intervals(a: np.ndarray, b: np.ndarray, total: float, mean: float):
    """For each sign pattern (``a = e·(w d)``, ``b = e·w``), the shifts ``δ`` at which it is
    as extreme as the observed: ``(a - δ b)^2 >= total^2 (mean - δ)^2``.  The left side minus
    the right is a concave quadratic in ``δ`` (``b^2 <= total^2``) that is >= 0 at
    ``δ = mean``, so the set is an interval around ``mean`` (all of the line when all signs
    agree)."""
    qa = b**2 - total**2
    qb = 2.0 * (total**2 * mean - a * b)
    qc = a**2 - (total * mean) ** 2
    lo = np.full(len(a), -np.inf)
    hi = np.full(len(a), np.inf)
    curved = qa < -1e-12 * total**2
    root = np.sqrt(np.maximum(qb[curved] ** 2 - 4.0 * qa[curved] * qc[curved], 0.0))
    r1 = (-qb[curved] + root) / (2.0 * qa[curved])
    r2 = (-qb[curved] - root) / (2.0 * qa[curved])
    lo[curved], hi[curved] = np.minimum(r1, r2), np.maximum(r1, r2)
    return lo, hi


def mean_interval(
    values: np.ndarray,
    sequences: Sequence[str] | None = None,
    *,
    level: float = 0.95,
    n_boot: int = 4000,
    seed: int = 0,
) -> tuple[float, float, float]:
    """Mean of (seeds, windows) errors and its bootstrap interval (the resampling of
    :func:`paired_difference`): ``(mean, low, high)``."""
    v = _as_2d(values, "values")
    sums, counts = _sequence_sums(v, sequences)
    low, high = _bootstrap(sums, counts, level, n_boot, np.random.default_rng(seed))
    return float(v.mean()), low, high
