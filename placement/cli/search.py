"""The commands around a search: ``select``, ``config``, ``stability``, ``benchmark``,
``report``, ``strategies``, ``show`` and ``convert-smpl``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from placement.cli.deploy import _add_deploy_commands, _add_sheet_command
from placement.cli.options import (
    _add_compute_options,
    _add_executor_option,
    _writable_folder,
    run_config_from_args,
)
from placement.core import registry
from placement.core.errors import ConfigError, InputError
from placement.core.io import atomic_write_text


def _cmd_config(args: argparse.Namespace) -> int:
    from placement.run.runfile import resolved_toml

    print(resolved_toml(run_config_from_args(args)), end="")
    return 0


def _cmd_select(args: argparse.Namespace) -> int:
    from placement.run.api import run
    from placement.run.runfile import resolved_toml

    config = run_config_from_args(args)
    out = _writable_folder(args.out)
    sel = run(config)  # its compute.threads, when set, replace --threads' default
    _print_selection(sel, config)
    stem = f"selection-{sel.strategy}-{config.surrogate.architecture}-k{sel.k}-seed{sel.seed}"
    path = sel.save(out / f"{stem}.json")
    print(f"wrote {path}")
    toml = atomic_write_text(out / f"{stem}-run.toml", resolved_toml(config))
    print(f"wrote {toml} (imuopt select --config {toml} reruns it)")
    _write_figures(sel, out, stem, config.surrogate.architecture)
    return 0


def _print_selection(sel, config) -> None:
    from placement.conventions import CONVENTIONS

    training = sel.config["surrogate_training"]
    arch = config.surrogate.architecture
    for note in sel.config.get("resolved", {}).get("data", {}).get("data_notes", []):
        print(f"data: {note}")
    if training["val_loss"] is not None:
        how = "loaded from cache" if training["cached"] else "trained"
        print(f"surrogate: {arch} ({how}, val loss {training['val_loss']:.5f})")
    print(f"strategy: {sel.strategy}, k={sel.k}, seed={sel.seed}, objective={sel.objective}")
    print(f"\nchosen sites: {', '.join(sel.sites)}\n")
    if sel.importances:
        print(sel.to_frame().to_string(float_format=lambda v: f"{v:.5f}"))
        print()
    print(sel.summary())
    # the scores above are scorer means: every validation window weighs the same
    print(CONVENTIONS["per_window"].describe())
    if sel.config.get("scores_note"):
        print(sel.config["scores_note"])
    if sel.near_best is not None:
        from placement.evaluation.near_best import near_best_summary

        print()
        print(near_best_summary(sel.near_best, sel.k))
        searched = sel.near_best["chosen"]
        if searched != list(sel.sites):
            print(f"  (these compare with the search's choice, {', '.join(searched)}; the "
                  f"verification then chose the sites above)")  # fmt: skip
    if sel.sensitivity is not None:
        from placement.evaluation.near_best import sensitivity_summary

        print()
        print(sensitivity_summary(sel.sensitivity))
    if sel.verification is not None:
        from placement.evaluation.verify import verification_table

        print()
        print(verification_table(sel.verification, pool=sel.pool))
        if list(sel.verification["search_choice"]) != list(sel.sites):
            print(f"  (the search chose {', '.join(sel.verification['search_choice'])})")
    if sel.nested is not None:
        from placement.evaluation.nested import format_path

        print(f"\nupgrade path (each step adds one sensor; loss = nested - best {sel.strategy}):")
        print(format_path(sel.nested, sel.objective))
    print(f"\ncost: {sel.cost}")


def _write_figures(sel, out: Path, stem: str, arch: str) -> None:
    from placement.plotting import importance_bars

    if sel.near_best is not None:
        _near_best_figure(sel, out / f"{stem}-near-best.png", arch)

    if sel.nested is not None:
        from placement.plotting import nested_path_figure

        png = out / f"{stem}-nested.png"
        nested_path_figure(sel.nested, sel.objective, png)
        print(f"wrote {png}")
    if not sel.importances:
        print(f"no importance chart: the {sel.strategy} strategy gives no per-site importances")
        return
    from placement.body.pools import known_sites
    from placement.plotting import body_heat_map

    sites = known_sites(sel.pool)
    if sites is not None:
        heat = out / f"{stem}-heatmap.png"
        body_heat_map(
            sel.importances, sites, heat, selected=sel.sites,
            title=f"{sel.strategy} importance ({arch})",
        )  # fmt: skip
        print(f"wrote {heat}")
    png = out / f"{stem}-importance.png"
    try:  # what the strategy's importances measure (an unregistered one: the generic label)
        label = registry.load("strategy", sel.strategy).importance_label
    except (KeyError, InputError, AttributeError):
        label = "importance"
    importance_bars(sel.importances, sel.sites, png, title=f"{sel.strategy} importance ({arch})",
                    ylabel=label)  # fmt: skip
    print(f"wrote {png}")


def _near_best_figure(sel, png: Path, arch: str) -> None:
    from placement.evaluation.near_best import describe_sites, site_shares
    from placement.plotting import near_best_figure

    nb, sens = sel.near_best, sel.sensitivity
    if sens is None:
        placements, what = nb["placements"], f"{len(nb['placements'])} near-best placements"
    else:  # the placements near-best under any of the surrogates
        placements = [p for r in sens["surrogates"] for p in r["placements"]]
        what = f"near-best placements of {sens['n']} surrogates"
    # the final answer first: "chosen" is what the user is given (verified, where it was)
    parts = describe_sites([list(sel.sites), *placements], sel.pool)
    near_best_figure(
        site_shares(placements, sel.pool), parts["core"], parts["interchangeable"],
        parts["alternatives"], png, title=f"{sel.strategy}, k={sel.k} ({arch}): {what}",
    )  # fmt: skip
    print(f"wrote {png}")


def _cmd_stability(args: argparse.Namespace) -> int:
    from placement.plotting import importance_bars
    from placement.run.api import stability

    out = _writable_folder(args.out)
    config = run_config_from_args(args)
    _refuse_unused_by_stability(config)
    result = stability(
        config.problem.k,
        config.strategy,
        data=config.data,
        surrogate=config.surrogate,
        problem={"pool": config.problem.pool, "constraints": config.problem.constraints},
        resamples=args.resamples,
        threshold=args.threshold,
        seed=config.problem.seed,
        compute=config.compute,
    )
    print(result.summary())
    name, arch = config.strategy.name, config.surrogate.architecture
    stem = f"stability-{name}-{arch}-k{config.problem.k}-seed{config.problem.seed}"
    path = atomic_write_text(out / f"{stem}.json", json.dumps(result.to_dict(), indent=1))
    png = out / f"{stem}.png"
    importance_bars(
        result.frequencies,
        result.core,
        png,
        title=f"selection frequency over {args.resamples} resamples ({name})",
        ylabel="share of resamples choosing the site",
        selected_label="core",
    )
    print(f"wrote {path} and {png}")
    return 0


def _refuse_unused_by_stability(config) -> None:
    """A setting ``imuopt stability`` would ignore is refused rather than dropped: it
    resamples the training subjects and searches with the masked scorer on ideal signals."""
    from placement.run.config import ScorerConfig, SearchProblem

    unused = {
        "verify": config.verify is not None,
        "nested": config.nested,
        "surrogates": config.surrogates != 1,
        "scorer": config.scorer != ScorerConfig(),
        "data.sensors": config.data.sensors is not None,
        "data.draws": config.data.draws != 1,
        "data.window_store": config.data.window_store is not None,
        "problem.zones": config.problem.zones is not None,
        "problem.budget": bool(config.problem.budget),
        "problem.references": config.problem.references != SearchProblem().references,
    }
    for field, given in unused.items():
        if given:
            raise ConfigError(
                field, "imuopt stability does not use it (it resamples the training subjects "
                "and searches with the masked scorer); drop it, or use imuopt select"
            )  # fmt: skip


def _cmd_show(args: argparse.Namespace) -> int:
    import numpy as np

    from placement.body.skeleton import Skeleton
    from placement.data.generator import ALL_ACTIVITIES, generate_motion
    from placement.plotting import stick_figure_strip

    if args.frames < 1:
        raise InputError(f"--frames must be at least 1 (figures in the strip); got {args.frames}")
    if not args.duration > 0:
        raise InputError(f"--duration must be a positive number of seconds; got {args.duration}")
    if args.clip:
        from placement.data.deepmimic import deepmimic_motions

        motion, body = deepmimic_motions([args.clip])[0], Skeleton()
    elif args.activity:
        if args.activity not in ALL_ACTIVITIES:
            raise KeyError(
                f"unknown activity {args.activity!r}; activities: {', '.join(ALL_ACTIVITIES)}"
            )
        rng = np.random.default_rng(args.seed)
        body = Skeleton.random(rng)
        motion = generate_motion(args.activity, body, rng, duration=args.duration)
    else:
        raise ValueError("name an ACTIVITY or a DeepMimic --clip")
    if args.perturb_degrees:
        from placement.data.augment import perturb_motion

        motion = perturb_motion(motion, args.perturb_degrees, seed=args.seed)
    stick_figure_strip(motion, body, args.out, n_frames=args.frames)
    print(f"wrote {args.out}")
    return 0


def _cmd_convert(args: argparse.Namespace) -> int:
    from placement.body.smpl import convert_smpl

    out = convert_smpl(args.src, args.dst)
    print(f"wrote {out}")
    return 0


def _cmd_benchmark(args: argparse.Namespace) -> int:
    import sys
    import warnings

    from benchmarks.config import load_config
    from benchmarks.harness import run_benchmark
    from benchmarks.report import write_results

    # a grid in an older form still runs; the command says how to write it now (Python
    # shows a library's DeprecationWarning to nobody by default)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", DeprecationWarning)
        config = load_config(args.config)
    for w in caught:
        if issubclass(w.category, DeprecationWarning):
            print(f"imuopt: note: {w.message}", file=sys.stderr)
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    if args.device not in (None, "auto"):
        from placement.compute import resolve_device

        resolve_device(args.device)  # refused before the grid starts
        config = config.with_compute(device=args.device)
    if args.executor is not None:
        config = config.with_compute(executor=args.executor)
    out = str(_writable_folder(args.out or f"results/{config.name}"))
    run_benchmark(config, out, progress=not args.quiet)
    paths = write_results(out)
    print(f"wrote {paths['md']} and {paths['csv']}")
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from benchmarks.report import write_report

    paths = write_report(args.results, by=args.by)
    print(f"wrote {paths['html']} and {paths['md']}")
    return 0


def _cmd_strategies(args: argparse.Namespace) -> int:
    rows = []
    for name in registry.names("strategy"):
        cls = registry.load("strategy", name)
        rows.append((name, cls.summary, cls.cost_hint))
    width = max(len(r[0]) for r in rows)
    for name, summary, cost in rows:
        print(f"{name:<{width}}  {summary}\n{'':<{width}}  cost: {cost}")
    return 0


def _add_other_commands(sub) -> None:
    from placement.data.extended_activities import ALL_ACTIVITIES

    sh = sub.add_parser("show", help="draw stick figures of a synthetic activity")
    sh.add_argument("activity", nargs="?", help=f"one of {', '.join(ALL_ACTIVITIES)}")
    sh.add_argument("--clip", help="a DeepMimic clip instead (walk, run, cartwheel, ...)")
    sh.add_argument("--out", default="activity.png", help="the PNG to write (default %(default)s)")
    sh.add_argument("--frames", type=int, default=8, help="figures in the strip (default 8)")
    sh.add_argument(
        "--duration", type=float, default=4.0, help="seconds of motion drawn (default 4)"
    )
    sh.add_argument("--seed", type=int, default=0, help="seed of the motion (default 0)")
    sh.add_argument(
        "--perturb-degrees",
        type=float,
        default=0.0,
        metavar="DEG",
        help="draw a smooth random variation of it instead, DEG degrees in size (the clip "
        "augmentation's, placement.data.augment.perturb_motion; seeded by --seed)",
    )
    sh.set_defaults(func=_cmd_show)

    cv = sub.add_parser("convert-smpl", help="rewrite an SMPL model file as a plain .npz")
    cv.add_argument("src", help="SMPL .pkl (chumpy or plain) or .npz")
    cv.add_argument("dst", help="output .npz")
    cv.set_defaults(func=_cmd_convert)

    bm = sub.add_parser("benchmark", help="run (or resume) a benchmark grid")
    from importlib.resources import files

    # the package's data files, read without importing the harness (and torch)
    configs = files("benchmarks").joinpath("configs").iterdir()
    shipped = ", ".join(sorted(p.name[:-5] for p in configs if p.name.endswith(".toml")))
    bm.add_argument(
        "config",
        help=f"a TOML grid (docs/benchmark-files.md), or a shipped one: {shipped}",
    )
    bm.add_argument("--out", help="results folder (default results/NAME)")
    bm.add_argument("--quiet", action="store_true", help="no progress bars")
    _add_compute_options(bm)
    _add_executor_option(bm)
    bm.set_defaults(func=_cmd_benchmark)

    rp = sub.add_parser("report", help="per-group placement report of a benchmark")
    rp.add_argument("results", help="a benchmark's results folder")
    rp.add_argument(
        "--by",
        default="activity",
        choices=["activity", "dataset", "subset"],
        help="one section per activity group (default), dataset entry or subject group; "
        "writes report-BY.html and report-BY.md into the results folder",
    )
    rp.set_defaults(func=_cmd_report)

    _add_deploy_commands(sub)
    _add_sheet_command(sub)

    st = sub.add_parser("strategies", help="list registered strategies and their cost")
    st.set_defaults(func=_cmd_strategies)
