"""How much of a clip's synthesised acceleration is high-frequency, before and after splines.

    python -m experiments.clip_spectra [--clips train|all] [--cutoff 12]

For each DeepMimic clip (the training and validation clips by default: the held-out clips
are for evaluation only, docs/data.md), IMUs are synthesised at all 24 joints at 60 Hz and
the share of the acceleration's power above ``--cutoff`` Hz is printed for three pipelines
measured in this process: the earlier resampling (slerp and linear positions, the paper's
second difference n = 1), C2 splines with n = 1, and splines with TransPose's n = 4; a line
for the built-in activities follows the table.  Human movement's acceleration lies mostly
below 10 Hz; what a double difference of mocap adds above it is marker jitter (and, for
clips recorded below 60 Hz, the kinks of linear interpolation).
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from placement.body.filtering import high_frequency_share
from placement.body.imu import synthesize
from placement.body.skeleton import Skeleton
from placement.data.deepmimic import CLIPS, HELD_OUT_CLIPS, clip_dir, read_clip
from placement.data.generator import ALL_ACTIVITIES, generate_motion


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--clips", choices=["train", "all"], default="train")
    parser.add_argument("--cutoff", type=float, default=12.0)
    args = parser.parse_args(argv)
    body = Skeleton()
    names = [c for c in CLIPS if args.clips == "all" or c not in HELD_OUT_CLIPS]

    def share(motion, smoothing):
        imu = synthesize(motion, body, smoothing=smoothing)
        return high_frequency_share(imu.acceleration, imu.fps, args.cutoff)

    print(f"share of acceleration power above {args.cutoff:g} Hz (all 24 joints)\n")
    print("| clip | recorded at | linear, n = 1 | splines, n = 1 | splines, n = 4 |")
    print("|---|---|---|---|---|")
    rows = {}
    for name in names:
        path = clip_dir() / f"humanoid3d_{name}.txt"
        dt = json.loads(path.read_text())["Frames"][0][0]
        linear, spline = read_clip(path, interpolation="linear"), read_clip(path)
        rows[name] = (share(linear, 1), share(spline, 1), share(spline, 4))
        print(f"| {name} | {1 / dt:.0f} Hz | " + " | ".join(f"{v:.3f}" for v in rows[name]) + " |")
    med = np.median(np.array(list(rows.values())), 0)
    print("| median | | " + " | ".join(f"{v:.3f}" for v in med) + " |")
    rng = np.random.default_rng(0)
    synth = np.array(
        [
            [share(m, n) for n in (1, 4)]
            for m in (generate_motion(a, body, rng) for a in ALL_ACTIVITIES)
        ]
    )
    print(
        f"\nbuilt-in activities (one trial each of {len(ALL_ACTIVITIES)}), median: "
        f"n = 1 {np.median(synth[:, 0]):.3f}, n = 4 {np.median(synth[:, 1]):.3f}; "
        f"largest: n = 1 {synth[:, 0].max():.3f}, n = 4 {synth[:, 1].max():.3f}"
    )


if __name__ == "__main__":
    main()
