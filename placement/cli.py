"""``imuopt``: the command-line interface.

imuopt select --k 6 --strategy ablation [--surrogate birnn|transformer] [--seed 0] [--out DIR]
imuopt show ACTIVITY --out strip.png
imuopt strategies
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import traceback
from pathlib import Path

from placement.core import registry
from placement.core.constraints import Constraints
from placement.core.errors import ImuoptError, InputError
from placement.core.io import atomic_write_text


def _json_option(value: str | None, option: str):
    """Parse a JSON-valued option, naming the option when the JSON is bad."""
    if not value:
        return None
    try:
        return json.loads(value)
    except json.JSONDecodeError as exc:
        raise InputError(
            f"{option} is not valid JSON ({exc.msg} at character {exc.pos}): {value!r}; quote "
            f"it for the shell, e.g. {option} '{{\"key\": 1}}'"
        ) from None


def _json_object(value: str | None, option: str) -> dict | None:
    parsed = _json_option(value, option)
    if parsed is not None and not isinstance(parsed, dict):
        raise InputError(f"{option} must be a JSON object ({{...}}); got {value!r}")
    return parsed


def _writable_folder(path: str, option: str = "--out") -> Path:
    """Create ``path`` if needed and prove it takes files, before any work is done."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise InputError(f"{option} {path!r} is a file, not a folder; choose a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f".imuopt-write-test-{os.getpid()}"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise InputError(
            f"{option} {path!r} cannot be written ({exc.strerror}); choose a folder you can "
            f"write to"
        ) from None
    return out


def _cmd_select(args: argparse.Namespace) -> int:
    from placement.api import select_sensors
    from placement.plotting import importance_bars

    dataset_params = _json_object(args.dataset_params, "--dataset-params")
    strategy_params = _json_object(args.strategy_params, "--strategy-params")
    train = _json_object(args.train, "--train")
    if args.train_sensors:
        train = {**(train or {}), "sensors": args.train_sensors}
    surrogate_params = _json_object(args.surrogate_params, "--surrogate-params")
    scorer_params = _json_object(args.scorer_params or args.retrain, "--scorer-params")
    constraints = _json_option(args.constraints, "--constraints")
    constraints = Constraints.from_dict(constraints)  # refuses lists, numbers, unknown keys
    if args.required or args.forbidden:
        d = constraints.to_dict()
        d["required"] = sorted(set(d["required"]) | set(args.required or ()))
        d["forbidden"] = sorted(set(d["forbidden"]) | set(args.forbidden or ()))
        constraints = Constraints.from_dict(d)
    budget = {"evaluations": args.budget} if args.budget is not None else None
    verify = _json_object(args.verify_params, "--verify-params")
    if args.verify is not None:
        verify = {**(verify or {}), "n": args.verify}
    out = _writable_folder(args.out)
    sel = select_sensors(
        args.k,
        args.strategy,
        dataset=args.dataset,
        surrogate=args.surrogate,
        seed=args.seed,
        size=args.size,
        any_subset=args.any_subset,
        window=args.window,
        stride=args.stride,
        normalization=args.normalization,
        split=tuple(args.split),
        dataset_params=dataset_params,
        strategy_params=strategy_params,
        train=train,
        surrogate_params=surrogate_params,
        constraints=constraints,
        budget=budget,
        scorer=args.scorer,
        retrain=scorer_params,
        body=args.body,
        pool=args.pool,
        cache_dir=args.cache_dir,
        progress=not args.quiet,
        verify=verify,
        device=args.device,
        precision=args.precision,
        window_store=args.window_store,
        sensors=args.sensors,
        draws=args.draws,
        objective=args.objective,
        nested=args.nested,
        zones=args.zones,
    )
    training = sel.config["surrogate_training"]
    if training["val_loss"] is not None:
        how = "loaded from cache" if training["cached"] else "trained"
        print(f"surrogate: {args.surrogate} ({how}, val loss {training['val_loss']:.5f})")
    print(f"strategy: {sel.strategy}, k={sel.k}, seed={sel.seed}, objective={sel.objective}")
    print(f"\nchosen sites: {', '.join(sel.sites)}\n")
    if sel.importances:
        print(sel.to_frame().to_string(float_format=lambda v: f"{v:.5f}"))
        print()
    print(sel.summary())
    from placement.conventions import CONVENTIONS

    # the scores above are scorer means: every validation window weighs the same
    print(CONVENTIONS["per_window"].describe())
    if sel.verification is not None:
        from placement.verify import verification_table

        print()
        print(verification_table(sel.verification))
        if list(sel.verification["search_choice"]) != list(sel.sites):
            print(f"  (the search chose {', '.join(sel.verification['search_choice'])})")
    if sel.nested is not None:
        from placement.nested import format_path

        print(f"\nupgrade path (each step adds one sensor; loss = nested - best {sel.strategy}):")
        print(format_path(sel.nested, sel.objective))
    print(f"\ncost: {sel.cost}")
    stem = f"selection-{sel.strategy}-{args.surrogate}-k{sel.k}-seed{sel.seed}"
    path = sel.save(out / f"{stem}.json")
    print(f"wrote {path}")
    if sel.nested is not None:
        from placement.plotting import nested_path_figure

        png = out / f"{stem}-nested.png"
        nested_path_figure(sel.nested, sel.objective, png)
        print(f"wrote {png}")
    if sel.importances:
        from placement.body.surface import known_sites
        from placement.plotting import body_heat_map

        sites = known_sites(sel.pool)
        if sites is not None:
            heat = out / f"{stem}-heatmap.png"
            body_heat_map(
                sel.importances, sites, heat, selected=sel.sites,
                title=f"{sel.strategy} importance ({args.surrogate})",
            )  # fmt: skip
            print(f"wrote {heat}")
        png = out / f"{stem}-importance.png"
        importance_bars(
            sel.importances, sel.sites, png, title=f"{sel.strategy} importance ({args.surrogate})"
        )
        print(f"wrote {png}")
    else:
        print(f"no importance chart: the {sel.strategy} strategy gives no per-site importances")
    return 0


