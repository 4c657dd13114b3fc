"""Augmenting recorded motion: blends of two clips, and smooth perturbations of one.

Retiming and mirroring are :meth:`~placement.body.motion.Motion.retimed` and
:meth:`~placement.body.motion.Motion.mirrored`.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation

from placement.body.motion import Motion
from placement.body.rom import JOINT_LIMITS, distance_from, soft_limit, twin_angles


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


#: A joint whose middle Euler angle comes closer than this to +-90 degrees (gimbal lock, where
#: the outer two angles are ill-defined) in every order is left as recorded by
#: :func:`perturb_motion`.
_GIMBAL_MARGIN = 15.0
#: Joints the recording moves through less than this (degrees, on every axis) are held still
#: by :func:`perturb_motion`: the recording does not animate them.
_STILL = 1.0
#: A joint axis with at least this range (degrees) varies by the full amplitude in
#: :func:`perturb_motion`; a narrower one by its share of it.
_FULL_RANGE = 90.0
#: Intrinsic Tait-Bryan orders, the generator's (XYZ, in which the ranges of motion are
#: given) first.
_ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")


def _joint_angles(rot: Rotation, centre: np.ndarray | None) -> tuple[str, np.ndarray, float]:
    """One joint's Euler angles (T, 3) along a motion, continuous in time: the order, the
    angles and their smallest distance from gimbal lock, degrees.

    The generator's XYZ order is kept when it stays clear of gimbal lock, with the one of
    its two decompositions nearer ``centre`` (the range of motion's centre; ``None`` for
    scipy's); otherwise the order that stays clearest.  Angles are unwrapped across +-180,
    so a smooth offset added to them is a smooth rotation path.
    """
    angles, margins = {}, {}
    for order in _ORDERS:
        angles[order] = rot.as_euler(order, degrees=True)
        margins[order] = float((90.0 - np.abs(angles[order][:, 1])).min())
        if order == "XYZ" and margins[order] > _GIMBAL_MARGIN:
            break
    order = "XYZ" if margins["XYZ"] > _GIMBAL_MARGIN else max(margins, key=margins.get)
    a = angles[order]
    if order == "XYZ" and centre is not None:
        twin = twin_angles(a)
        if distance_from(twin, centre).mean() < distance_from(a, centre).mean():
            a = twin
    return order, np.unwrap(a, period=360.0, axis=0), margins[order]


def _check_perturbation(amplitude: float, root_amplitude: float | None, period: float) -> float:
    """Refuse amplitudes and periods that are not finite and non-negative (positive for the
    period); the root's amplitude (half the joints' unless given)."""
    if not np.isfinite(amplitude) or amplitude < 0:
        raise ValueError(f"amplitude must be a non-negative number of degrees; got {amplitude}")
    if not np.isfinite(period) or period <= 0:
        raise ValueError(f"period must be a positive number of seconds; got {period}")
    root_amp = 0.5 * amplitude if root_amplitude is None else float(root_amplitude)
    if not np.isfinite(root_amp) or root_amp < 0:
        raise ValueError(f"root_amplitude must be a non-negative number of degrees; got {root_amp}")
    return root_amp


def _offsets(motion: Motion, amplitude: float, root_amp: float, period: float, seed: int):
    """Smooth offsets in degrees: every joint's three angles ``(T, J, 3)``, and the root's
    ``(T, 3)``; cubic splines through normal knots every ``period`` seconds."""
    rng = np.random.default_rng(seed)
    times = np.arange(motion.n_frames) / motion.fps
    # knots every ``period`` from 0 past the end: the same offsets at any frame rate
    n_knots = max(4, int(np.ceil(motion.duration / period)) + 1)
    knots = period * np.arange(n_knots)

    def offsets(scale: float, width: int) -> np.ndarray:
        values = rng.normal(0.0, 1.0, (n_knots, width)) * scale
        return CubicSpline(knots, values, axis=0)(times)

    n_joints = motion.rotations.shape[1]
    # drawn for every joint, perturbed or not, so one joint's treatment leaves the others'
    # offsets as they are
    joint_noise = offsets(amplitude, n_joints * 3).reshape(-1, n_joints, 3)
    return joint_noise, offsets(root_amp, 3)


def _perturb_joint(rotations: np.ndarray, limits: np.ndarray, noise: np.ndarray, amplitude):
    """One joint's rotations ``(T, 3, 3)`` with its angle offsets, inside its widened range of
    motion, and the Euler order used; ``None`` for a joint held still or near gimbal lock."""
    r = Rotation.from_matrix(rotations)
    order, angles, margin = _joint_angles(r, limits.mean(-1))
    lo, hi = angles.min(0), angles.max(0)
    if (hi - lo).max() <= _STILL or margin <= _GIMBAL_MARGIN:
        return None
    if order == "XYZ":
        bounds = np.stack([np.fmin(limits[:, 0], lo), np.fmax(limits[:, 1], hi)], -1)
    else:
        bounds = np.stack([lo - amplitude, hi + amplitude], -1)
    # an axis varies in proportion to its range (up to _FULL_RANGE): full-size offsets on a
    # knee's +-5 degree ab/adduction would bend through the limiter within a few frames
    scale = np.minimum(1.0, (bounds[:, 1] - bounds[:, 0]) / _FULL_RANGE)
    new = soft_limit(angles + scale * noise, bounds)
    return Rotation.from_euler(order, new, degrees=True).as_matrix(), order


def perturb_motion(
    motion: Motion,
    amplitude: float = 10.0,
    *,
    root_amplitude: float | None = None,
    period: float = 0.5,
    seed: int = 0,
    limits: np.ndarray = JOINT_LIMITS,
) -> Motion:
    """A smooth random variation of a recorded motion: another performance of it.

    Every joint the recording animates gets an offset on each of its three Euler angles, a
    cubic spline through independent normal knots every ``period`` seconds, so the variation
    is twice differentiable.  The knots' standard deviation is ``amplitude`` degrees on an
    axis whose range spans at least 90 degrees and that share of it on a narrower one (a
    knee's ab/adduction, the spine's segments).  The root's orientation gets such an offset
    too (``root_amplitude``, default half of ``amplitude``), as a rotation in its own frame;
    root translation is kept.

    Joint limits.  Angles are in the generator's XYZ convention where the recording keeps a
    joint clear of gimbal lock there; the offset angles then pass through the generator's
    smooth limiter (:func:`placement.body.rom.soft_limit`) with the joint's range of motion
    widened to take in the angles the recording itself reaches, so a variation never leaves
    that range.  (The limiter's bend, 5 % of the range wide, also draws the recording's own
    extreme angles in by up to 3.5 % of the range.)  Joints whose XYZ angles pass within 15
    degrees of gimbal lock (an elbow flexed past 90 degrees is one) use the Tait-Bryan order
    that stays clearest, and are limited to the recording's own angles widened by
    ``amplitude``.

    Joints left as recorded: those the recording holds still (they move less than 1 degree:
    the recording does not animate them) and those near gimbal lock in every order.

    Parameters
    ----------
    motion : Motion
    amplitude : float
        Degrees, standard deviation of the knots of each joint angle's offset.
    root_amplitude : float, optional
        Degrees, the same for the root orientation's offset (about its own axes).
    period : float
        Seconds between knots: the offset's time scale.
    seed : int
    limits : ndarray, shape (24, 3, 2)
        Ranges of motion in XYZ angles, degrees (:data:`placement.body.rom.JOINT_LIMITS`);
        NaN rows (the root) are free.

    Returns
    -------
    Motion
        Labels kept; ``meta["perturbation"]`` records the parameters and each perturbed
        joint's Euler order.
    """
    root_amp = _check_perturbation(amplitude, root_amplitude, period)
    if amplitude == 0 and root_amp == 0:
        return motion
    joint_noise, root_noise = _offsets(motion, amplitude, root_amp, period, seed)
    rot = motion.rotations.astype(np.float64).copy()
    orders = {}
    for j in range(rot.shape[1]):
        if np.isnan(limits[j]).any():
            continue
        perturbed = _perturb_joint(rot[:, j], limits[j], joint_noise[:, j], amplitude)
        if perturbed is not None:
            rot[:, j], orders[j] = perturbed
    rot[:, 0] = rot[:, 0] @ Rotation.from_euler("XYZ", root_noise, degrees=True).as_matrix()
    record = {"amplitude": float(amplitude), "root_amplitude": root_amp, "period": float(period),
              "seed": int(seed), "orders": orders}  # fmt: skip
    return Motion(
        rot.astype(np.float32), motion.translation, motion.fps, subject=motion.subject,
        activity=motion.activity, source=motion.source,
        meta={**motion.meta, "perturbation": record},
    )  # fmt: skip


def jittered(motion: Motion, rot_deg: float, pos_mm: float, seed: int | np.random.Generator = 0
             ) -> Motion:  # fmt: skip
    """``motion`` as a noisy capture would give it: white noise on every joint's local rotation
    (``rot_deg`` degrees per axis) and on the root's position (``pos_mm`` mm per axis), the
    jitter an optical solve leaves; labels kept."""
    rng = np.random.default_rng(seed)
    t = motion.n_frames
    turn = Rotation.from_rotvec(rng.normal(0, np.deg2rad(rot_deg), (t * 24, 3)))
    rot = (Rotation.from_matrix(motion.rotations.reshape(-1, 3, 3)) * turn).as_matrix()
    trans = motion.translation + rng.normal(0, pos_mm / 1e3, (t, 3))
    return Motion(rot.reshape(t, 24, 3, 3), trans, motion.fps, subject=motion.subject,
                  activity=motion.activity, source=motion.source)  # fmt: skip
