"""Tables, figures and per-group placement reports from a benchmark's results store."""

from __future__ import annotations

import base64
import html
import itertools
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd

from placement.body.pools import known_sites
from placement.conventions import CONVENTIONS
from placement.core.metric_names import unit_symbol
from placement.core.sites import PRESETS
from placement.plotting import body_heat_map, importance_bars

from . import sim_to_real
from .figures import body_diagram, cost_vs_quality, error_vs_k, learning_curves
from .stats import fmt_ci, fmt_paired, mean_ci, paired
from .store import ResultStore

METRIC_COLS = ("loc_rot_err", "global_rot_err", "pos_err", "sip_err", "jitter")
UNITS = {m: unit_symbol(m) for m in METRIC_COLS}


def _config(out: Path) -> dict:
    path = out / "config.json"
    return json.loads(path.read_text()) if path.exists() else {}


def validation_frame(store: ResultStore) -> pd.DataFrame:
    """One row per (validated placement, validation seed, test group)."""
    rows = []
    for r in store.records("validate"):
        for group, metrics in r["metrics"].items():
            rows.append(
                {
                    "dataset": r["dataset"],
                    "arch": r["arch"],
                    "sites": tuple(r["sites"]),
                    "seed": r["seed"],
                    "group": group,
                    "labels": tuple(r["labels"]),
                    "n_sensors": r["n_sensors"],
                    "site_cost": r["site_cost"],
                    "n_params": r["n_params"],
                    "latency": r["latency_ms_per_frame"],
                    **{m: metrics.get(m, math.nan) for m in METRIC_COLS},
                }
            )
    return pd.DataFrame(rows)


def window_errors(store: ResultStore) -> dict[tuple, dict[int, dict]]:
    """Per-window test errors of validation runs: ``(dataset, arch, sites, group) -> seed ->
    {metric: array, "sequence": array}`` (records written before they were kept are absent)."""
    out: dict[tuple, dict[int, dict]] = {}
    for r in store.records("validate"):
        for group, errs in (r.get("errors") or {}).items():
            key = (r["dataset"], r["arch"], tuple(r["sites"]), group)
            out.setdefault(key, {})[r["seed"]] = {k: np.asarray(v) for k, v in errs.items()}
    return out


def training_regimes(cfg: dict, errors: dict) -> list[str]:
    """Markdown rows comparing dataset entries that differ only in ``train_sensors``."""
    entries = cfg.get("datasets", [])

    def same_readings(d: dict) -> str:
        return json.dumps({k: v for k, v in d.items() if k not in ("name", "train_sensors")},
                          sort_keys=True, default=str)  # fmt: skip

    rows = []
    for a in entries:
        for b in entries:
            if not (a.get("train_sensors") is None and b.get("train_sensors") is not None):
                continue
            if same_readings(a) != same_readings(b) or a.get("sensors") is None:
                continue
            keys = [k for k in errors if k[0] == a["name"] and k[3] == "all"]
            for _, arch, sites, group in sorted(keys):
                c = paired(errors, (a["name"], arch, sites, group), (b["name"], arch, sites, group))
                if c is None:
                    continue
                rows.append(
                    f"| {a['sensors']} | {b['train_sensors']} | {arch} | {', '.join(sites)} | "
                    f"{fmt_paired(c)} |"
                )
    if not rows:
        return []
    head = "| tested on | trained on | arch | placement | ideal-trained - real-trained |"
    return [head, "|---|---|---|---|---|", *rows]


def _placements_across_datasets(store: ResultStore, cfg: dict, figs: Path) -> Path | None:
    """One body-diagram panel per dataset entry (and architecture, when there are several):
    the first strategy's choice at the largest k, group ``all``, seed 0."""
    first = (cfg.get("strategies") or [None])[0]
    if isinstance(first, dict):  # a {name, params} table
        first = first["name"]
    archs = cfg.get("architectures") or []
    chosen: dict[str, tuple[int, list[str]]] = {}
    for r in store.records("search"):
        if r["group"] != "all" or r["seed"] != 0 or r["strategy"] != first:
            continue
        label = r["dataset"] if len(archs) < 2 else f"{r['dataset']}/{r['arch']}"
        if label not in chosen or r["k"] > chosen[label][0]:
            chosen[label] = (r["k"], r["sites"])
    if len(chosen) < 2:
        return None
    order = [d["name"] for d in cfg.get("datasets", [])]
    rank = {label: (order.index(label.split("/")[0]) if label.split("/")[0] in order else 99)
            for label in chosen}  # fmt: skip
    panels = {label: chosen[label][1] for label in sorted(chosen, key=lambda x: (rank[x], x))}
    return body_diagram(panels, figs / "placements-across-datasets.png")


