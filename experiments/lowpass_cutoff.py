"""Which low-pass cutoff makes synthesised acceleration from noisy captured motion usable.

    python -m experiments.lowpass_cutoff [--fps 120] [--trials 3]

Built-in motion stands for the true movement.  A capture of it is simulated at ``--fps`` by
white noise on every joint's local rotation (``--rot-noise`` degrees per axis) and on the
root's position (``--pos-noise`` mm), the kind of jitter an optical solve leaves.  For each
cutoff the noisy capture is low-passed (:func:`placement.body.filtering.lowpass`), IMUs are
synthesised at all 24 joints at 60 Hz and compared with the clean motion's: the RMS
acceleration error (m/s^2) and the orientation error (degrees).  The same filter on the
clean motion measures what the cutoff costs a motion without noise.  Each row is the mean
over the built-in activities and ``--trials`` seeds, all paired on the same motions.
"""

from __future__ import annotations

import argparse

import numpy as np
from scipy.spatial.transform import Rotation

from placement.body.filtering import high_frequency_share, lowpass
from placement.body.imu import synthesize
from placement.body.motion import Motion
from placement.body.skeleton import Skeleton
from placement.data.augment import jittered
from placement.data.generator import ACTIVITIES, generate_motion


def errors(motion: Motion, truth, body: Skeleton, smoothing: int = 1) -> tuple[float, float]:
    imu = synthesize(motion, body, smoothing=smoothing)
    acc = float(np.sqrt(np.mean((imu.acceleration - truth.acceleration) ** 2)))
    rel = np.swapaxes(imu.orientation, -1, -2) @ truth.orientation
    ang = np.rad2deg(Rotation.from_matrix(rel.reshape(-1, 3, 3)).magnitude()).mean()
    return acc, float(ang)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--fps", type=float, default=120.0)
    parser.add_argument("--trials", type=int, default=3)
    parser.add_argument("--rot-noise", type=float, default=0.5, help="degrees per axis")
    parser.add_argument("--pos-noise", type=float, default=1.0, help="mm per axis")
    parser.add_argument("--cutoffs", default="4,6,8,10,12,15,20")
    args = parser.parse_args(argv)
    body = Skeleton()
    cutoffs = [float(c) for c in args.cutoffs.split(",")]
    rows: dict[str, list[tuple[float, float, float, float]]] = {}
    shares: dict[str, list[float]] = {"clean": [], "noisy": []}
    for trial in range(args.trials):
        for a, activity in enumerate(ACTIVITIES):
            rng = np.random.default_rng([trial, a])
            clean = generate_motion(activity, body, rng, duration=8.0, fps=args.fps)
            capture = jittered(clean, args.rot_noise, args.pos_noise, rng)
            truth = synthesize(clean, body)
            for name, m in (("clean", clean), ("noisy", capture)):
                raw = synthesize(m, body, fps=m.fps)
                shares[name].append(high_frequency_share(raw.acceleration, m.fps, 10.0))
            forms = {"none": (capture, clean, 1), "none, n = 4": (capture, clean, 4)}
            forms |= {f"{c:g} Hz": (lowpass(capture, c), lowpass(clean, c), 1) for c in cutoffs}
            for name, (cap, cln, n) in forms.items():
                pair = errors(cap, truth, body, n) + errors(cln, truth, body, n)
                rows.setdefault(name, []).append(pair)
    print(f"capture at {args.fps:g} Hz, noise {args.rot_noise:g} deg per joint axis and "
          f"{args.pos_noise:g} mm at the root; {len(ACTIVITIES)} activities x {args.trials} "
          "trials; IMUs at 24 joints, 60 Hz\n")  # fmt: skip
    print("| low-pass | noisy: acc RMS m/s^2 | noisy: orientation deg | clean: acc RMS m/s^2 "
          "| clean: orientation deg |")  # fmt: skip
    print("|---|---|---|---|---|")
    for name, vals in rows.items():
        mean = np.mean(vals, 0)
        print(f"| {name} | " + " | ".join(f"{v:.3f}" for v in mean) + " |")
    for name, vals in shares.items():
        print(f"\nshare of acceleration power above 10 Hz, {name} capture at its own rate: "
              f"median {np.median(vals):.3f}, range {min(vals):.3f}-{max(vals):.3f}")  # fmt: skip


if __name__ == "__main__":
    main()
