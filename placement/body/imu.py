"""Synthetic IMUs from motion, and the input normalisation that turns IMUs into features.

Orientation of a sensor is the global rotation of its joint (identity sensor-to-bone offset).
Acceleration is the second finite difference of its mounting point,
``a[t] = (p[t-n] + p[t+n] - 2 p[t]) / (n dt)^2`` (docs/reference.md §2): ``n=1`` is the IMUOptimize
paper's equation (1), ``n=4`` is TransPose/PIP's smoothing.  It is free acceleration (gravity
removed) in the global frame, m/s^2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from placement.body.base import BodyModel
from placement.body.mirror import mirror_permutation, mirror_rotations, mirror_vectors
from placement.body.motion import TARGET_FPS, Motion
from placement.compute import as_tensor
from placement.core.sites import SMPL_SITES, SitePool

#: Acceleration is divided by this before it enters a model (TransPose, IMUPoser).
ACC_SCALE = 30.0
#: Features per site: 9 orientation-matrix entries (row-major) then 3 acceleration components.
FEATURES_PER_SITE = 12


@dataclass(frozen=True, eq=False)
class IMU:
    """IMU signals of S sites.

    Parameters
    ----------
    orientation : ndarray, shape (T, S, 3, 3)
        Sensor-to-global rotation.
    acceleration : ndarray, shape (T, S, 3)
        Free acceleration in the global frame, m/s^2.
    sites : tuple of str
        Site names, in the order of axis 1.
    fps : float
    """

    orientation: np.ndarray
    acceleration: np.ndarray
    sites: tuple[str, ...]
    fps: float

    def __post_init__(self) -> None:
        t, s = self.acceleration.shape[:2]
        if self.orientation.shape != (t, s, 3, 3) or self.acceleration.shape != (t, s, 3):
            raise ValueError(
                f"IMU needs orientation (T,S,3,3) and acceleration (T,S,3) with the same T "
                f"and S; got {self.orientation.shape} and {self.acceleration.shape}"
            )
        if len(self.sites) != s:
            raise ValueError(f"IMU has {s} sensors but {len(self.sites)} site names")


def finite_difference_acceleration(
    positions: torch.Tensor, fps: float, smoothing: int = 1
) -> torch.Tensor:
    """Second finite difference of positions along time.

    Parameters
    ----------
    positions : Tensor, shape (T, ..., 3)
        Metres.
    fps : float
    smoothing : int
        Half-width ``n`` of the difference.  Frames closer than ``n`` to an end fall back to
        ``n=1`` (as TransPose); the first and last frame copy their neighbour.

    Returns
    -------
    Tensor, shape (T, ..., 3), m/s^2.
    """
    if smoothing < 1:
        raise ValueError(f"smoothing must be a positive integer; got {smoothing}")
    t = positions.shape[0]
    if t < 3:
        raise ValueError(f"need at least 3 frames for a second difference; got {t}")
    dt = 1.0 / fps
    acc = torch.empty_like(positions)
    p = positions
    acc[1:-1] = (p[:-2] + p[2:] - 2 * p[1:-1]) / dt**2
    n = smoothing
    if n > 1 and t > 2 * n:
        acc[n:-n] = (p[: -2 * n] + p[2 * n :] - 2 * p[n:-n]) / (n * dt) ** 2
    acc[0], acc[-1] = acc[1], acc[-2]
    return acc


def synthesize(
    motion: Motion,
    body: BodyModel,
    sites: SitePool = SMPL_SITES,
    *,
    smoothing: int = 1,
    fps: float = TARGET_FPS,
) -> IMU:
    """Synthesise IMU orientation and acceleration for ``sites`` from a Motion.

    The motion is resampled to ``fps`` (60 Hz by default) first.

    Parameters
    ----------
    motion : Motion
    body : BodyModel
        Gives global rotations and mounting points.
    sites : SitePool
    smoothing : int
        Finite-difference half-width ``n`` (1 = paper, 4 = TransPose).
    fps : float

    Returns
    -------
    IMU
        Orientation (T, S, 3, 3) and acceleration (T, S, 3) at ``fps``.
    """
    motion = motion.resample(fps)
    rot = torch.from_numpy(motion.rotations).double()
    trans = torch.from_numpy(motion.translation).double()
    glob, _, mounts = body.kinematics(rot, trans, sites)
    acc = finite_difference_acceleration(mounts, fps, smoothing)
    ori = glob[:, list(sites.joints)]
    if any(site.surface is not None for site in sites):  # tangent to the skin, not the bone
        ori = ori @ body.mount_rotations(sites).to(ori.dtype)
    return IMU(ori.float().numpy(), acc.float().numpy(), sites.names, fps)


def imu_features(
    orientation: np.ndarray | torch.Tensor,
    acceleration: np.ndarray | torch.Tensor,
    *,
    normalization: str = "global",
    root: int | None = None,
    acc_scale: float = ACC_SCALE,
) -> torch.Tensor:
    """Turn IMU signals into model features ``(..., S, 12)``.

    Parameters
    ----------
    orientation : array, shape (..., S, 3, 3)
    acceleration : array, shape (..., S, 3), m/s^2
    normalization : {"global", "root_relative"}
        ``"global"`` (the IMUOptimize paper, IMUPoser): global orientation and acceleration.
        ``"root_relative"`` (TransPose): with root sensor r, leaf orientation ``R_r^T R``,
        leaf acceleration ``R_r^T (a - a_r)``, root acceleration ``R_r^T a_r``, root
        orientation unchanged.  Needs ``root``, the root sensor's position on axis -3.
    acc_scale : float
        Acceleration is divided by this (m/s^2 per unit).

    Returns
    -------
    Tensor, shape (..., S, 12), float32
    """
    ori = as_tensor(orientation, dtype=torch.float32)
    acc = as_tensor(acceleration, dtype=torch.float32)
    if normalization == "root_relative":
        if root is None:
            raise ValueError(
                "root_relative normalisation needs a root sensor: include 'pelvis' in the pool "
                "or use normalization='global'"
            )
        r_inv = ori[..., root : root + 1, :, :].transpose(-1, -2)
        a_root = acc[..., root : root + 1, :]
        leaf_acc = acc - a_root
        leaf_acc[..., root, :] = a_root[..., 0, :]
        acc = (r_inv @ leaf_acc.unsqueeze(-1)).squeeze(-1)
        new_ori = r_inv @ ori
        new_ori[..., root, :, :] = ori[..., root, :, :]
        ori = new_ori
    elif normalization != "global":
        raise ValueError(
            f"unknown normalization {normalization!r}; use 'global' or 'root_relative'"
        )
    return torch.cat((ori.flatten(-2), acc / acc_scale), dim=-1)


def features_to_imu(
    features: torch.Tensor,
    *,
    normalization: str = "global",
    root: int | None = None,
    acc_scale: float = ACC_SCALE,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Invert :func:`imu_features`: the global orientation and free acceleration behind
    ``features``, e.g. to apply the sensor error model to windows.

    Parameters
    ----------
    features : Tensor, shape (..., S, 12)
    normalization, root, acc_scale
        As given to :func:`imu_features`.

    Returns
    -------
    orientation : Tensor, shape (..., S, 3, 3)
    acceleration : Tensor, shape (..., S, 3), m/s^2
    """
    ori = features[..., :9].unflatten(-1, (3, 3))
    acc = features[..., 9:] * acc_scale
    if normalization == "root_relative":
        if root is None:
            raise ValueError("root_relative features need the root sensor's index")
        r = ori[..., root : root + 1, :, :]
        glob_ori = r @ ori
        glob_ori[..., root, :, :] = ori[..., root, :, :]
        rotated = (r @ acc.unsqueeze(-1)).squeeze(-1)  # R_r (leaf - root), R_r root
        a_root = rotated[..., root : root + 1, :]
        glob_acc = rotated + a_root
        glob_acc[..., root, :] = a_root[..., 0, :]
        return glob_ori, glob_acc
    if normalization != "global":
        raise ValueError(
            f"unknown normalization {normalization!r}; use 'global' or 'root_relative'"
        )
    return ori, acc