def placement_table(store: ResultStore, errors: dict | None = None) -> pd.DataFrame:
    """Every searched and reference placement with its retrained test error (mean, 95 % CI),
    and paired differences against ``dip6`` and against the best placement of its group."""
    val = validation_frame(store)
    if val.empty:
        return pd.DataFrame()
    rows = []

    def stats_for(dataset, arch, sites, group):
        sub = val[
            (val.dataset == dataset)
            & (val.arch == arch)
            & (val.sites == sites)
            & (val.group == group)
        ]
        out = {}
        for m in METRIC_COLS:
            mean, half, n = mean_ci(sub[m].tolist())
            out[m], out[f"{m}_ci"], out["n_seeds"] = mean, half, n
        if len(sub):
            first = sub.iloc[0]
            out.update(
                n_sensors=first.n_sensors,
                site_cost=first.site_cost,
                n_params=first.n_params,
                latency_ms=float(sub.latency.median()),
            )
        return out

    for r in store.records("search"):
        sites = tuple(r["sites"])
        rows.append(
            {
                "dataset": r["dataset"],
                "arch": r["arch"],
                "group": r["group"],
                "placement": r["strategy"],
                "k": r["k"],
                "seed": r["seed"],
                "sites": ", ".join(sites),
                "near_best": _near_best_cell(r.get("near_best")),
                "evaluations": r["cost"]["evaluations"],
                "forward_passes": r["cost"].get("forward_passes", 0),
                "search_seconds": r["cost"]["seconds"],
                **stats_for(r["dataset"], r["arch"], sites, r["group"]),
            }
        )
    strategies = {r["strategy"] for r in store.records("search")}
    refs = val.drop_duplicates(["dataset", "arch", "sites", "group"])
    for _, ref in refs.iterrows():
        for label in ref.labels:
            if label in strategies:
                continue
            rows.append(
                {
                    "dataset": ref.dataset,
                    "arch": ref.arch,
                    "group": ref.group,
                    "placement": label,
                    "k": len(ref.sites),
                    "seed": math.nan,
                    "sites": ", ".join(ref.sites),
                    "near_best": "",
                    "evaluations": 0,
                    "forward_passes": 0,
                    "search_seconds": 0.0,
                    **stats_for(ref.dataset, ref.arch, ref.sites, ref.group),
                }
            )
    table = pd.DataFrame(rows)
    return _with_paired_columns(table, window_errors(store) if errors is None else errors)


def _near_best_cell(near: dict | None) -> str:
    """A search's near-best analysis in a table cell: how many placements tie with it, and
    its interchangeable sites with their alternatives (empty for records made without it)."""
    if not near:
        return ""
    n = len(near["placements"]) - 1
    if not n:
        return "no tie"
    swap, others = ", ".join(near["interchangeable"]), near["alternatives"]
    more = ", ..." if len(others) > 4 else ""
    return f"{n} tied; swappable: {swap} (or {', '.join(others[:4])}{more})"


def _key(row) -> tuple:
    return (row.dataset, row.arch, tuple(row.sites.split(", ")), row.group)


def _with_paired_columns(table: pd.DataFrame, errors: dict) -> pd.DataFrame:
    """``vs_dip6`` and ``vs_best`` (paired loc_rot_err differences, as comparisons)."""
    vs_dip, vs_best = [], []
    for _, row in table.iterrows():
        same = table[
            (table.dataset == row.dataset) & (table.arch == row.arch) & (table.group == row.group)
        ]
        dip = same[same.placement == "dip6"]
        best = same.loc[same.loc_rot_err.idxmin()] if same.loc_rot_err.notna().any() else None
        vs_dip.append(paired(errors, _key(row), _key(dip.iloc[0])) if len(dip) else None)
        vs_best.append(paired(errors, _key(row), _key(best)) if best is not None else None)
    return table.assign(vs_dip6=vs_dip, vs_best=vs_best)


