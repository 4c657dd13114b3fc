"""``imuopt``: the command-line interface.

imuopt select --k 6 --strategy ablation [--surrogate birnn|transformer] [--seed 0] [--out DIR]
imuopt show ACTIVITY --out strip.png
imuopt strategies
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from . import registry


def _cmd_select(args: argparse.Namespace) -> int:
    from .api import select_sensors
    from .plotting import importance_bars

    dataset_params = json.loads(args.dataset_params) if args.dataset_params else None
    strategy_params = json.loads(args.strategy_params) if args.strategy_params else None
    train = json.loads(args.train) if args.train else None
    surrogate_params = json.loads(args.surrogate_params) if args.surrogate_params else None
    constraints = json.loads(args.constraints) if args.constraints else {}
    if args.required:
        constraints["required"] = args.required
    if args.forbidden:
        constraints["forbidden"] = args.forbidden
    budget = {"evaluations": args.budget} if args.budget else None
    retrain = json.loads(args.retrain) if args.retrain else None
    sel = select_sensors(
        args.k,
        args.strategy,
        dataset=args.dataset,
        surrogate=args.surrogate,
        seed=args.seed,
        size=args.size,
        any_subset=args.any_subset,
        dataset_params=dataset_params,
        strategy_params=strategy_params,
        train=train,
        surrogate_params=surrogate_params,
        constraints=constraints or None,
        budget=budget,
        scorer=args.scorer,
        retrain=retrain,
        body=args.body,
        pool=args.pool,
        cache_dir=args.cache_dir,
        progress=not args.quiet,
    )
    training = sel.config["surrogate_training"]
    print(
        f"surrogate: {args.surrogate} ({'loaded from cache' if training['cached'] else 'trained'}"
        f", val loss {training['val_loss']:.5f})"
    )
    print(f"strategy: {sel.strategy}, k={sel.k}, seed={sel.seed}, objective={sel.objective}")
    print(f"\nchosen sites: {', '.join(sel.sites)}\n")
    if sel.importances:
        print(sel.to_frame().to_string(float_format=lambda v: f"{v:.5f}"))
        print()
    print(sel.summary(("loc_rot_err", "global_rot_err", "sip_err", "ang_err", "pos_err")))
    print(f"\ncost: {sel.cost}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    stem = f"selection-{sel.strategy}-{args.surrogate}-k{sel.k}-seed{sel.seed}"
    path = sel.save(out / f"{stem}.json")
    print(f"wrote {path}")
    if sel.importances:
        png = out / f"{stem}-importance.png"
        importance_bars(
            sel.importances, sel.sites, png, title=f"{sel.strategy} importance ({args.surrogate})"
        )
        print(f"wrote {png}")
    return 0


def _cmd_show(args: argparse.Namespace) -> int:
    import numpy as np

    from .activities import ACTIVITIES, generate_motion
    from .plotting import stick_figure_strip
    from .skeleton import Skeleton

    if args.clip:
        from .deepmimic import deepmimic_motions

        motion, body = deepmimic_motions([args.clip])[0], Skeleton()
    elif args.activity:
        if args.activity not in ACTIVITIES:
            raise KeyError(
                f"unknown activity {args.activity!r}; activities: {', '.join(ACTIVITIES)}"
            )
        rng = np.random.default_rng(args.seed)
        body = Skeleton.random(rng)
        motion = generate_motion(args.activity, body, rng, duration=args.duration)
    else:
        raise ValueError("name an ACTIVITY or a DeepMimic --clip")
    stick_figure_strip(motion, body, args.out, n_frames=args.frames)
    print(f"wrote {args.out}")
    return 0


def _cmd_convert(args: argparse.Namespace) -> int:
    from .smpl import convert_smpl

    out = convert_smpl(args.src, args.dst)
    print(f"wrote {out}")
    return 0


def _cmd_benchmark(args: argparse.Namespace) -> int:
    from benchmarks.config import load_config
    from benchmarks.harness import run_benchmark
    from benchmarks.report import write_results

    config = load_config(args.config)
    out = args.out or f"results/{config.name}"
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


def build_parser() -> argparse.ArgumentParser:
    from .activities import ACTIVITIES

    p = argparse.ArgumentParser(prog="imuopt", description="Data-driven IMU sensor placement.")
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
    s.add_argument("--pool", nargs="+", help="candidate sites (default: all)")
    s.add_argument("--required", nargs="+", help="sites every placement must hold")
    s.add_argument("--forbidden", nargs="+", help="sites no placement may hold")
    s.add_argument(
        "--constraints", help="JSON Constraints (required, forbidden, groups, site_cost, max_cost)"
    )
    s.add_argument("--budget", type=int, help="maximum scorer evaluations")
    s.add_argument("--scorer", default="masked", choices=["masked", "retrain"])
    s.add_argument("--retrain", help='JSON retraining options, e.g. \'{"epochs": 3, "n_jobs": 2}\'')
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--out", default="imuopt-out", help="output folder (JSON, PNG)")
    s.add_argument("--cache-dir", default=None, help="trained-model cache ('' disables)")
    s.add_argument("--quiet", action="store_true", help="no progress bars")
    s.set_defaults(func=_cmd_select)

    sh = sub.add_parser("show", help="draw stick figures of a synthetic activity")
    sh.add_argument("activity", nargs="?", help=f"one of {', '.join(ACTIVITIES)}")
    sh.add_argument("--clip", help="a DeepMimic clip instead (walk, run, cartwheel, ...)")
    sh.add_argument("--out", default="activity.png")
    sh.add_argument("--frames", type=int, default=8)
    sh.add_argument("--duration", type=float, default=4.0)
    sh.add_argument("--seed", type=int, default=0)
    sh.set_defaults(func=_cmd_show)

    cv = sub.add_parser("convert-smpl", help="rewrite an SMPL model file as a plain .npz")
    cv.add_argument("src", help="SMPL .pkl (chumpy or plain) or .npz")
    cv.add_argument("dst", help="output .npz")
    cv.set_defaults(func=_cmd_convert)

    bm = sub.add_parser("benchmark", help="run (or resume) a benchmark grid")
    bm.add_argument("config", help="a TOML file, or a shipped config: quick, full")
    bm.add_argument("--out", help="results folder (default results/NAME)")
    bm.add_argument("--quiet", action="store_true")
    bm.set_defaults(func=_cmd_benchmark)

    rp = sub.add_parser("report", help="per-group placement report of a benchmark")
    rp.add_argument("results", help="a benchmark's results folder")
    rp.add_argument("--by", default="activity", choices=["activity", "dataset", "subset"])
    rp.set_defaults(func=_cmd_report)

    st = sub.add_parser("strategies", help="list registered strategies and their cost")
    st.set_defaults(func=_cmd_strategies)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, KeyError, TypeError, FileNotFoundError, ImportError) as exc:
        msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        print(f"imuopt: error: {msg}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
