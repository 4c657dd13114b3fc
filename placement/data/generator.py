"""Turn an activity's joint-angle curves into a grounded, randomised Motion.

:func:`generate_motion` draws a trial (tempo, amplitude, asymmetry, phase, variant), lets the
activity write its curves (:mod:`placement.data.activities`,
:mod:`placement.data.extended_activities`), gives every joint its own smooth timing and
amplitude drift and smooth independent variation, composes the root (heading, pitch, roll),
integrates the root's path and puts the body on the floor: the lowest foot point for upright
activities, the lowest point of the whole body for floor work, both with a smooth soft-min so
the motion stays differentiable.  The extended activities' joint angles are also kept inside
the ranges of motion of :mod:`placement.body.rom`.
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation

from placement.body.motion import TARGET_FPS, Motion
from placement.body.rom import soft_limit
from placement.body.skeleton import Skeleton
from placement.core.sites import N_JOINTS
from placement.data.activities import ACTIVITIES, Pose, Trial
from placement.data.extended_activities import ALL_ACTIVITIES

# Distance from each joint centre to the skin on its lowest side, fraction of body height
# (torso depth, limb radii; ankles and feet as the feet-only grounding uses).
_JOINT_RADIUS = np.array([
    0.055, 0.045, 0.045, 0.055, 0.030, 0.030, 0.060, 0.039, 0.039, 0.060, 0.012, 0.012,
    0.030, 0.035, 0.035, 0.060, 0.030, 0.030, 0.025, 0.025, 0.018, 0.018, 0.012, 0.012,
])  # fmt: skip


def _smooth_noise(rng: np.random.Generator, t: np.ndarray, shape: tuple, amplitude: float):
    """Sum of three random low-frequency sinusoids per channel: smooth, independent variation."""
    freq = rng.uniform(0.15, 1.2, size=(3, *shape))
    phase = rng.uniform(0, 2 * np.pi, size=(3, *shape))
    amp = amplitude * rng.uniform(0.3, 1.0, size=(3, *shape)) / np.sqrt(3)
    arg = 2 * np.pi * freq[None] * t.reshape(-1, 1, *([1] * len(shape))) + phase[None]
    return (amp[None] * np.sin(arg)).sum(axis=1)


def _decorrelate(angles: np.ndarray, t: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Give every joint its own smooth timing and amplitude drift.

    Each joint's curves are re-evaluated (cubic spline, so still C2) at ``t + w_j(t)``, a slow
    time warp of up to 60 ms, and scaled by ``1 + m_j(t)``, a slow drift of up to 10 %: left
    and right limbs are then no longer scaled copies of each other.
    """
    n_joints = angles.shape[1]
    warp = 0.06 * np.sin(
        2 * np.pi * rng.uniform(0.1, 0.4, n_joints) * t[:, None]
        + rng.uniform(0, 2 * np.pi, n_joints)
    )
    drift = 0.10 * np.sin(
        2 * np.pi * rng.uniform(0.05, 0.3, n_joints) * t[:, None]
        + rng.uniform(0, 2 * np.pi, n_joints)
    )
    spline = CubicSpline(t, angles, axis=0)
    out = np.empty_like(angles)
    for j in range(n_joints):
        out[:, j] = spline(t + warp[:, j])[:, j] * (1.0 + drift[:, j, None])
    return out


def _soft_min(x: torch.Tensor, dim: int, temperature: float) -> torch.Tensor:
    return -temperature * torch.logsumexp(-x / temperature, dim=dim)


def generate_motion(
    activity: str,
    skeleton: Skeleton,
    rng: np.random.Generator,
    *,
    duration: float = 6.0,
    fps: float = TARGET_FPS,
    subject: str = "s00",
    noise_deg: float = 4.0,
) -> Motion:
    """Generate one randomised trial of an activity.

    Parameters
    ----------
    activity : str
        A key of :data:`ALL_ACTIVITIES`.
    skeleton : Skeleton
        The subject's body, used to keep the feet on the ground.
    rng : numpy Generator
        Source of all randomness (tempo, amplitude, asymmetry, phase, variant, noise).
    duration : float
        Seconds.
    fps : float
    subject : str
        Label stored on the Motion.
    noise_deg : float
        Amplitude of the independent smooth variation added to every joint, degrees.

    Returns
    -------
    Motion
    """
    if activity not in ALL_ACTIVITIES:
        raise KeyError(f"unknown activity {activity!r}; activities: {', '.join(ALL_ACTIVITIES)}")
    n = int(round(duration * fps))
    t = np.arange(n) / fps
    trial = Trial.draw(t, rng)
    pose = Pose(n)
    ALL_ACTIVITIES[activity](pose, trial)
    pose.angles = _decorrelate(pose.angles, t, rng)
    pose.angles += _smooth_noise(rng, t, (N_JOINTS, 3), noise_deg)
    pose.yaw += float(rng.uniform(-180, 180)) + _smooth_noise(rng, t, (), 5.0)
    extended = activity not in ACTIVITIES
    if extended:
        pose.angles = soft_limit(pose.angles)

    heading = Rotation.from_euler("y", pose.yaw[:, None], degrees=True)
    if extended:  # pitch and roll about the body's long axis, before the pelvis's own angles
        heading = heading * Rotation.from_euler(
            "XY", np.stack([pose.pitch, pose.roll], -1), degrees=True
        )
    root = heading * Rotation.from_euler("XYZ", pose.angles[:, 0], degrees=True)
    local = Rotation.from_euler("XYZ", pose.angles.reshape(-1, 3), degrees=True).as_matrix()
    local = local.reshape(n, N_JOINTS, 3, 3)
    local[:, 0] = root.as_matrix()

    heading = np.deg2rad(pose.yaw)
    forward = np.stack([np.sin(heading), np.zeros(n), np.cos(heading)], -1)
    left = np.stack([np.cos(heading), np.zeros(n), -np.sin(heading)], -1)
    horizontal = np.cumsum(pose.speed[:, None] * forward, axis=0) / fps + pose.sway[:, None] * left
    translation = horizontal + rng.uniform(-1, 1, size=3) * np.array([1.0, 0.0, 1.0])

    # Ground the body: pelvis height so that the lowest foot point (the lowest point of the
    # body, for floor work) touches the floor.
    rot_t = torch.from_numpy(local)
    _, joints = skeleton.forward_kinematics(rot_t, torch.zeros(n, 3, dtype=rot_t.dtype))
    if pose.ground == "body":
        skin_y = joints[..., 1] - torch.from_numpy(skeleton.height * _JOINT_RADIUS)
        lowest = _soft_min(skin_y, dim=1, temperature=0.02).numpy()
    else:
        feet = [7, 8, 10, 11]
        foot_y = joints[:, feet, 1] - torch.from_numpy(skeleton.height * _JOINT_RADIUS[feet])
        lowest = _soft_min(foot_y, dim=1, temperature=0.03).numpy()
    translation[:, 1] = -lowest + pose.hop
    meta = {"tempo": trial.tempo, "amp": trial.amp, "asym": trial.asym, "variant": trial.variant}
    return Motion(
        local, translation, fps, subject=subject, activity=activity, source="synthetic", meta=meta
    )
