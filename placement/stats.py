"""Paired comparison of two placements evaluated on the same test windows and seeds.

Why paired: two placements retrained with the same seeds and scored on the same windows share
most of their error (hard windows are hard for both), so the interval of their *difference* is
far narrower than the difference of two independent intervals.  Why clustered: windows cut
from one sequence are not independent, so resampling and the test work on sequences
(subject/activity), never on windows.

* The interval bootstraps sequences and seeds together (both resampled with replacement,
  ``n_boot`` times) and takes percentiles of the mean difference.
* The p-value is a sign-flip permutation test on the per-sequence mean differences (each
  sequence's difference, averaged over seeds, keeps or flips its sign; exact enumeration up to
  2^16 sign patterns, random flips beyond): under "no difference" every sign is equally likely.

A difference whose interval holds 0 is not a result: :meth:`PairedComparison.verdict` says so.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from placement.core.errors import InputError

__all__ = ["PairedComparison", "paired_difference", "mean_interval"]


@dataclass(frozen=True)
class PairedComparison:
    """``a - b`` for one metric (negative: ``a`` has the lower error).

    Attributes
    ----------
    mean : float
        Mean difference over windows and seeds.
    low, high : float
        Bootstrap confidence interval of the mean difference.
    p_value : float
        Two-sided sign-flip permutation test over sequences.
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
    def indicative(self) -> bool:
        """Whether the interval excludes zero but the sign-flip p-value is above
        ``1 - level``: with few sequences (five: p >= 0.0625) a bootstrap interval is
        optimistic, so this is a hint, not a result."""
        return self.significant and self.p_value > 1 - self.level

    def to_dict(self) -> dict:
        return {**asdict(self), "significant": self.significant}

    @classmethod
    def from_dict(cls, d: dict) -> PairedComparison:
        """The inverse of :meth:`to_dict` (derived keys are ignored)."""
        return cls(**{k: d[k] for k in cls.__dataclass_fields__})

    def verdict(self, name_a: str, name_b: str, unit: str = "") -> str:
        """One line, e.g. ``"winner beats dip6 by 1.80° (95% CI 1.20° to 2.40°, p = 0.003)"``,
        or that the data show no difference (the interval holds 0)."""
        level, p = f"{self.level:.0%} CI", f"p = {self.p_value:.3g}"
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
    n_boot, n_flips : int
        Bootstrap resamples; random sign flips when exact enumeration is too large.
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
    rng = np.random.default_rng(seed)
    diff = a - b
    sums, counts = _sequence_sums(diff, sequences)
    low, high = _bootstrap(sums, counts, level, n_boot, rng)
    per_seq = sums.sum(0) / (counts * diff.shape[0])  # each sequence's mean difference
    p = _sign_flip_p(per_seq, counts, n_flips, rng)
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


def _sign_flip_p(d: np.ndarray, weights: np.ndarray, n_flips: int, rng) -> float:
    """Two-sided p-value of the weighted mean of ``d`` under random sign flips."""
    observed = abs(np.dot(weights, d))
    n = len(d)
    if n <= 16:
        signs = np.array(list(itertools.product((1.0, -1.0), repeat=n)))
    else:
        signs = rng.choice((1.0, -1.0), size=(n_flips, n))
    stats = np.abs(signs @ (weights * d))
    # the observed pattern counts as one of the permutations, so p is never exactly 0
    extreme = np.count_nonzero(stats >= observed - 1e-12)
    if n > 16:
        return float((extreme + 1) / (n_flips + 1))
    return float(extreme / len(signs))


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
