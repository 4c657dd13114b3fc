"""Mirror augmentation: reflect a motion or an IMU recording in the body's sagittal plane.

The reflection ``M = diag(-1, 1, 1)`` (x is the subject's left) maps a rotation ``R`` to
``M R M`` and a vector ``v`` to ``M v``; left and right joints (and sites) swap.  A mirrored
motion is a left-handed subject doing the same thing; its synthesised IMUs are the original's
with each left site's signals reflected onto the right site and vice versa, which is what
:func:`placement.body.imu.mirror_imu` computes directly from recorded signals (exact on a
left/right symmetric body and site pool, such as the built-in skeleton's joint and surface
pools; surface sensors need their mounting rotations, since a reflected sensor frame is not a
sensor frame).  This module holds the reflections; the IMU and Motion types use them.
"""

from __future__ import annotations

import re

import numpy as np

from placement.core.errors import InputError
from placement.core.sites import JOINT_NAMES

REFLECTION = np.diag([-1.0, 1.0, 1.0])

_SIDE = re.compile(r"(?<![a-z])(left|right)(?![a-z])")


def mirror_name(name: str) -> str:
    """``"left_wrist"`` -> ``"right_wrist"``, ``"pelvis:mid:left"`` -> ``"pelvis:mid:right"``."""
    return _SIDE.sub(lambda m: "right" if m.group(1) == "left" else "left", name)


def mirror_permutation(names) -> np.ndarray:
    """Index of each name's mirror image in ``names``.

    Raises
    ------
    InputError
        When a left or right name has no partner in ``names``.
    """
    names = list(names)
    index = {n: i for i, n in enumerate(names)}
    missing = [n for n in names if mirror_name(n) not in index]
    if missing:
        raise InputError(
            f"cannot mirror: {', '.join(missing[:5])} have no left/right partner among the "
            f"sites; mirror only pools that hold both sides (the joint and surface pools do)"
        )
    return np.array([index[mirror_name(n)] for n in names])


JOINT_MIRROR = mirror_permutation(JOINT_NAMES)


def mirror_rotations(r: np.ndarray, perm: np.ndarray, axis: int) -> np.ndarray:
    """``M R[perm] M`` of rotations ``(..., N, 3, 3)``, the permutation along ``axis``."""
    out = np.take(r, perm, axis=axis)
    return REFLECTION @ out @ REFLECTION


def mirror_vectors(v: np.ndarray, perm: np.ndarray | None = None, axis: int = -2) -> np.ndarray:
    """``M v[perm]`` of vectors ``(..., 3)``."""
    out = v if perm is None else np.take(v, perm, axis=axis)
    return out * np.array([-1.0, 1.0, 1.0], dtype=out.dtype)
