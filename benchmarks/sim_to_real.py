"""The harness report's sim-to-real section: how well synthetic test results carry over to a
real test set (dataset entries with ``real_test``, :class:`benchmarks.config.DatasetEntry`).

For every validated placement (retrained per seed) the section gives its synthetic and real
test errors and their **gap ratio** (real over synthetic), and over all placements of an
entry the **rank agreement** (Spearman) of their synthetic and real errors: whether a
placement that is better on synthetic test data is also better on real data.  Intervals
are cluster bootstraps over test sequences (each test set resampled on its own; seeds
averaged per window first) and, for the rank agreement, over placements too, every
placement of a replicate drawing the same sequences (they share the test set).  Entries
that share the real test set are compared on it, paired over the same windows and seeds:
real errors against the first entry and against the entry before, rank agreements against
the entry before; an entry whose synthetic test set adds activities also gets its gap
ratio on the activities every entry shares.  Every placement's real error is also paired
with ``dip6``'s on the same real windows and seeds: whether a placement chosen on synthetic
data beats the habit on real motion.

Targets (issue 11): gap ratio <= 1.5 for all sites, placement rank agreement >= 0.7.

With few real test sequences the sign-flip p-values of paired comparisons have a floor (five
held-out clips: 2 / 2^5 = 0.0625): the paired interval, that test inverted, then holds 0.
"""

from __future__ import annotations

import numpy as np
from scipy import stats

from .stats import fmt_paired, paired

#: The targets the section checks.
GAP_TARGET = 1.5
RANK_TARGET = 0.7
#: The habitual placement every placement is compared with on the real test set.
REFERENCE = "dip6"


def _mean_per_window(by_seed: dict, metric: str) -> tuple[np.ndarray, np.ndarray]:
    seeds = sorted(by_seed)
    errs = np.mean([by_seed[s][metric] for s in seeds], axis=0)
    return errs, np.asarray(by_seed[seeds[0]]["sequence"])


def _activities(seqs: np.ndarray) -> np.ndarray:
    """The activity part of ``subject/activity`` sequence labels."""
    return np.array([q.rpartition("/")[2] for q in seqs])


def shared_activities(errors: dict, entries: list[tuple[str, str]]) -> set[str]:
    """Activities every entry's synthetic test set holds: a gap ratio on these alone compares
    entries whose synthetic test sets differ (one adds harder trials, which lowers its gap
    ratio without any change on real data)."""
    per_entry = []
    for dataset, arch in entries:
        acts = set()
        for (d, a, _, g), by_seed in errors.items():
            if d == dataset and a == arch and g == "all":
                acts |= set(_activities(next(iter(by_seed.values()))["sequence"]))
        per_entry.append(acts)
    return set.intersection(*per_entry) if per_entry else set()


def _restrict(errs: tuple[np.ndarray, np.ndarray], keep: set[str]):
    e, q = errs
    inside = np.isin(_activities(q), sorted(keep))
    return e[inside], q[inside]


def _cluster_sums(tests: list[tuple[np.ndarray, np.ndarray]]):
    """Per-sequence error sums (P, C) and window counts (C,) of P placements tested on the
    same windows, with the sequence names (C,)."""
    seqs = tests[0][1]
    if not all(np.array_equal(q, seqs) for _, q in tests):
        raise ValueError("placements compared by rank must share their test windows")
    names, inverse = np.unique(seqs, return_inverse=True)
    sums = np.stack([np.bincount(inverse, e, minlength=len(names)) for e, _ in tests])
    return names, sums, np.bincount(inverse, minlength=len(names))


def _shared_cluster_means(tests, rng, n_boot: int, pick: np.ndarray | None = None):
    """Bootstrap means (n_boot, P) of P placements tested on the same windows: each
    replicate resamples the same sequences for every placement (``pick``, (n_boot, C), or
    drawn), since they share their test set (a hard clip is hard for all of them; resampling
    it per placement would add noise the comparison does not have and pull a rank
    correlation towards 0)."""
    names, sums, counts = _cluster_sums(tests)
    if pick is None:
        pick = rng.integers(0, len(names), (n_boot, len(names)))
    return sums[:, pick].sum(-1).T / counts[pick].sum(-1)[:, None]


def gap_ratio(
    real: tuple[np.ndarray, np.ndarray],
    synthetic: tuple[np.ndarray, np.ndarray],
    n_boot: int = 4000,
    seed: int = 0,
) -> tuple[float, float, float]:
    """Real mean error over synthetic mean error, with a 95 % cluster-bootstrap interval.

    ``real`` and ``synthetic`` are ``(per-window errors, sequence labels)``.
    """
    rng = np.random.default_rng(seed)
    point = float(real[0].mean() / synthetic[0].mean())
    boots = (
        _shared_cluster_means([real], rng, n_boot)[:, 0]
        / _shared_cluster_means([synthetic], rng, n_boot)[:, 0]
    )
    low, high = np.quantile(boots, [0.025, 0.975])
    return point, float(low), float(high)