def budget_checks(table: pd.DataFrame, errors: dict) -> list[str]:
    """Where retraining says adding sensors hurts: a subset significantly better than all
    sites, or the best placement at a larger k significantly worse than at a smaller k.  Either
    means the retraining budget was too small to use the extra sensors."""
    flags = []
    for (dataset, arch, group), g in table.groupby(["dataset", "arch", "group"]):
        where = f"{dataset} / {arch} / {group}"
        full = g[g.placement.str.match(r"all\d+$")]
        if len(full):
            f = full.iloc[0]
            for _, row in g.drop_duplicates("sites").iterrows():
                if row.sites == f.sites:
                    continue
                c = paired(errors, _key(row), _key(f))
                if c is not None and c.high < 0:
                    flags.append(
                        f"{where}: {row.placement} ({int(row.k)} sites) retrains better than "
                        f"{f.placement} by {-c.mean:.2f}° (CI {-c.high:.2f} to {-c.low:.2f}): "
                        f"retraining budget too small"
                    )
        best = g.loc[g.groupby("k").loc_rot_err.idxmin().dropna()].sort_values("k")
        for (_, small), (_, large) in itertools.combinations(best.iterrows(), 2):
            c = paired(errors, _key(large), _key(small))
            if c is not None and c.low > 0:
                flags.append(
                    f"{where}: the best k={int(large.k)} placement retrains worse than the best "
                    f"k={int(small.k)} by {c.mean:.2f}° (CI {c.low:.2f} to {c.high:.2f}): "
                    f"retraining budget too small"
                )
    return flags


def md_table(df: pd.DataFrame) -> str:
    cols = list(df.columns)
    lines = ["| " + " | ".join(map(str, cols)) + " |", "|" + "---|" * len(cols)]
    for _, row in df.iterrows():
        lines.append("| " + " | ".join(str(row[c]) for c in cols) + " |")
    return "\n".join(lines)


def _display(table: pd.DataFrame) -> pd.DataFrame:
    out = pd.DataFrame(
        {
            "placement": table.placement,
            "k": table.k,
            "sites": table.sites,
            "near-best (search)": table.near_best,
            **{
                f"{m} ({UNITS[m]})": [fmt_ci(a, b) for a, b in zip(table[m], table[f"{m}_ci"])]
                for m in METRIC_COLS
            },
            "vs dip6 (°, paired)": [fmt_paired(c) for c in table.vs_dip6],
            "vs best (°, paired)": [fmt_paired(c) for c in table.vs_best],
            "evaluations": table.evaluations.astype(int),
            "search s": table.search_seconds.round(1),
            "params": table.n_params.astype("Int64"),
            "ms/frame": table.latency_ms.round(4),
        }
    )
    return out


def _sorted(table: pd.DataFrame) -> pd.DataFrame:
    is_ref = table.evaluations.eq(0) & table.search_seconds.eq(0)
    return table.assign(_ref=is_ref).sort_values(["_ref", "k", "loc_rot_err"]).drop(columns="_ref")


def fidelity_frame(store: ResultStore) -> pd.DataFrame:
    rows = []
    for r in store.records("fidelity"):
        for metric, by_kind in r["correlations"].items():
            for kind, c in by_kind.items():
                rows.append(
                    {
                        "dataset": r["dataset"],
                        "arch": r["arch"],
                        "metric": metric,
                        "masked surrogate": kind,
                        "spearman": round(c["spearman"], 3),
                        "kendall": round(c["kendall"], 3),
                        "candidates": c["n"],
                    }
                )
    return pd.DataFrame(rows)