def _cmd_stability(args: argparse.Namespace) -> int:
    from placement.api import stability
    from placement.plotting import importance_bars

    out = _writable_folder(args.out)
    result = stability(
        args.k,
        args.strategy,
        dataset=args.dataset,
        surrogate=args.surrogate,
        seed=args.seed,
        resamples=args.resamples,
        threshold=args.threshold,
        dataset_params=_json_object(args.dataset_params, "--dataset-params"),
        train=_json_object(args.train, "--train"),
        surrogate_params=_json_object(args.surrogate_params, "--surrogate-params"),
        strategy_params=_json_object(args.strategy_params, "--strategy-params"),
        cache_dir=args.cache_dir,
        progress=not args.quiet,
        device=args.device,
    )
    print(result.summary())
    stem = f"stability-{args.strategy}-{args.surrogate}-k{args.k}-seed{args.seed}"
    path = atomic_write_text(out / f"{stem}.json", json.dumps(result.to_dict(), indent=1))
    png = out / f"{stem}.png"
    importance_bars(
        result.frequencies,
        result.core,
        png,
        title=f"selection frequency over {args.resamples} resamples ({args.strategy})",
        ylabel="share of resamples choosing the site",
        selected_label="core",
    )
    print(f"wrote {path} and {png}")
    return 0


def _cmd_show(args: argparse.Namespace) -> int:
    import numpy as np

    from placement.body.skeleton import Skeleton
    from placement.data.generator import ALL_ACTIVITIES, generate_motion
    from placement.plotting import stick_figure_strip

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
    if args.perturb:
        from placement.data.augment import perturb_motion

        motion = perturb_motion(motion, args.perturb, seed=args.seed)
    stick_figure_strip(motion, body, args.out, n_frames=args.frames)
    print(f"wrote {args.out}")
    return 0


def _cmd_convert(args: argparse.Namespace) -> int:
    from placement.body.smpl import convert_smpl

    out = convert_smpl(args.src, args.dst)
    print(f"wrote {out}")
    return 0


def _cmd_benchmark(args: argparse.Namespace) -> int:
    from benchmarks.config import load_config
    from benchmarks.harness import run_benchmark
    from benchmarks.report import write_results

    config = load_config(args.config)
    if args.device != "auto":
        from dataclasses import replace

        from placement.compute import resolve_device

        resolve_device(args.device)  # refused before the grid starts
        config = replace(config, device=args.device)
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


def _positive_int(text: str) -> int:
    value = _int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer; got {text}")
    return value


def _at_least_two(text: str) -> int:
    value = _int(text)
    if value < 2:
        raise argparse.ArgumentTypeError(
            f"must be at least 2 (a winner and a runner-up); got {text}"
        )
    return value


def _non_negative_int(text: str) -> int:
    value = _int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer; got {text}")
    return value


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer; got {text!r}") from None