def rank_agreement(
    real: list[tuple[np.ndarray, np.ndarray]],
    synthetic: list[tuple[np.ndarray, np.ndarray]],
    n_boot: int = 2000,
    seed: int = 0,
) -> dict:
    """Spearman correlation of placements' real and synthetic mean errors, its p-value, and a
    95 % bootstrap interval resampling placements and, within each test set, sequences (the
    same sequences for every placement of a replicate: they share the test set)."""
    r_mean = np.array([e.mean() for e, _ in real])
    s_mean = np.array([e.mean() for e, _ in synthetic])
    res = stats.spearmanr(r_mean, s_mean)
    rng = np.random.default_rng(seed)
    n = len(real)
    r_boot = _shared_cluster_means(real, rng, n_boot)
    s_boot = _shared_cluster_means(synthetic, rng, n_boot)
    rhos = []
    for b in range(n_boot):
        pick = rng.integers(0, n, n)
        if len(set(pick)) > 2:
            rhos.append(stats.spearmanr(r_boot[b, pick], s_boot[b, pick]).statistic)
    low, high = np.nanquantile(rhos, [0.025, 0.975]) if rhos else (np.nan, np.nan)
    return {
        "spearman": float(res.statistic),
        "p_value": float(res.pvalue),
        "low": float(low),
        "high": float(high),
        "n": n,
    }


def rank_agreement_difference(
    first: tuple[list, list], second: tuple[list, list], n_boot: int = 2000, seed: int = 0
) -> dict:
    """Rank agreement of ``second`` minus that of ``first``: two entries' ``(real,
    synthetic)`` test errors of the same placements, in the same order, on the same real
    windows.  95 % bootstrap interval and two-sided p-value; each replicate resamples the
    placements and the real sequences jointly for both entries, and each entry's synthetic
    sequences on its own."""
    (real_a, synth_a), (real_b, synth_b) = first, second

    def rho(real, synth):
        return stats.spearmanr([e.mean() for e, _ in real], [e.mean() for e, _ in synth]).statistic

    point = float(rho(real_b, synth_b) - rho(real_a, synth_a))
    if not np.array_equal(real_a[0][1], real_b[0][1]):
        raise ValueError("the two entries must share their real test windows")
    rng = np.random.default_rng(seed)
    n_clusters = len(np.unique(real_a[0][1]))
    pick = rng.integers(0, n_clusters, (n_boot, n_clusters))
    ra = _shared_cluster_means(real_a, rng, n_boot, pick)
    rb = _shared_cluster_means(real_b, rng, n_boot, pick)
    sa = _shared_cluster_means(synth_a, rng, n_boot)
    sb = _shared_cluster_means(synth_b, rng, n_boot)
    n = len(real_a)
    diffs = []
    for b in range(n_boot):
        chosen = rng.integers(0, n, n)
        if len(set(chosen)) > 2:
            after = stats.spearmanr(rb[b, chosen], sb[b, chosen]).statistic
            before = stats.spearmanr(ra[b, chosen], sa[b, chosen]).statistic
            diffs.append(after - before)
    diffs = np.asarray(diffs)
    low, high = np.nanquantile(diffs, [0.025, 0.975])
    p = min(1.0, 2 * min(np.nanmean(diffs <= 0), np.nanmean(diffs >= 0)))
    return {
        "difference": point,
        "low": float(low),
        "high": float(high),
        "p_value": float(p),
        "n": n,
    }


def section(
    errors: dict,
    labels: dict,
    all_sites: dict,
    metrics: tuple[str, ...] = ("loc_rot_err", "sip_err"),
    order: list[str] | None = None,
) -> list[str]:
    """Markdown lines of the sim-to-real section, or ``[]`` without real test results.

    Parameters
    ----------
    errors : dict
        :func:`benchmarks.report.window_errors`.
    labels : dict
        ``(dataset, arch, sites) -> label`` of each validated placement.
    all_sites : dict
        ``dataset -> the pool's sites`` (the "all sites" placement).
    metrics : tuple of str
        One part per metric.  ``sip_err`` (hips and shoulders) is there because recorded
        clips may animate fewer joints than SMPL has (the DeepMimic humanoid has no collars,
        wrists, hands or toes: they stay at rest), which a 24-joint local error counts.
    order : list of str, optional
        Dataset entries in the config's order: the first is the baseline the others are
        compared with.
    """
    rank = {name: i for i, name in enumerate(order or [])}
    entries = sorted(
        {(d, a) for (d, a, _, g) in errors if g == "real"},
        key=lambda e: (rank.get(e[0], len(rank)), e),
    )
    if not entries:
        return []
    out = [
        "## Sim-to-real",
        "",
        "Each placement retrained as above, tested on the synthetic test subjects and on the "
        "real test set (degrees; mean over seeds). Gap ratio: real over synthetic error [95 % "
        f"bootstrap CI over test sequences]; target <= {GAP_TARGET} for all sites. Rank "
        "agreement: Spearman correlation of the placements' synthetic and real errors [95 % CI "
        f"over placements and sequences]; target >= {RANK_TARGET}. A gap ratio depends on "
        "what the synthetic test set holds (harder synthetic trials lower it without any "
        "change on real data): compare it only between entries with alike synthetic test "
        "sets, and compare real errors paired (below). Last column: the placement's real "
        f"error minus {REFERENCE}'s, paired on the same real windows and seeds; with few real "
        "sequences its p-value has a floor (five clips: 0.0625).",
        "",
    ]
    shared = shared_activities(errors, entries)
    for metric in metrics:
        out += _metric_part(errors, labels, all_sites, metric, entries, shared)
    return out


