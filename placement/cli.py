"""``imuopt``: the command-line interface (every command and option: docs/cli.md).

imuopt select --k 6 [--strategy forward] [--config run.toml] [--set PATH=VALUE ...] [--out DIR]
imuopt config [same options]            # the resolved run as a commented TOML run file
imuopt stability | benchmark | report | train | export | calibrate | predict | show |
       convert-smpl | strategies
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import traceback
from pathlib import Path

from placement.core import registry
from placement.core.errors import ConfigError, ImuoptError, InputError
from placement.core.io import atomic_write_text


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


#: The common flags of ``select`` and ``config``: each sets one run-file field.
FLAG_FIELDS = {
    "k": "problem.k",
    "strategy": "strategy.name",
    "dataset": "data.source",
    "body": "data.body",
    "surrogate": "surrogate.architecture",
    "scorer": "scorer.kind",
    "objective": "scorer.objective",
    "zones": "problem.zones",
    "budget": "problem.budget.evaluations",
    "sensors": "data.sensors",
    "seed": "problem.seed",
    "device": "compute.device",
    "precision": "compute.precision",
    "threads": "compute.threads",
    "cache_dir": "compute.cache_dir",
    "executor": "compute.executor",
    "storage": "strategy.params.storage",
    "verify": "verify.n",
}


def run_config_from_args(args: argparse.Namespace):
    """The :class:`~placement.config.RunConfig` of a ``select``/``config`` command line:
    ``--config``, then each ``--set``, then the flags given."""
    from placement.runfile import load_run

    fields = {path: getattr(args, flag) for flag, path in FLAG_FIELDS.items()}
    fields = {path: value for path, value in fields.items() if value is not None}
    if args.pool:
        fields["problem.pool"] = args.pool
    if args.nested:
        fields["nested"] = True
    if args.surrogates is not None:
        fields["surrogates"] = args.surrogates
    if args.quiet:
        fields["compute.progress"] = False
    config = load_run(args.config, args.set or (), fields)
    if args.required or args.forbidden:
        from dataclasses import replace

        c = dict(config.problem.constraints)
        for key in ("required", "forbidden"):
            c[key] = sorted(set(c.get(key, ())) | set(getattr(args, key) or ()))
        config = replace(config, problem=replace(config.problem, constraints=c))
    return config


def _cmd_config(args: argparse.Namespace) -> int:
    from placement.runfile import resolved_toml

    print(resolved_toml(run_config_from_args(args)), end="")
    return 0


def _cmd_select(args: argparse.Namespace) -> int:
    from placement.api import run
    from placement.runfile import resolved_toml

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
    from placement.api import stability
    from placement.plotting import importance_bars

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
    from placement.config import ScorerConfig, SearchProblem
    from placement.core.errors import ConfigError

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
    from dataclasses import replace

    from benchmarks.config import load_config
    from benchmarks.harness import run_benchmark
    from benchmarks.report import write_results

    config = load_config(args.config)
    if args.device not in (None, "auto"):
        from placement.compute import resolve_device

        resolve_device(args.device)  # refused before the grid starts
        config = replace(config, device=args.device)
    if args.executor is not None:
        config = replace(config, executor=args.executor)
    out = str(_writable_folder(args.out or f"results/{config.name}"))
    run_benchmark(config, out, progress=not args.quiet)
    paths = write_results(out)
    print(f"wrote {paths['md']} and {paths['csv']}")
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    from placement.config import RunConfig
    from placement.deploy import train_bundle

    run, sites = {}, args.sites
    if args.source is not None:
        from placement.runfile import read_run_file

        try:
            run = read_run_file(args.source)
        except ConfigError as exc:
            raise ConfigError("--from", exc.problem) from None
        if sites is None and Path(args.source).suffix == ".json":
            sites = json.loads(Path(args.source).read_text()).get("sites")
    if not sites:
        raise InputError("name the placement: --from selection.json, or --sites SITE ...")
    compute = dict(run.get("compute", {}), progress=not args.quiet)
    if args.device is not None:
        compute["device"] = args.device
    surrogate = dict(run.get("surrogate", {}))
    for key, value in (("architecture", args.surrogate), ("size", args.size)):
        if value is not None:
            surrogate[key] = value
    config = RunConfig.from_dict({**run, "compute": compute, "surrogate": surrogate})
    pairs = (("epochs", args.epochs), ("sensors", args.train_sensors))
    train = {k: v for k, v in pairs if v is not None}
    out = _writable_folder(args.out)
    bundle = train_bundle(sites, config, train=train, causal=args.causal, progress=not args.quiet)
    bundle.save(out)
    t = bundle.test
    e = t["loc_rot_err"]
    print(f"sites: {', '.join(bundle.sites)}" + (" (causal model)" if bundle.causal else ""))
    print(
        f"held-out test ({t['windows']} windows, {len(t['subjects'])} subjects): loc_rot_err "
        f"{e['mean']:.2f}° [{e['low']:.2f}, {e['high']:.2f}] (95 % CI over sequences)"
    )
    print(f"wrote {out} (imuopt export {out} --format onnx exports it)")
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from placement.deploy import load_bundle
    from placement.deploy.export import export

    bundle = load_bundle(args.bundle)
    done = export(bundle, args.format, args.out)
    print(
        f"wrote {done['path']} ({args.format}); largest difference from PyTorch on "
        f"{done['windows']} test windows: {done['max_abs_diff']:.2g}"
    )
    return 0


def _cmd_sheet(args: argparse.Namespace) -> int:
    from placement.deploy.sheet import print_pdf, write_sheet

    page = write_sheet(args.source, args.out)
    print(f"wrote {page}")
    if args.pdf:
        shown = print_pdf(page, args.pdf)
        for error in shown["console_errors"]:
            print(f"browser console: {error}", file=sys.stderr)
        print(f"wrote {args.pdf} (printed by headless Chromium)")
    return 0


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from placement.deploy import load_bundle
    from placement.deploy.calibration import calibrate
    from placement.deploy.predict import rest_orientations
    from placement.deploy.recording import Conventions, read_recording, read_samples

    bundle, conv = load_bundle(args.bundle), Conventions.from_args(args)
    if Path(args.out).is_dir():
        raise InputError(f"--out {args.out!r} is a folder; name the calibration file")
    tpose = read_recording(args.tpose, bundle.sites, bundle.fps, conv)
    if args.reset_heading is not None:
        return _heading_reset(args, bundle, tpose)
    reference = None
    if args.reference is not None:
        names = tuple(read_samples(args.reference))
        if len(names) != 1:
            raise InputError(f"{args.reference}: a reference recording holds one sensor; "
                             f"it holds {list(names)}")  # fmt: skip
        reference = read_recording(args.reference, names, bundle.fps, conv)
    rest = rest_orientations(bundle, args.pose)
    joints = [m["joint"] for m in bundle.mounting]
    try:
        cal = calibrate(
            tpose,
            rest,
            reference,
            up=conv.up_vector,
            pose=args.pose,
            joints=joints,
            heading=args.heading,
            mounting=bundle.mounting_key(),
        )
    except InputError as exc:  # what was wrong with the pose: name its recording
        raise InputError(f"{args.tpose}: {exc}") from None
    for note in tpose.notes:
        print(f"note: {note}")
    print(f"heading: {cal.heading}")
    print(f"wrote {cal.save(args.out)} ({len(cal.sites)} sensors, from a held {cal.pose})")
    return 0


def _heading_reset(args: argparse.Namespace, bundle, standing) -> int:
    from placement.deploy.calibration import Calibration, reset_heading
    from placement.deploy.predict import rest_orientations

    joints = [m["joint"] for m in bundle.mounting]
    cal = Calibration.load(args.reset_heading)
    cal.check_bundle(bundle, args.reset_heading)
    cal, turned = reset_heading(cal, standing, rest_orientations(bundle), joints)
    print(f"wrote {cal.save(args.out)}: the heading of {args.reset_heading} turned by "
          f"{turned:+.1f}° (mountings kept)")  # fmt: skip
    return 0


def _cmd_predict(args: argparse.Namespace) -> int:
    import numpy as np

    from placement.deploy import load_bundle
    from placement.deploy.calibration import Calibration
    from placement.deploy.predict import features, onnx_runner, predict_frames, to_amass
    from placement.deploy.recording import Conventions, read_recording

    bundle, conv = load_bundle(args.bundle), Conventions.from_args(args)
    run = onnx_runner(args.onnx, bundle=bundle) if args.onnx else None  # checked: this bundle's
    cal = Calibration.load(args.calibration)
    cal.check_bundle(bundle, args.calibration)
    rec = read_recording(args.recording, bundle.sites, bundle.fps, conv)
    out = _writable_folder(args.out)  # after the checks: a refused recording writes nothing
    x = features(bundle, *cal.apply(rec))
    rotations = predict_frames(bundle, x, run)
    for note in rec.notes:
        print(f"note: {note}")
    path = out / "poses.npz"
    np.savez(path, **to_amass(rotations, bundle.fps))
    print(f"wrote {path} ({len(rotations)} frames at {bundle.fps:g} Hz, AMASS layout)")
    if args.bvh:
        from placement.deploy.bvh import write_bvh

        print(f"wrote {write_bvh(out / 'poses.bvh', rotations, bundle.fps)}")
    if args.animation:
        from placement.plotting import pose_animation

        print(f"wrote {pose_animation(rotations, bundle.fps, out / 'poses.gif')}")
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


def _int_at_least(low: int, meaning: str):
    """An argparse type: an integer of at least ``low``, refused as not ``meaning``."""

    def parse(text: str) -> int:
        value = _int(text)
        if value < low:
            raise argparse.ArgumentTypeError(f"must be {meaning}; got {text}")
        return value

    return parse


_positive_int = _int_at_least(1, "a positive integer")
_at_least_two = _int_at_least(2, "at least 2 (a winner and a runner-up)")
_non_negative_int = _int_at_least(0, "a non-negative integer")


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer; got {text!r}") from None


def _add_executor_option(p: argparse.ArgumentParser) -> None:
    from placement.executors import executor_forms

    p.add_argument(
        "--executor",
        help=f"where the retrain scorer's, a verification's and a benchmark grid's trainings "
        f"run: {executor_forms()} (default local; docs/howto/cluster.md)",
    )


def _add_compute_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--device",
        default=None,
        help="auto (CUDA, then MPS, else CPU; default), cpu, cuda, cuda:N or mps",
    )
    p.add_argument(
        "--threads",
        default=None,
        type=lambda text: int(text) if text.isdigit() else text,
        help="torch CPU threads: a number; auto (default: $IMUOPT_THREADS, else every usable "
        "core, so a run's answer does not depend on the machine's load); or free (the cores "
        "free now: faster on a busy machine, but the surrogate then depends on the load)",
    )


def _add_follow_up_options(p: argparse.ArgumentParser) -> None:
    """What a run does after its search: verify, the nested path, other surrogates."""
    p.add_argument(
        "--verify",
        type=_int,
        metavar="N",
        help="verify by retraining: successive halving over the search's N best placements, "
        "then the winner against dip6 (where the pool holds its sites) and all sites on "
        "held-out subjects, with statistics (default: no verification)",
    )
    p.add_argument(
        "--nested",
        action="store_true",
        help="also build the upgrade path 1..k, each size's best placement holding the one "
        "before it (the error-against-k figure: how many sensors are worth it)",
    )
    p.add_argument(
        "--surrogates",
        type=_int,
        metavar="N",
        help="repeat the search on N surrogates trained with different seeds and report how "
        "often each site is chosen or near-best (default 1: the run's own)",
    )


def _add_search_options(search) -> None:
    """How a run searches: strategy, surrogate, scorer, objective, budget, Optuna storage."""
    search.add_argument(
        "--strategy",
        help="see `imuopt strategies` (default forward; ablation is the paper's method)",
    )
    search.add_argument("--surrogate", help="transformer (default) or birnn")
    search.add_argument(
        "--scorer",
        help="how a placement is scored: masked (default: the surrogate with the other sites' "
        "inputs zeroed, one pass), finetune (the surrogate briefly tuned per placement) or "
        "retrain (a model trained per placement: slowest, no surrogate bias)",
    )
    search.add_argument(
        "--objective",
        help="metric to minimise (default loc_rot_err), or a robust form: cvar:METRIC (worst "
        "10%% of windows), drop_mean:METRIC / drop_worst:METRIC (one sensor dropped)",
    )
    search.add_argument(
        "--budget", type=_int, help="maximum scorer evaluations (>= 1; default: no limit)"
    )
    search.add_argument(
        "--storage",
        metavar="URL",
        help="the Optuna strategy's shared study: postgresql://USER@HOST/DB (workers on many "
        "machines; a dead worker's trial is retried) or journal:PATH (one filesystem)",
    )


def _add_run_options(p: argparse.ArgumentParser) -> None:
    """The options that make a run configuration: a run file, overrides, the common flags,
    in groups (what to solve, how to search, what follows, where it computes).  Every
    default is ``None``: a flag left out keeps the run file's value (or its default)."""
    src = p.add_argument_group("run file and overrides")
    src.add_argument(
        "--config",
        metavar="FILE",
        help="a run file (TOML; `imuopt config` prints one) or a selection JSON to rerun "
        "(default: none, the built-in defaults)",
    )
    src.add_argument(
        "--set",
        action="append",
        metavar="PATH=VALUE",
        help="override one field, e.g. --set data.params.n_subjects=4 --set "
        "surrogate.train.epochs=2 (repeatable; see `imuopt config` for every field)",
    )
    problem = p.add_argument_group("the problem: data, sites, constraints")
    problem.add_argument("--k", type=_int, help="number of sensors (default 6)")
    problem.add_argument(
        "--dataset",
        help="synthetic (default), bvh:PATH or mvnx:PATH (your motion capture), "
        "arrays:FILE.npz, amass:PATH, dip:PATH, totalcapture:PATH, deepmimic",
    )
    problem.add_argument("--body", help="skeleton (default) or smpl:PATH (for AMASS)")
    problem.add_argument(
        "--pool",
        nargs="+",
        help="candidate sites (default: all), or a pool to synthesise: surface:N (N of the "
        "built-in body's 480 surface sites), surface, vertices:N (SMPL mesh vertices, AMASS "
        "with --body smpl:PATH), joints",
    )
    problem.add_argument(
        "--zones",
        help="wearability zones, e.g. wrist,pocket,head,shoe (also upper_arm, chest, belt, "
        "shin; left_/right_ for one side): only these, at most one sensor per sided zone",
    )
    problem.add_argument("--required", nargs="+", help="sites every placement must hold")
    problem.add_argument("--forbidden", nargs="+", help="sites no placement may hold")
    problem.add_argument(
        "--sensors",
        metavar="SPEC",
        help="score on real sensors: a profile (xsens, watch, phone_pocket, earbud) or "
        "'xsens,left_wrist=watch,...' per site (default: ideal signals)",
    )
    problem.add_argument("--seed", type=_int, help="seed of the whole run (default 0)")
    _add_search_options(p.add_argument_group("the search: strategy, surrogate, scorer"))
    _add_follow_up_options(p.add_argument_group("after the search"))
    compute = p.add_argument_group("where it computes")
    compute.add_argument(
        "--precision", choices=["fp32", "bf16", "fp16"], help="fp32 (default); fp16 needs a GPU"
    )
    compute.add_argument(
        "--cache-dir",
        help="the cache of trained models and generated data (default: $IMUOPT_CACHE, else "
        "~/.cache/imuoptimize; '' disables)",
    )
    compute.add_argument("--quiet", action="store_true", help="no progress bars")
    _add_compute_options(compute)
    _add_executor_option(compute)


