"""Joint ranges of motion in the library's joint-angle convention, and a smooth limiter.

Angles are intrinsic XYZ Euler angles of each joint's local rotation, degrees, in the SMPL rest
T-pose frame (y up, x to the subject's left, z forward; the conventions of
:mod:`placement.data.activities`: hip flexion ``-x``, knee flexion ``+x``, ankle plantarflexion
``+x``, trunk flexion ``+x`` over three spine joints, shoulder ``z = -90 + abduction`` on the
left, elbow flexion ``-y`` on the left).

The numbers are the normative active ranges of healthy adults reported by clinical goniometry
(hip flexion 120°, extension 30°, abduction 45°, adduction 30°, rotation 45°; knee flexion 140°;
ankle dorsiflexion 20°, plantarflexion 50°; shoulder flexion 170°, extension 50°, abduction 170°;
elbow flexion 145°; trunk flexion about 80°, extension 30°, lateral bending 35°, rotation 45°;
neck flexion/extension 45°; wrist flexion/extension 70°: AAOS *Joint Motion: Method of Measuring
and Recording*, 1965, and Soucie et al., *Haemophilia* 17:500, 2011), mapped onto the SMPL
joints; trunk ranges are shared equally by spine1..3 and the neck's by neck and head.  Where
SMPL has a degree of freedom goniometry does not measure (collar, hand and toe twists, knee
ab/adduction) a small range is assumed.  Right-side ranges are the left's mirrored: a
reflection in the sagittal plane maps XYZ angles ``(x, y, z)`` to ``(x, -y, -z)``.
"""

from __future__ import annotations

import numpy as np

from placement.core.sites import JOINT_NAMES, N_JOINTS

# left and midline joints: ((x_lo, x_hi), (y_lo, y_hi), (z_lo, z_hi)), degrees; every y range
# but the elbows' lies inside (-90, 90), so the XYZ angles of a limited rotation are unique
# there (joint_angles picks the decomposition of a flexed elbow)
_LEFT_AND_MID: dict[str, tuple[tuple[float, float], ...]] = {
    "spine1": ((-10, 27), (-15, 15), (-12, 12)),
    "spine2": ((-10, 27), (-15, 15), (-12, 12)),
    "spine3": ((-10, 27), (-15, 15), (-12, 12)),
    "neck": ((-25, 25), (-40, 40), (-20, 20)),
    "head": ((-25, 25), (-40, 40), (-20, 20)),
    "left_hip": ((-120, 30), (-45, 45), (-30, 45)),
    "left_knee": ((-8, 140), (-5, 5), (-5, 5)),
    "left_ankle": ((-20, 50), (-20, 20), (-25, 25)),
    "left_foot": ((-30, 30), (-5, 5), (-10, 10)),
    "left_collar": ((-10, 10), (-15, 15), (-10, 30)),
    "left_shoulder": ((-170, 50), (-80, 80), (-100, 80)),
    "left_elbow": ((-60, 60), (-145, 0), (-10, 10)),
    "left_wrist": ((-40, 40), (-30, 30), (-70, 70)),
    "left_hand": ((-15, 15), (-10, 10), (-15, 15)),
}


def _limits() -> np.ndarray:
    out = np.full((N_JOINTS, 3, 2), np.nan)
    for j, name in enumerate(JOINT_NAMES):
        if name in _LEFT_AND_MID:
            out[j] = _LEFT_AND_MID[name]
        elif name.startswith("right_"):
            (x, y, z) = _LEFT_AND_MID["left_" + name.removeprefix("right_")]
            out[j] = (x, (-y[1], -y[0]), (-z[1], -z[0]))
    return out


#: (24, 3, 2) lower and upper limit of each joint's XYZ angles, degrees; NaN for the root,
#: whose orientation is free.
JOINT_LIMITS: np.ndarray = _limits()
JOINT_LIMITS.setflags(write=False)


