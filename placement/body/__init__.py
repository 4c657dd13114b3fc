"""Body models and physics: the body contract, the built-in skeleton, SMPL bodies, motion,
rotations and IMU synthesis."""

from placement.body.base import BodyModel
from placement.body.imu import IMU, imu_features, synthesize
from placement.body.motion import TARGET_FPS, Motion
from placement.body.skeleton import Skeleton

__all__ = ["BodyModel", "IMU", "Motion", "Skeleton", "TARGET_FPS", "imu_features", "synthesize"]