def build_parser() -> argparse.ArgumentParser:
    import placement

    p = argparse.ArgumentParser(prog="imuopt", description="Data-driven IMU sensor placement.")
    p.add_argument("--version", action="version", version=f"imuopt {placement.__version__}")
    p.add_argument(
        "--traceback",
        action="store_true",
        help="on an input error, show the full traceback (also: IMUOPT_TRACEBACK=1)",
    )
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser(
        "select",
        help="choose k sensor sites",
        description="Choose k sensor sites: train a surrogate pose model on the data, search "
        "the pool with a strategy, and write the selection (JSON), its run file (TOML) and "
        "figures (PNG).",
    )
    _add_run_options(s)
    s.add_argument(
        "--out", default="imuopt-out", help="output folder (JSON, TOML, PNG; default imuopt-out)"
    )
    s.set_defaults(func=_cmd_select)

    c = sub.add_parser(
        "config", help="print the resolved run configuration as a commented TOML run file"
    )
    _add_run_options(c)
    c.set_defaults(func=_cmd_config)

    sb = sub.add_parser(
        "stability",
        help="selection frequency over resampled training subjects",
        description="Repeat the selection on surrogates trained on bootstrap resamples of the "
        "training subjects, and report how often each site is chosen.",
    )
    _add_run_options(sb)
    sb.add_argument(
        "--resamples", type=_at_least_two, default=10, help="resamples (>= 2; default 10)"
    )
    sb.add_argument(
        "--threshold", type=float, default=0.8, help="frequency of a core site (default 0.8)"
    )
    sb.add_argument("--out", default="imuopt-out", help="output folder (default imuopt-out)")
    sb.set_defaults(func=_cmd_stability)
    _add_other_commands(sub)
    for choice in sub._choices_actions:  # each command's page opens with its one line
        command = sub.choices[choice.dest]
        if not command.description:
            command.description = choice.help[0].upper() + choice.help[1:] + "."
        command.epilog = "Every command and option: docs/cli.md; run files: docs/run-files.md."
    return p


