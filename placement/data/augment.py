"""Augmenting recorded motion: blends of two clips.

Retiming and mirroring are :meth:`~placement.body.motion.Motion.retimed` and
:meth:`~placement.body.motion.Motion.mirrored`.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from placement.body.motion import Motion


def _heading(root: np.ndarray) -> np.ndarray:
    """Heading (rad about +y) of root rotations (T, 3, 3): where the body's forward points."""
    forward = root[:, :, 2]  # the body's z axis in the world
    return np.arctan2(forward[:, 0], forward[:, 2])


def blend_motions(a: Motion, b: Motion, overlap: float = 0.5) -> Motion:
    """``a`` then ``b``, cross-faded over ``overlap`` seconds.

    ``b`` is first turned about the vertical and moved so that it starts where and facing
    the way ``a`` ends; over the overlap every joint's rotation is slerped from ``a``'s to
    ``b``'s with a raised-cosine weight (zero slope at both ends) and the root position
    interpolated with it.

    Parameters
    ----------
    a, b : Motion
        At the same frame rate.
    overlap : float
        Seconds; at most the shorter motion's length.

    Returns
    -------
    Motion
        Labelled ``"{a.activity}+{b.activity}"``, subject and source from ``a``.
    """
    if abs(a.fps - b.fps) > 1e-6:
        raise ValueError(f"blend needs equal frame rates; got {a.fps} and {b.fps} (resample one)")
    n = int(round(overlap * a.fps))
    if not 1 <= n <= min(a.n_frames, b.n_frames):
        raise ValueError(
            f"overlap of {overlap} s is {n} frames; it must be 1..{min(a.n_frames, b.n_frames)}"
        )
    turn = _heading(a.rotations[-n][None, 0])[0] - _heading(b.rotations[:1, 0])[0]
    yaw = Rotation.from_euler("y", turn).as_matrix()
    b_rot = b.rotations.astype(np.float64).copy()
    b_rot[:, 0] = yaw @ b_rot[:, 0]
    b_trans = (b.translation - b.translation[0]) @ yaw.T
    b_trans[:, [0, 2]] += a.translation[-n, [0, 2]]
    b_trans[:, 1] += b.translation[0, 1]

    w = 0.5 - 0.5 * np.cos(np.pi * (np.arange(n) + 0.5) / n)  # 0 -> 1, flat at both ends
    ra = Rotation.from_matrix(a.rotations[-n:].reshape(-1, 3, 3).astype(np.float64))
    rb = Rotation.from_matrix(b_rot[:n].reshape(-1, 3, 3))
    ww = np.repeat(w, a.rotations.shape[1])[:, None]
    mixed = (ra * Rotation.from_rotvec(ww * (ra.inv() * rb).as_rotvec())).as_matrix()
    mixed = mixed.reshape(n, -1, 3, 3)
    mixed_t = (1 - w)[:, None] * a.translation[-n:] + w[:, None] * b_trans[:n]
    rot = np.concatenate([a.rotations[:-n], mixed, b_rot[n:]]).astype(np.float32)
    trans = np.concatenate([a.translation[:-n], mixed_t, b_trans[n:]])
    return Motion(
        rot,
        trans,
        a.fps,
        subject=a.subject,
        activity=f"{a.activity}+{b.activity}",
        source=a.source,
        meta={"blend": [a.activity, b.activity], "overlap_s": overlap},
    )