def _add_compute_options(p: argparse.ArgumentParser, precision: bool = False) -> None:
    p.add_argument(
        "--device",
        default="auto",
        help="auto (CUDA, then MPS, else CPU; default), cpu, cuda, cuda:N or mps",
    )
    if precision:
        p.add_argument(
            "--precision",
            default="fp32",
            choices=["fp32", "bf16", "fp16"],
            help="precision of training (autocast) and scoring (the network in that dtype); "
            "fp16 needs a GPU",
        )
    p.add_argument(
        "--threads",
        default=None,
        help="torch CPU threads: a number, or auto (default: $IMUOPT_THREADS, else the free cores)",
    )


def build_parser() -> argparse.ArgumentParser:
    from placement.data.generator import ALL_ACTIVITIES

    p = argparse.ArgumentParser(prog="imuopt", description="Data-driven IMU sensor placement.")
    p.add_argument(
        "--traceback",
        action="store_true",
        help="on an input error, show the full traceback (also: IMUOPT_TRACEBACK=1)",
    )
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("select", help="choose k sensor sites")
    s.add_argument("--k", type=int, default=6, help="number of sensors (default 6)")
    s.add_argument("--strategy", default="ablation", help="see `imuopt strategies`")
    s.add_argument("--surrogate", default="transformer", help="transformer or birnn")
    s.add_argument("--size", default="small", help="surrogate size preset: small or paper")
    s.add_argument(
        "--any-subset", action="store_true", help="train the surrogate with random site masks"
    )
    s.add_argument(
        "--dataset",
        default="synthetic",
        help="synthetic, amass:PATH, dip:PATH, totalcapture:PATH or deepmimic",
    )
    s.add_argument("--body", default=None, help="skeleton (default) or smpl:PATH (for AMASS)")
    s.add_argument("--dataset-params", help="JSON, e.g. '{\"n_subjects\": 4}'")
    s.add_argument("--strategy-params", help="JSON constructor arguments of the strategy")
    s.add_argument("--surrogate-params", help="JSON network overrides, e.g. '{\"layers\": 1}'")
    s.add_argument("--train", help="JSON TrainConfig fields, e.g. '{\"epochs\": 2}'")
    s.add_argument(
        "--pool",
        nargs="+",
        help="candidate sites (default: all), or a pool to synthesise: surface:N (N sites on "
        "the built-in body's surface), surface (all 480), vertices:N (N SMPL mesh vertices, "
        "AMASS with --body smpl:PATH), joints",
    )
    s.add_argument(
        "--zones",
        default=None,
        help="wearability zones, e.g. wrist,pocket,head,shoe (also upper_arm, chest, belt, "
        "shin; left_/right_ for one side): only these, at most one sensor per zone",
    )
    s.add_argument("--required", nargs="+", help="sites every placement must hold")
    s.add_argument("--forbidden", nargs="+", help="sites no placement may hold")
    s.add_argument(
        "--constraints", help="JSON Constraints (required, forbidden, groups, site_cost, max_cost)"
    )
    s.add_argument("--budget", type=_positive_int, help="maximum scorer evaluations (>= 1)")
    s.add_argument("--scorer", default="masked", help="a registered scorer: masked or retrain")
    s.add_argument(
        "--scorer-params",
        help='JSON options of the scorer, e.g. for retrain \'{"epochs": 3, "n_jobs": 2}\'',
    )
    s.add_argument("--retrain", help="the same as --scorer-params (older name)")
    s.add_argument("--window", type=_positive_int, default=64, help="window length, frames")
    s.add_argument("--stride", type=_positive_int, default=32, help="window stride, frames")
    s.add_argument(
        "--normalization",
        choices=("global", "root_relative"),
        default="global",
        help="input features: global (the paper's) or root_relative (TransPose's: relative "
        "to the pelvis sensor, which every placement then holds)",
    )
    s.add_argument(
        "--split",
        type=float,
        nargs=2,
        default=(0.2, 0.2),
        metavar=("VAL", "TEST"),
        help="fractions of subjects held out for validation and test (default 0.2 0.2)",
    )
    s.add_argument(
        "--verify",
        type=_at_least_two,
        metavar="N",
        help="verify by retraining: successive halving over the search's N best placements, "
        "then the winner against dip6 and all sites on held-out subjects, with statistics",
    )
    s.add_argument(
        "--verify-params",
        help='JSON VerifyConfig fields, e.g. \'{"seeds": [0, 1], "retrain_epochs": 3}\'',
    )
    s.add_argument("--seed", type=_non_negative_int, default=0)
    s.add_argument("--out", default="imuopt-out", help="output folder (JSON, PNG)")
    s.add_argument("--cache-dir", default=None, help="trained-model cache ('' disables)")
    s.add_argument(
        "--objective",
        default="loc_rot_err",
        help="metric to minimise, or a robust form: cvar:METRIC (worst 10%% of windows), "
        "drop_mean:METRIC / drop_worst:METRIC (one sensor dropped); default loc_rot_err",
    )
    s.add_argument(
        "--nested",
        action="store_true",
        help="also build the upgrade path 1..k (each step adds one sensor) and its loss "
        "against the best placement of each size",
    )
    s.add_argument(
        "--sensors",
        default=None,
        metavar="SPEC",
        help="score on real sensors: a profile (xsens, watch, phone_pocket, earbud) or "
        "'xsens,left_wrist=watch,...' per site (default: ideal signals)",
    )
    s.add_argument(
        "--train-sensors",
        default=None,
        metavar="SPEC",
        help="train the surrogate on real sensors too (augmentation; same form as --sensors)",
    )
    s.add_argument(
        "--draws", type=_positive_int, default=1, help="error-model draws to score on (R)"
    )
    s.add_argument(
        "--window-store",
        default=None,
        metavar="DIR",
        help="write the windows' frames to DIR and train from them memory-mapped (for "
        "collections larger than memory; same results)",
    )
    s.add_argument("--quiet", action="store_true", help="no progress bars")
    _add_compute_options(s, precision=True)
    s.set_defaults(func=_cmd_select)

    sb = sub.add_parser("stability", help="selection frequency over resampled training subjects")
    sb.add_argument("--k", type=_positive_int, default=6)
    sb.add_argument("--strategy", default="ablation")
    sb.add_argument("--surrogate", default="transformer")
    sb.add_argument("--resamples", type=_at_least_two, default=10)
    sb.add_argument("--threshold", type=float, default=0.8, help="frequency of a core site")
    sb.add_argument("--dataset", default="synthetic")
    sb.add_argument("--dataset-params")
    sb.add_argument("--strategy-params")
    sb.add_argument("--surrogate-params")
    sb.add_argument("--train")
    sb.add_argument("--seed", type=_non_negative_int, default=0)
    sb.add_argument("--out", default="imuopt-out")
    sb.add_argument("--cache-dir", default=None)
    sb.add_argument("--quiet", action="store_true")
    _add_compute_options(sb)
    sb.set_defaults(func=_cmd_stability)

    sh = sub.add_parser("show", help="draw stick figures of a synthetic activity")
    sh.add_argument("activity", nargs="?", help=f"one of {', '.join(ALL_ACTIVITIES)}")
    sh.add_argument("--clip", help="a DeepMimic clip instead (walk, run, cartwheel, ...)")
    sh.add_argument("--out", default="activity.png")
    sh.add_argument("--frames", type=int, default=8)
    sh.add_argument("--duration", type=float, default=4.0)
    sh.add_argument("--seed", type=int, default=0)
    sh.add_argument(
        "--perturb",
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
    bm.add_argument("config", help="a TOML file, or a shipped config: quick, full")
    bm.add_argument("--out", help="results folder (default results/NAME)")
    bm.add_argument("--quiet", action="store_true")
    _add_compute_options(bm)
    bm.set_defaults(func=_cmd_benchmark)

    rp = sub.add_parser("report", help="per-group placement report of a benchmark")
    rp.add_argument("results", help="a benchmark's results folder")
    rp.add_argument("--by", default="activity", choices=["activity", "dataset", "subset"])
    rp.set_defaults(func=_cmd_report)

    st = sub.add_parser("strategies", help="list registered strategies and their cost")
    st.set_defaults(func=_cmd_strategies)
    return p


#: What counts as the user's mistake: one line and exit 2.  Anything else (a TypeError from
#: a bug, say) keeps its traceback.
USER_ERRORS = (ImuoptError, ValueError, KeyError, FileNotFoundError, ImportError)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if hasattr(args, "threads"):
            # --threads, else $IMUOPT_THREADS, else the cores free now: torch's one thread per
            # core spins against other processes on a busy machine
            from placement.compute import command_threads

            with command_threads(args.threads):
                return args.func(args)
        return args.func(args)
    except USER_ERRORS as exc:
        if args.traceback or os.environ.get("IMUOPT_TRACEBACK"):
            traceback.print_exc()
        msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        print(f"imuopt: error: {msg}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
