"""The commands from a placement to a worn system: ``train``, ``export``, ``sheet``,
``calibrate`` and ``predict``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from placement.cli.options import _add_compute_options, _writable_folder
from placement.core import registry
from placement.core.errors import ConfigError, InputError


def _cmd_train(args: argparse.Namespace) -> int:
    from placement.deploy import train_bundle
    from placement.run.config import RunConfig

    run, sites = {}, args.sites
    if args.source is not None:
        from placement.run.runfile import read_run_file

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