def _add_deploy_commands(sub) -> None:
    """train, export, calibrate, predict: from a placement to a worn system."""
    from placement.deploy.recording import add_convention_options

    tr = sub.add_parser(
        "train", help="train, test and bundle the deployment pose model of a placement"
    )
    tr.add_argument(
        "--from",
        dest="source",
        metavar="FILE",
        help="a selection JSON (its sites and run) or a run file (then give --sites)",
    )
    tr.add_argument("--sites", nargs="+", help="the placement (default: the selection's)")
    tr.add_argument("--surrogate", help="architecture (default: the run's)")
    tr.add_argument("--size", choices=["small", "paper"], help="network size (default: the run's)")
    tr.add_argument("--epochs", type=int, help="training epochs (default 60, patience 10)")
    tr.add_argument(
        "--train-sensors", metavar="SPEC", help="train on a sensor profile's errors, e.g. xsens"
    )
    tr.add_argument(
        "--causal",
        action="store_true",
        help="a causal model: each pose from its frame and earlier ones only, for live use "
        "with no latency (docs/howto/deploy.md: its accuracy cost)",
    )
    tr.add_argument("--out", default="bundle", help="the bundle folder to write (default bundle)")
    tr.add_argument("--quiet", action="store_true", help="no progress bars")
    _add_compute_options(tr)
    tr.set_defaults(func=_cmd_train)

    ex = sub.add_parser("export", help="export a bundle's model to ONNX or TorchScript")
    ex.add_argument("bundle", help="a bundle folder (`imuopt train` writes one)")
    ex.add_argument("--format", choices=registry.names("exporter"), default="onnx",
                    help="the registered exporter to write with (default onnx)")  # fmt: skip
    ex.add_argument("--out", help="the file to write (default: model.onnx, model.pt, ... in it)")
    ex.set_defaults(func=_cmd_export)

    _add_calibrate_command(sub)

    pr = sub.add_parser("predict", help="poses from a calibrated recording")
    pr.add_argument("bundle", help="the bundle the sensors feed (`imuopt train` writes one)")
    pr.add_argument("recording", help="CSV or npz (docs/howto/deploy.md: the format)")
    pr.add_argument("--calibration", required=True, help="from `imuopt calibrate`")
    pr.add_argument("--onnx", help="run this exported model (ONNX Runtime) instead of PyTorch")
    pr.add_argument("--out", default="prediction", help="folder for poses.npz (default prediction)")
    pr.add_argument(
        "--animation", action="store_true", help="also a stick-figure animation (poses.gif)"
    )
    pr.add_argument("--bvh", action="store_true", help="also a BVH file (poses.bvh)")
    add_convention_options(pr)
    pr.set_defaults(func=_cmd_predict)


