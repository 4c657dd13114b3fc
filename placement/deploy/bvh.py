"""Poses as a Biovision BVH file, the format animation tools import.

The hierarchy is the built-in skeleton's 24 SMPL joints at rest (offsets in centimetres,
y up), the root with position and rotation channels, every other joint with rotations;
each joint's channels are ``Zrotation Xrotation Yrotation``, the intrinsic Z-X-Y Euler angles
of its local rotation (degrees), the order most BVH readers assume.  The writer is a few
lines of text, so it is written here; the tests read its files back with ``bvhio`` (a
maintained BVH library) and compare every joint's world position with the skeleton's own
forward kinematics.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from placement.core.sites import JOINT_NAMES, PARENTS

#: BVH lengths are centimetres
CM = 100.0


def write_bvh(
    path: str | Path, rotations: np.ndarray, fps: float, translation: np.ndarray | None = None
) -> Path:
    """Write local joint rotations (T, 24, 3, 3) at ``fps`` as a BVH file; ``translation``
    (T, 3) metres moves the root (default: held at the skeleton's standing height)."""
    from placement.body.skeleton import Skeleton

    rest = Skeleton().rest_joints()
    rotations = np.asarray(rotations, dtype=np.float64)
    t = len(rotations)
    if translation is None:
        translation = np.tile(rest[0], (t, 1))
    children = {j: [k for k in range(24) if PARENTS[k] == j] for j in range(24)}
    order: list[int] = []
    lines = ["HIERARCHY"]

    def joint(j: int, depth: int) -> None:
        pad = "  " * depth
        offset = (rest[j] - rest[PARENTS[j]]) * CM if j else np.zeros(3)
        head = "ROOT" if j == 0 else "JOINT"
        channels = ("CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
                    if j == 0 else "CHANNELS 3 Zrotation Xrotation Yrotation")  # fmt: skip
        lines.extend([f"{pad}{head} {JOINT_NAMES[j]}", f"{pad}{{",
                      f"{pad}  OFFSET {offset[0]:.6f} {offset[1]:.6f} {offset[2]:.6f}",
                      f"{pad}  {channels}"])  # fmt: skip
        order.append(j)
        for k in children[j]:
            joint(k, depth + 1)
        if not children[j]:
            lines.extend([f"{pad}  End Site", f"{pad}  {{", f"{pad}    OFFSET 0.0 0.0 0.0",
                          f"{pad}  }}"])  # fmt: skip
        lines.append(f"{pad}}}")

    joint(0, 0)
    euler = Rotation.from_matrix(rotations[:, order].reshape(-1, 3, 3)).as_euler(
        "ZXY", degrees=True
    )
    euler = euler.reshape(t, len(order) * 3)
    lines += ["MOTION", f"Frames: {t}", f"Frame Time: {1.0 / fps:.8f}"]
    motion = np.concatenate([np.asarray(translation, dtype=np.float64) * CM, euler], axis=1)
    lines += [" ".join(f"{v:.6f}" for v in row) for row in motion]
    path = Path(path)
    path.write_text("\n".join(lines) + "\n")
    return path