def write_results(out: str | Path) -> dict[str, Path]:
    """``results.csv``, ``results.md`` and the figures under ``figures/``."""
    out = Path(out)
    store = ResultStore(out)
    errors = window_errors(store)  # read the validation records once
    table = placement_table(store, errors)
    if table.empty:
        raise ValueError(f"no validated results in {out}: run the benchmark first")
    figs = out / "figures"
    figs.mkdir(exist_ok=True)
    csv = table.assign(
        **{
            f"{col}_{part}": [getattr(c, part, math.nan) for c in table[col]]
            for col in ("vs_dip6", "vs_best")
            for part in ("mean", "low", "high", "p_value")
        }
    ).drop(columns=["vs_dip6", "vs_best"])
    csv.to_csv(out / "results.csv", index=False)
    cfg = _config(out)
    parts = [
        f"# Benchmark results: {cfg.get('name', out.name)}",
        "",
        f"Config digest `{cfg.get('digest', '?')}`. Retrained test errors: mean ± 95 % CI "
        f"over {len(cfg.get('validation_seeds', []))} training seeds, on held-out test "
        "subjects the search never saw. `vs dip6` and `vs best`: the paired difference of "
        "loc_rot_err on the same test windows and seeds, mean [95 % CI] and p-value of one "
        "sign-flip test over test sequences (the interval is the test inverted, so it "
        "excludes 0 exactly when p <= 0.05); `(n.s.)` marks an interval that holds 0, which "
        "is not a result (see docs/verification.md). "
        + CONVENTIONS["per_window"].describe().replace("metric", "Metric", 1)
        + " (windows are the unit of the paired statistics).",
        "",
    ]
    paths = {"csv": out / "results.csv"}
    for (dataset, arch), sub in table[table.group == "all"].groupby(["dataset", "arch"]):
        parts += [f"## {dataset} × {arch}", "", md_table(_display(_sorted(sub))), ""]
        paths.update(_figures(store, table, dataset, arch, figs))
        for key in ("importance", "heatmap", "body", "error_vs_k", "cost_vs_quality"):
            p = paths.get(f"{key}-{dataset}-{arch}")
            if p is not None:
                parts += [f"![{key}](figures/{p.name})", ""]
    parts += _budget_section(table, errors)
    parts += _learning_section(store, table, figs, paths)
    across = _placements_across_datasets(store, cfg, figs)
    if across is not None:
        paths["placements-across-datasets"] = across
        parts += [
            "## Placements side by side",
            "",
            "Each dataset entry's choice (the first strategy, the largest k, group `all`, seed "
            "0): with "
            "entries that differ in their sensors, the placement under ideal against realistic "
            "sensors.",
            "",
            f"![placements](figures/{across.name})",
            "",
        ]
    parts += _regimes_section(cfg, errors)
    labels, all_sites = {}, {}
    for r in store.records("validate"):
        labels[(r["dataset"], r["arch"], tuple(r["sites"]))] = " / ".join(r["labels"])
        if f"all{len(r['sites'])}" in r["labels"]:
            all_sites[r["dataset"]] = tuple(r["sites"])
    parts += sim_to_real.section(
        errors, labels, all_sites, order=[d["name"] for d in cfg.get("datasets", [])]
    )
    fid = fidelity_frame(store)
    if not fid.empty:
        parts += [
            "## Scorer fidelity (rank correlation with the retrain scorer)",
            "",
            md_table(fid),
            "",
        ]
    (out / "results.md").write_text("\n".join(parts))
    paths["md"] = out / "results.md"
    return paths


def _regimes_section(cfg: dict, errors) -> list[str]:
    """Training on ideal against real sensors, where the config has entries that differ so."""
    regimes = training_regimes(cfg, errors)
    if not regimes:
        return []
    return [
        "## Training on real sensors",
        "",
        "Dataset entries that differ only in `train_sensors`, tested on the same real "
        "sensors' readings: each placement's retrained test error trained ideal minus "
        "trained real (loc_rot_err; negative: training on ideal signals was better), paired "
        "over the same windows and seeds.",
        "",
        *regimes,
        "",
    ]


def _budget_section(table, errors) -> list[str]:
    """The budget-adequacy section: each flagged violation, or a line saying there is none."""
    flags = budget_checks(table, errors)
    lines = [f"- {f}" for f in flags] or [
        "No violation within the intervals: no subset retrains significantly better than all "
        "sites, and no larger k significantly worse than a smaller one.",
    ]
    return ["## Budget adequacy", "", *lines, ""]


def _learning_section(store: ResultStore, table, figs: Path, paths: dict) -> list[str]:
    """A learning-curve figure per (dataset, arch) with curves; records each in ``paths``."""
    parts: list[str] = []
    for (dataset, arch), _ in table.groupby(["dataset", "arch"]):
        curves = _learning_curves(store, dataset, arch)
        if curves:
            path = learning_curves(
                curves, figs / f"learning-{dataset}-{arch}.png", f"{dataset} / {arch}"
            )
            paths[f"learning-{dataset}-{arch}"] = path
            parts += [f"![learning curves](figures/{path.name})", ""]
    return parts