def _add_calibrate_command(sub) -> None:
    from placement.deploy.recording import add_convention_options

    ca = sub.add_parser("calibrate", help="calibrate real sensors from a held T- or N-pose")
    ca.add_argument("bundle", help="the bundle the sensors feed")
    ca.add_argument(
        "tpose",
        help="a recording of every sensor in the pose (with --reset-heading: standing, "
        "facing forward), held still",
    )
    ca.add_argument("--reference", help="one sensor held along the body's axes (x left, y up, "
                    "z forward): the heading")  # fmt: skip
    ca.add_argument(
        "--heading",
        choices=["check", "arms", "recorded"],
        default="check",
        help="without --reference: check the recording's heading against the arm sensors and "
        "refuse a disagreement (default), take the arm sensors' heading (arms), or assume "
        "the recording's unchecked (recorded)",
    )
    ca.add_argument("--out", default="calibration.json", help="default calibration.json")
    ca.add_argument(
        "--reset-heading",
        metavar="CALIBRATION",
        help="instead of calibrating anew: keep CALIBRATION's mountings and turn its heading "
        "so that the subject of the recording (standing still, facing forward) faces forward",
    )
    ca.add_argument(
        "--pose",
        choices=["tpose", "npose"],
        default="tpose",
        help="the held pose: T-pose (default) or N-pose (arms at the sides)",
    )
    add_convention_options(ca)
    ca.set_defaults(func=_cmd_calibrate)


def _add_sheet_command(sub) -> None:
    sh = sub.add_parser("sheet", help="the mounting sheet of a bundle or selection (HTML, PDF)")
    sh.add_argument("source", help="a bundle folder or a selection JSON")
    sh.add_argument("--out", default="sheet.html", help="the HTML page (default sheet.html)")
    sh.add_argument("--pdf", metavar="FILE", help="also print it to FILE (headless Chromium)")
    sh.set_defaults(func=_cmd_sheet)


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


#: What counts as the user's mistake: one line and exit 2.  Anything else (a TypeError from
#: a bug, say) keeps its traceback.
USER_ERRORS = (ImuoptError, ValueError, KeyError, FileNotFoundError, ImportError)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if hasattr(args, "threads"):
            # one count for the whole command, resolved once: --threads, else $IMUOPT_THREADS,
            # else every usable core (a fixed count: the answer must not follow the load)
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
