"""Replay a recording through ``PoseStream`` as if it were live, and report the pose rate
and latency.

    python examples/live_replay.py BUNDLE RECORDING.csv --calibration calibration.json \
        [--onnx model.onnx] [--latency FRAMES] [--hop N] [--speed 1.0] [conventions as for imuopt]

Samples are pushed in time order, one timestamp at a time, waiting between them so that the
replay runs at ``--speed`` times real time (0: as fast as it can, to measure throughput).
Printed: poses made, poses per second of wall time, the stated latency (frames the model
waits for, at its rate) and the compute time per pose.
"""

from __future__ import annotations

import argparse
import sys
import time

from placement.deploy import load_bundle
from placement.deploy.calibration import Calibration
from placement.deploy.predict import onnx_runner
from placement.deploy.recording import (
    Conventions,
    add_convention_options,
    check_clocks,
    read_samples,
)
from placement.deploy.stream import PoseStream


def replay(args: argparse.Namespace) -> dict[str, float]:
    bundle = load_bundle(args.bundle)
    conv = Conventions.from_args(args)
    runner = onnx_runner(args.onnx, bundle=bundle) if args.onnx else None
    stream = PoseStream(bundle, Calibration.load(args.calibration), latency=args.latency,
                        hop=args.hop, conventions=conv, runner=runner)  # fmt: skip
    samples = read_samples(args.recording)
    check_clocks(samples, conv, args.recording)  # the stream takes one time base
    events = sorted((float(t), name, i) for name, s in samples.items()
                    for i, t in enumerate(s["time"]))  # fmt: skip
    start, first = time.perf_counter(), events[0][0]
    poses, compute = 0, 0.0
    for t, name, i in events:
        if args.speed > 0:
            wait = (t - first) / args.speed - (time.perf_counter() - start)
            if wait > 0:
                time.sleep(wait)
        s = samples[name]
        tick = time.perf_counter()
        poses += len(stream.push(t, {name: (s["quat"][i], s["acc"][i])}))
        compute += time.perf_counter() - tick
    tick = time.perf_counter()
    poses += len(stream.flush())  # the last frames, which waited for their latency
    compute += time.perf_counter() - tick
    wall = time.perf_counter() - start
    return {"poses": poses, "poses_per_s": poses / wall, "latency_ms": stream.latency_s * 1000,
            "compute_ms_per_pose": 1000 * compute / max(poses, 1)}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("bundle")
    p.add_argument("recording")
    p.add_argument("--calibration", required=True)
    p.add_argument("--onnx", help="run this exported model with ONNX Runtime")
    p.add_argument("--latency", type=int, help="frames after a frame before it is posed")
    p.add_argument("--hop", type=int, default=1, help="frames posed per model run (default 1)")
    p.add_argument("--speed", type=float, default=1.0, help="times real time (0: unthrottled)")
    add_convention_options(p)
    r = replay(p.parse_args(argv))
    print(
        f"{r['poses']} poses, {r['poses_per_s']:.1f} poses/s, stated latency "
        f"{r['latency_ms']:.0f} ms, compute {r['compute_ms_per_pose']:.2f} ms per pose"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