def _learning_curves(store: ResultStore, dataset: str, arch: str) -> dict[str, list[float]]:
    """Validation loss per epoch of each validated placement's first-seed retraining."""
    runs = [
        r
        for r in store.records("validate")
        if r["dataset"] == dataset and r["arch"] == arch and r.get("history")
    ]
    out: dict[str, list[float]] = {}
    for r in sorted(runs, key=lambda r: r["seed"]):
        label = "/".join(r["labels"]) + f" ({r['n_sensors']})"
        out.setdefault(label, [h["val_loss"] for h in r["history"]])
    return out


def _figures(store, table, dataset, arch, figs: Path, group: str = "all") -> dict[str, Path]:
    paths = {}
    tag = f"{dataset}-{arch}" + ("" if group == "all" else f"-{group}")
    search = [
        r
        for r in store.records("search")
        if r["dataset"] == dataset and r["arch"] == arch and r["group"] == group
    ]
    ranked = [r for r in search if r.get("importances")]
    if ranked:
        r = max(ranked, key=lambda r: (r["strategy"] == "ablation", r["k"]))
        paths[f"importance-{tag}"] = figs / f"importance-{tag}.png"
        importance_bars(
            r["importances"],
            r["sites"],
            paths[f"importance-{tag}"],
            title=f"{r['strategy']} importance, {dataset} / {arch} / {group}",
        )
        pool = known_sites(r["importances"])
        if pool is not None:
            paths[f"heatmap-{tag}"] = figs / f"heatmap-{tag}.png"
            body_heat_map(
                r["importances"], pool, paths[f"heatmap-{tag}"], selected=r["sites"],
                title=f"{r['strategy']} importance on the body, {dataset} / {arch} / {group}",
            )  # fmt: skip
    if search:
        k_max = max(r["k"] for r in search)
        panels = {r["strategy"]: r["sites"] for r in search if r["k"] == k_max and r["seed"] == 0}
        panels.setdefault("dip6", list(PRESETS["dip6"]))
        paths[f"body-{tag}"] = body_diagram(
            panels, figs / f"body-{tag}.png", f"chosen sites, k={k_max}: {dataset} / {arch}"
        )
    sub = table[(table.dataset == dataset) & (table.arch == arch) & (table.group == group)]
    strategies = set(r["strategy"] for r in search)
    curves = {}
    for s in strategies:
        pts = sub[(sub.placement == s) & (sub.seed == 0)]
        curves[s] = [(int(x.k), x.loc_rot_err, x.loc_rot_err_ci) for _, x in pts.iterrows()]
    refs = {
        x.placement: x.loc_rot_err
        for _, x in sub[~sub.placement.isin(strategies)].iterrows()
        if not x.placement.startswith("random")
    }
    if curves:
        paths[f"error_vs_k-{tag}"] = error_vs_k(
            curves,
            refs,
            figs / f"error_vs_k-{tag}.png",
            "retrained loc_rot_err (°)",
            f"{dataset} / {arch} / {group}",
        )
        points = {
            s: [
                (float(x.evaluations + x.forward_passes), x.loc_rot_err)
                for _, x in sub[sub.placement == s].iterrows()
            ]
            for s in strategies
        }
        paths[f"cost_vs_quality-{tag}"] = cost_vs_quality(
            points,
            figs / f"cost_vs_quality-{tag}.png",
            "search cost (scorer evaluations + forward passes)",
            "retrained loc_rot_err (°)",
            f"{dataset} / {arch} / {group}",
        )
    return paths


def _groups_for(cfg: dict, by: str) -> list[tuple[str, str]]:
    """(dataset, group) pairs that a report ``by`` covers."""
    kind = {"activity": "activity", "dataset": "dataset", "subset": "subject"}[by]
    pairs = []
    for d in cfg.get("datasets", []):
        if by == "dataset":
            pairs.append((d["name"], "all"))
        if d.get("group_by") == kind:
            pairs += [(d["name"], g) for g in d["groups"] if g != "all"]
    return pairs


def _page(by: str, name: str, body: list[str]) -> str:
    """The self-contained HTML page around the report's sections."""
    return (
        "<!doctype html><html><head><meta charset='utf-8'><title>Placement report</title>"
        "<style>body{font-family:sans-serif;max-width:1200px;margin:auto}"
        "table{border-collapse:collapse;font-size:12px}td,th{padding:2px 6px;"
        "border-bottom:1px solid #ddd}img{max-width:100%}</style></head><body>"
        f"<h1>Placement report by {html.escape(by)}: {html.escape(name)}</h1>"
        + "\n".join(body)
        + "</body></html>"
    )


