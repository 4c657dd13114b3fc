"""Test data built so that the right answer is known."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from placement.datasets import from_arrays

SIGNAL_POOL = [
    "pelvis",
    "spine3",
    "head",
    "left_wrist",
    "right_wrist",
    "left_knee",
    "right_knee",
    "left_foot",
]


def signal_dataset(signal=("left_wrist", "right_knee"), n=60, t=24, seed=0, pool=SIGNAL_POOL):
    """A user-array dataset where only the sites in ``signal`` determine the pose.

    Joint j's local rotation is the orientation of ``signal[j % len(signal)]``; every other
    sensor reads independent random rotations and accelerations.
    """
    rng = np.random.default_rng(seed)
    s = len(pool)
    ori = Rotation.random(n * t * s, random_state=seed).as_matrix().reshape(n, t, s, 3, 3)
    acc = rng.normal(0, 5, size=(n, t, s, 3))
    idx = [pool.index(name) for name in signal]
    poses = np.stack([ori[:, :, idx[j % len(idx)]] for j in range(24)], axis=2)
    subjects = [f"p{i % 10}" for i in range(n)]
    return from_arrays(
        poses, pool, orientation=ori, acceleration=acc, subjects=subjects, name="signal"
    )
