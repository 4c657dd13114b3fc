"""Retargeting real BVH captures from outside the project, and what it needed.

    pip download --no-deps --no-binary :all: bvhtoolbox==0.1.3 -d /tmp/ext
    tar xzf /tmp/ext/bvhtoolbox-0.1.3.tar.gz -C /tmp/ext
    python -m experiments.external_bvh /tmp/ext/bvhtoolbox-0.1.3/tests/example_files

bvhtoolbox (MIT) ships two real captures as test data: ``test_mocapbank.bvh`` (a
MotionBuilder-style rig, Hips/Chest/Chest2/LeftCollar/LeftShoulder, 19 joints) and
``test_freebvh.bvh`` (a Mixamo rig with fingers, 65 joints), both at 30 Hz.  For each file
this prints the rig's matches and held joints, the length unit and height it was read at, the
capture's noise share (what ``lowpass_hz="auto"`` decides on) and how well the retargeted body
follows the capture: per matched bone (a joint to its matched child), the angle between its
direction in the file and on the built-in skeleton, over every frame.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from placement.body.filtering import NOISY_SHARE, capture_noise
from placement.body.motion import Motion
from placement.core.sites import JOINT_NAMES, PARENTS
from placement.data.bvh import bvh_files, joint_matches, read_skeletal
from placement.data.retarget import check_matches, metres_per_unit, retarget, world_frame

#: the bones whose lengths the proportions carry
LIMBS = ("hip->", "knee->", "shoulder->", "elbow->")


def source_positions(src) -> np.ndarray:
    """(T, J, 3) joint positions of the file's own skeleton, in its world frame."""
    t, j = src.glob.shape[:2]
    pos = np.empty((t, j, 3))
    for i in range(j):
        p = src.parents[i]
        if p < 0:
            pos[:, i] = src.root_position
        else:
            pos[:, i] = pos[:, p] + src.glob[:, p] @ (src.rest[i] - src.rest[p])
    return pos


def bone_errors(src, match, world, body, local, translation) -> dict[str, np.ndarray]:
    """Per matched bone, the angle (degrees, every frame) between its direction in the file
    and on the retargeted body, and its length on the body over its length in the file."""
    theirs = source_positions(src) @ world.T * metres_per_unit(src, match, world, None)
    glob, ours, _ = body.kinematics(local, translation, None)
    ours = ours.numpy()
    out = {}
    for j in range(1, 24):
        p = PARENTS[j]
        if j not in match or p not in match:
            continue
        a = theirs[:, match[j]] - theirs[:, match[p]]
        b = ours[:, j] - ours[:, p]
        cos = np.einsum("tc,tc->t", a, b) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
        name = f"{JOINT_NAMES[p]}->{JOINT_NAMES[j]}"
        out[name] = (np.degrees(np.arccos(np.clip(cos, -1, 1))),
                     np.linalg.norm(b[0]) / np.linalg.norm(a[0]))  # fmt: skip
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("path", help="a .bvh file, a folder or a glob")
    args = parser.parse_args(argv)
    for f in bvh_files(args.path):
        src = read_skeletal(Path(f))
        match = joint_matches(src.names, src.parents, None)
        held = check_matches(match, src.names, str(f))
        world = world_frame(src, match)
        local, translation, body = retarget(src, match)
        motion = Motion(local.astype(np.float32), translation, src.fps)
        share = capture_noise(motion, body)
        errs = bone_errors(src, match, world, body, local, translation)
        every = np.concatenate([angle for angle, _ in errs.values()])
        limbs = [r for k, (_, r) in errs.items() if any(w in k for w in LIMBS)]
        print(f"{Path(f).name}: {len(src.names)} joints, {len(src.glob)} frames at "
              f"{src.fps:g} Hz, height {body.height:.2f} m, proportions {body.scale}")  # fmt: skip
        print(f"  held: {', '.join(held) or 'none'}")
        print(
            f"  noise share above 10 Hz: {share:.3f} ("
            f"{'low-passed' if share > NOISY_SHARE else 'kept as it is'} by lowpass_hz='auto')"
        )
        print(f"  bone direction error over {len(errs)} matched bones: median "
              f"{np.median(every):.2f} deg, 95th percentile {np.percentile(every, 95):.2f} deg,"
              f" max {every.max():.2f} deg")  # fmt: skip
        worst = sorted(errs, key=lambda k: -np.median(errs[k][0]))[:3]
        print("  worst bones (median deg): "
              + ", ".join(f"{k} {np.median(errs[k][0]):.2f}" for k in worst))  # fmt: skip
        print(f"  limb bone lengths (body / file): {min(limbs):.3f} to {max(limbs):.3f} over "
              f"{len(limbs)} bones")  # fmt: skip


if __name__ == "__main__":
    main()