def _shared_sites(chosen: dict[tuple, dict[str, set]]) -> pd.DataFrame:
    """Per (arch, strategy, k) chosen in two groups or more: the sites every group shares and
    each group's own."""
    rows = []
    for (arch, strategy, k), by_group in sorted(chosen.items()):
        if len(by_group) < 2:
            continue
        common = set.intersection(*by_group.values())
        for g, sites in by_group.items():
            rows.append(
                {
                    "arch": arch,
                    "strategy": strategy,
                    "k": k,
                    "group": g,
                    "shared by all groups": ", ".join(sorted(common)) or "–",
                    "specific to this group": ", ".join(sorted(sites - common)) or "–",
                }
            )
    return pd.DataFrame(rows)


def write_report(out: str | Path, by: str = "activity") -> dict[str, Path]:
    """A self-contained HTML page (figures embedded) and Markdown, one section per group."""
    if by not in ("activity", "dataset", "subset"):
        raise ValueError("by must be activity, dataset or subset")
    out = Path(out)
    store = ResultStore(out)
    cfg = _config(out)
    table = placement_table(store)
    if table.empty:
        raise ValueError(f"no validated results in {out}: run the benchmark first")
    pairs = [
        p
        for p in _groups_for(cfg, by)
        if not table[(table.dataset == p[0]) & (table.group == p[1])].empty
    ]
    if not pairs:
        raise ValueError(f"the benchmark in {out} has no groups by {by}")
    figs = out / "figures"
    figs.mkdir(exist_ok=True)
    md = [
        f"# Placement report by {by}: {cfg.get('name', out.name)}",
        "",
        "Per group: the sites each strategy chose (masked scorer on the group's validation "
        "windows), and the retrained error of that placement on the group's test windows "
        "(mean ± 95 % CI over training seeds) against DIP-IMU's six.",
        "",
    ]
    body = []
    chosen: dict[tuple, dict[str, set]] = {}
    for dataset, group in pairs:
        sub = table[(table.dataset == dataset) & (table.group == group)]
        rows = []
        for arch, g in sub.groupby("arch"):
            dip = g[g.placement == "dip6"]
            k_max = g[g.evaluations.gt(0) | g.search_seconds.gt(0)].k.max()
            for _, r in g[(g.k == k_max) & ~g.placement.isin(["dip6"])].iterrows():
                if r.placement.startswith(("all", "paper", "random")):
                    continue
                rows.append(
                    {
                        "arch": arch,
                        "strategy": r.placement,
                        "k": int(r.k),
                        "sites": r.sites,
                        "loc_rot_err (°)": fmt_ci(r.loc_rot_err, r.loc_rot_err_ci),
                        "dip6 (°)": fmt_ci(dip.loc_rot_err.iloc[0], dip.loc_rot_err_ci.iloc[0])
                        if len(dip)
                        else "–",
                        "vs dip6 (°, paired)": fmt_paired(r.vs_dip6),
                    }
                )
                chosen.setdefault((arch, r.placement, int(r.k)), {})[f"{dataset}/{group}"] = set(
                    r.sites.split(", ")
                )
        frame = pd.DataFrame(rows)
        title = f"{dataset} / {group}"
        md += [f"## {title}", "", md_table(frame) if len(frame) else "(no searches)", ""]
        body += [f"<h2>{html.escape(title)}</h2>", frame.to_html(index=False, border=0)]
        for arch in sorted(sub.arch.unique()):
            paths = _figures(store, table, dataset, arch, figs, group)
            for key in ("importance", "body"):
                tag = f"{dataset}-{arch}" + ("" if group == "all" else f"-{group}")
                p = paths.get(f"{key}-{tag}")
                if p is not None:
                    md.append(f"![{key} {arch}](figures/{p.name})")
                    data = base64.b64encode(p.read_bytes()).decode()
                    body.append(f'<img alt="{key} {arch}" src="data:image/png;base64,{data}">')
        md.append("")
    shared = _shared_sites(chosen)
    md += [
        "## Shared and group-specific sites",
        "",
        md_table(shared) if len(shared) else "(fewer than two groups)",
        "",
    ]
    body += ["<h2>Shared and group-specific sites</h2>", shared.to_html(index=False, border=0)]
    (out / f"report-{by}.html").write_text(_page(by, cfg.get("name", ""), body))
    (out / f"report-{by}.md").write_text("\n".join(md))
    return {"html": out / f"report-{by}.html", "md": out / f"report-{by}.md"}