def mirror_imu(imu, mount_rotations: np.ndarray | None = None):
    """The IMU signals of the mirrored motion: sites swapped left/right and reflected.

    Parameters
    ----------
    imu : placement.body.imu.IMU
        Orientation (T, S, 3, 3), acceleration (T, S, 3) in the global frame.
    mount_rotations : ndarray, shape (S, 3, 3), optional
        Each sensor's rotation from its segment's frame (identity for joint sites; a body's
        ``mount_rotations(pool)`` for surface sites).  A reflected sensor frame is
        left-handed, so a real sensor on the mirrored site is mounted by that site's own
        rotation: ``O'_j = M O_i R_i^T M R_j`` with ``i`` the mirror of ``j``.  ``None``: the
        sensor frames are the segments' (joint sites).

    Returns
    -------
    IMU
        Same sites in the same order.
    """
    perm = mirror_permutation(imu.sites)
    orientation = imu.orientation
    if mount_rotations is not None:
        mounts = np.asarray(mount_rotations, dtype=np.float64)
        segment = orientation @ np.swapaxes(mounts, -1, -2)  # O_i R_i^T: the segment's frame
        mirrored = mirror_rotations(segment, perm, axis=1) @ mounts
    else:
        mirrored = mirror_rotations(orientation, perm, axis=1)
    return IMU(
        mirrored.astype(imu.orientation.dtype),
        mirror_vectors(imu.acceleration, perm).astype(imu.acceleration.dtype),
        imu.sites,
        imu.fps,
    )