def _metric_part(errors, labels, all_sites, metric, entries, shared=frozenset()) -> list[str]:
    out = [f"### {metric}", ""]
    summary = []
    # (keys, real, synthetic) of each entry's placements of its most common size, to compare
    # an entry's rank agreement with the one before it on the placements both validated
    judged_sets: dict[tuple[str, str], dict] = {}
    for dataset, arch in entries:
        keys = sorted(
            (
                sites
                for (d, a, sites, g) in errors
                if d == dataset and a == arch and g == "real" and (d, a, sites, "all") in errors
            ),
            key=lambda s: (len(s), labels.get((dataset, arch, s), ""), s),
        )
        if not keys:
            continue
        real = [_mean_per_window(errors[(dataset, arch, s, "real")], metric) for s in keys]
        synth = [_mean_per_window(errors[(dataset, arch, s, "all")], metric) for s in keys]
        gaps = [gap_ratio(r, s) for r, s in zip(real, synth)]
        out += _entry_table(errors, labels, (dataset, arch), keys, real, synth, gaps, metric)
        own = set(_activities(synth[0][1])) if synth else set()
        full = tuple(all_sites.get(dataset, ()))
        if full in keys:
            summary += _gap_summary((dataset, arch), full, keys, real, synth, gaps, own, shared)
        lines, judged = _rank_summary((dataset, arch), keys, real, synth, own, shared)
        summary += lines
        if judged is not None:
            judged_sets[(dataset, arch)] = judged
    summary += _rank_differences(entries, judged_sets)
    out += [f"Summary ({metric}):", "", *summary, ""]
    return out + _between_entries(errors, labels, entries, metric)


def _entry_table(errors, labels, entry, keys, real, synth, gaps, metric) -> list[str]:
    """One entry's table: each placement's synthetic and real error, gap ratio, and its real
    error paired with the reference's."""
    dataset, arch = entry
    # whether a placement chosen on synthetic data beats the habit on real motion is the
    # claim users act on: it gets its paired statistics on the real windows
    dip = next((s for s in keys if labels.get((dataset, arch, s)) == REFERENCE), None)
    out = [
        f"{dataset} × {arch}:",
        "",
        "| placement | k | synthetic test | real test | gap ratio [95 % CI] | "
        f"real: vs {REFERENCE} (paired) |",
        "|---|---|---|---|---|---|",
    ]
    for sites, r, s, (g, lo, hi) in zip(keys, real, synth, gaps):
        name = labels.get((dataset, arch, sites), ", ".join(sites))
        # without a dip6 row ``paired`` finds no errors for it and the cell reads "–"
        vs = fmt_paired(
            paired(errors, (dataset, arch, sites, "real"), (dataset, arch, dip, "real"), metric)
        )
        out.append(
            f"| {name} | {len(sites)} | {s[0].mean():.2f} | {r[0].mean():.2f} | "
            f"{g:.2f} [{lo:.2f}, {hi:.2f}] | {vs} |"
        )
    return [*out, ""]


def _gap_summary(entry, full, keys, real, synth, gaps, own, shared) -> list[str]:
    """The all-sites gap ratio against its target (and on the shared activities)."""
    dataset, arch = entry
    g, lo, hi = gaps[keys.index(full)]
    verdict = "meets" if hi <= GAP_TARGET else "misses" if lo > GAP_TARGET else "may meet"
    out = [
        f"- {dataset} × {arch}: all {len(full)} sites gap ratio {g:.2f} [{lo:.2f}, "
        f"{hi:.2f}]: {verdict} the <= {GAP_TARGET} target"
    ]
    if shared and own - shared:
        r_full = real[keys.index(full)]
        s_full = _restrict(synth[keys.index(full)], shared)
        g, lo, hi = gap_ratio(r_full, s_full)
        out.append(
            f"- {dataset} × {arch}: all {len(full)} sites gap ratio on the synthetic "
            f"activities every entry shares (without {', '.join(sorted(own - shared))}"
            f"): {g:.2f} [{lo:.2f}, {hi:.2f}] (synthetic {s_full[0].mean():.2f})"
        )
    return out


