"""Body models and physics: the body contract, the built-in skeleton, SMPL bodies, motion,
rotations and IMU synthesis (the names below are imported on first use:
:mod:`placement.core.lazy`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from placement.core.lazy import lazy_attributes

if TYPE_CHECKING:
    from placement.body.base import BodyModel
    from placement.body.imu import IMU, imu_features, synthesize
    from placement.body.motion import TARGET_FPS, Motion
    from placement.body.skeleton import Skeleton

__all__ = ["BodyModel", "IMU", "Motion", "Skeleton", "TARGET_FPS", "imu_features", "synthesize"]

__getattr__ = lazy_attributes(__name__, {
    "BodyModel": "base", "IMU": "imu", "imu_features": "imu", "synthesize": "imu",
    "Motion": "motion", "TARGET_FPS": "motion", "Skeleton": "skeleton",
})  # fmt: skip