def soft_limit(angles: np.ndarray, limits: np.ndarray = JOINT_LIMITS, softness: float = 0.05):
    """Map joint angles smoothly into their ranges.

    ``hi - sp(hi - (lo + sp(a - lo)))`` with ``sp`` the softplus of width ``softness`` times
    the range: infinitely differentiable, the identity (to 1e-3 of the range) more than six
    widths inside the range, and inside the range everywhere (to ``1e-8`` of it), so a smooth
    trajectory stays smooth and never leaves its joint's range.

    Parameters
    ----------
    angles : ndarray, shape (..., 24, 3)
        Degrees.
    limits : ndarray, shape (24, 3, 2)
        NaN rows (the root) pass through unchanged.
    softness : float
        Width of the saturating bend as a fraction of each range.

    Returns
    -------
    ndarray, shape (..., 24, 3)
    """
    lo, hi = limits[..., 0], limits[..., 1]
    free = np.isnan(lo)
    lo, hi = np.where(free, -1.0, lo), np.where(free, 1.0, hi)
    width = softness * (hi - lo)

    def softplus(x):
        return width * np.logaddexp(0.0, x / width)

    limited = hi - softplus(hi - (lo + softplus(angles - lo)))
    return np.where(free, angles, limited)


def within_limits(angles: np.ndarray, limits: np.ndarray = JOINT_LIMITS, tol: float = 1e-6):
    """Boolean mask (..., 24, 3): is each angle inside its range (free joints always are)?"""
    lo, hi = limits[..., 0], limits[..., 1]
    inside = (angles >= lo - tol) & (angles <= hi + tol)
    return inside | np.isnan(lo)


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + 180.0) % 360.0 - 180.0


def twin_angles(angles: np.ndarray) -> np.ndarray:
    """The other XYZ decomposition (..., 3) of the same rotations: ``(x + 180, 180 - y,
    z + 180)``, wrapped into [-180, 180)."""
    x, y, z = angles[..., 0], angles[..., 1], angles[..., 2]
    return np.stack(
        [_wrap(x + 180.0), np.where(y >= 0, 180.0 - y, -180.0 - y), _wrap(z + 180.0)], -1
    )


def distance_from(angles: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """Summed absolute angle differences (...,) of XYZ angles (..., 3) from ``centre``,
    degrees, each taken the short way round."""
    return np.abs(_wrap(angles - centre)).sum(-1)


def joint_angles(rotations: np.ndarray, limits: np.ndarray = JOINT_LIMITS) -> np.ndarray:
    """The XYZ angles of local joint rotations: the inverse of the generator's
    ``Rotation.from_euler("XYZ", angles)``, e.g. to fit a coordination model to mocap.

    A rotation has two XYZ decompositions, ``(x, y, z)`` with ``|y| <= 90`` and
    ``(x + 180, 180 - y, z + 180)`` (wrapped); each joint takes the one nearer the centre of
    its range of motion, so a flexed elbow reads ``y = -120`` rather than
    ``(180, -60, 180)``.  The root (NaN limits) keeps scipy's decomposition.

    Parameters
    ----------
    rotations : ndarray, shape (..., 24, 3, 3)
    limits : ndarray, shape (24, 3, 2)

    Returns
    -------
    ndarray, shape (..., 24, 3)
        Degrees in [-180, 180).
    """
    from scipy.spatial.transform import Rotation

    r = np.asarray(rotations, dtype=np.float64)
    flat = Rotation.from_matrix(r.reshape(-1, 3, 3)).as_euler("XYZ", degrees=True)
    angles = flat.reshape(*r.shape[:-2], 3)
    twin = twin_angles(angles)
    centre = limits.mean(-1)
    free = np.isnan(centre).any(-1)
    centre = np.where(np.isnan(centre), 0.0, centre)
    near_twin = (distance_from(twin, centre) < distance_from(angles, centre)) & ~free
    return np.where(near_twin[..., None], twin, _wrap(angles))