def _rank_summary(entry, keys, real, synth, own, shared):
    """Rank agreement lines, and the judged placements' ``{sites: (real, synthetic)}`` (or
    ``None`` when too few of one size were validated)."""
    dataset, arch = entry
    out, judged_set = [], None
    # placements of different sizes agree trivially (more sensors, lower error on both
    # test sets): the target is judged among placements of one size, the most common
    sizes = [len(s) for s in keys]
    k = max(set(sizes), key=sizes.count)
    for scope, idx in (
        ("all placements", range(len(keys))),
        (f"placements of {k} sites", [i for i, n in enumerate(sizes) if n == k]),
    ):
        idx = list(idx)
        if len(idx) < 4 or (scope == "all placements" and len(set(sizes)) == 1):
            continue
        ra = rank_agreement([real[i] for i in idx], [synth[i] for i in idx])
        judged = scope != "all placements"
        if judged:
            judged_set = {keys[i]: (real[i], synth[i]) for i in idx}
        verdict = (
            ("meets" if ra["low"] >= RANK_TARGET else "does not show")
            + f" the >= {RANK_TARGET} target"
            if judged
            else "not judged: sizes differ"
        )
        out.append(
            f"- {dataset} × {arch}: rank agreement over {ra['n']} {scope}: rho = "
            f"{ra['spearman']:.2f} [{ra['low']:.2f}, {ra['high']:.2f}], p = "
            f"{ra['p_value']:.2g}: {verdict}"
        )
        if judged and shared and own - shared:
            ra = rank_agreement([real[i] for i in idx], [_restrict(synth[i], shared) for i in idx])
            out.append(
                f"- {dataset} × {arch}: the same on the shared synthetic activities: rho = "
                f"{ra['spearman']:.2f} [{ra['low']:.2f}, {ra['high']:.2f}], p = "
                f"{ra['p_value']:.2g}"
            )
    return out, judged_set


def _rank_differences(entries, judged_sets) -> list[str]:
    """Each entry's rank agreement minus the entry before it, on the placements both judged."""
    out = []
    for before, entry in zip(entries, entries[1:]):
        a, b = judged_sets.get(before), judged_sets.get(entry)
        common = sorted(set(a or {}) & set(b or {}))
        if len(common) < 4 or before[1] != entry[1]:
            continue
        d = rank_agreement_difference(
            ([a[c][0] for c in common], [a[c][1] for c in common]),
            ([b[c][0] for c in common], [b[c][1] for c in common]),
        )
        out.append(
            f"- {entry[0]} × {entry[1]}: rank agreement minus `{before[0]}`'s, over the "
            f"{d['n']} placements both validated: {d['difference']:+.2f} [{d['low']:+.2f}, "
            f"{d['high']:+.2f}], p = {d['p_value']:.2g}"
        )
    return out


def _between_entries(errors, labels, entries, metric) -> list[str]:
    """The same placements' real error paired between entries: against the first entry, and
    (for a progression of three or more) against the entry before."""
    out = []
    if len(entries) > 1:
        base = entries[0]
        out += [
            f"Real test error of the same placement against entry `{base[0]}` (same real "
            f"windows and seeds; negative: better than `{base[0]}`; named placements):",
            "",
        ]
        for entry in entries[1:]:
            out += _paired_lines(errors, labels, entry, base[0], metric)
        out.append("")
    if len(entries) > 2:
        # configs are written as a progression (each entry adds one thing to the one before)
        out += [
            "Real test error of the same placement against the entry before it (same real "
            "windows and seeds; negative: better than the entry before; named placements):",
            "",
        ]
        for before, entry in zip(entries[1:], entries[2:]):
            out += _paired_lines(errors, labels, entry, before[0], metric, vs=True)
        out.append("")
    return out


def _paired_lines(errors, labels, entry, other: str, metric: str, vs: bool = False) -> list:
    """``- entry, placement: paired difference`` against dataset entry ``other``."""
    dataset, arch = entry
    lines = []
    for d, a, sites, g in sorted(errors):
        if d != dataset or a != arch or g != "real" or (other, arch, sites, "real") not in errors:
            continue
        name = labels.get((d, a, sites), ", ".join(sites))
        if name.startswith("random"):
            continue
        c = paired(errors, (d, a, sites, "real"), (other, arch, sites, "real"), metric)
        against = f" − {other}" if vs else ""
        lines.append(f"- {dataset}{against} × {arch}, {name}: {fmt_paired(c)}")
    return lines
