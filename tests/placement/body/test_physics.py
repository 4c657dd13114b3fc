"""Physics of the skeleton and of IMU synthesis."""

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from placement.body.imu import finite_difference_acceleration, synthesize
from placement.body.motion import Motion
from placement.body.skeleton import Skeleton
from placement.core.sites import SMPL_SITES


def _identity(t):
    return np.tile(np.eye(3), (t, 24, 1, 1))


def test_zero_pose_gives_rest_skeleton():
    body = Skeleton(1.80)
    trans = np.array([0.3, 1.0, -2.0])
    glob, joints = body.forward_kinematics(torch.tensor(_identity(1)), torch.tensor(trans[None]))
    np.testing.assert_allclose(joints[0].numpy(), body.rest_joints() + trans, atol=1e-12)
    np.testing.assert_allclose(glob[0].numpy(), _identity(1)[0])


def test_rest_skeleton_proportions():
    body = Skeleton(1.70)
    j = body.rest_joints()
    assert j[15, 1] - j[7, 1] == pytest.approx((0.900 - 0.039) * 1.70, rel=1e-6)
    assert np.linalg.norm(j[18] - j[16]) == pytest.approx(0.186 * 1.70, rel=1e-6)  # upper arm
    assert j[1, 0] > 0 > j[2, 0]  # x points to the subject's left
    assert body.pelvis_height() == pytest.approx(0.56 * 1.70, rel=1e-6)


def test_mounting_points_are_off_the_joint_centre():
    body = Skeleton()
    rest = body.rest_joints()
    mounts = body.mount_points(
        torch.tensor(_identity(1)), torch.zeros(1, 3, dtype=torch.float64), SMPL_SITES
    )[0].numpy()
    dist = np.linalg.norm(mounts - rest, axis=1)
    assert (dist > 0.01).all()
    # the shin sensor sits between knee and ankle, in front of the bone
    assert rest[7, 1] < mounts[4, 1] < rest[4, 1] and mounts[4, 2] > rest[4, 2]


def test_constant_velocity_root_gives_zero_acceleration():
    t = 120
    trans = np.linspace(0, 1, t)[:, None] * np.array([1.5, 0.2, -0.7])
    imu = synthesize(Motion(_identity(t), trans, 60.0), Skeleton())
    assert np.abs(imu.acceleration).max() < 1e-3


@pytest.mark.parametrize("smoothing", [1, 4])
def test_constant_root_acceleration_is_recovered_in_m_per_s2(smoothing):
    t, fps = 90, 60.0
    time = np.arange(t) / fps
    a = np.array([0.0, -9.81, 2.0])  # a free-fall-like motion: gravity is not added back
    trans = 0.5 * time[:, None] ** 2 * a
    imu = synthesize(Motion(_identity(t), trans, fps), Skeleton(), smoothing=smoothing)
    np.testing.assert_allclose(
        imu.acceleration, np.broadcast_to(a, imu.acceleration.shape), atol=2e-3
    )


def test_spinning_segment_gives_centripetal_acceleration():
    """Left elbow spins at omega about the vertical: |a| at the forearm mount = omega^2 r."""
    t, fps, omega = 240, 60.0, 2 * np.pi * 0.5
    time = np.arange(t) / fps
    rot = _identity(t)
    rot[:, 18] = Rotation.from_rotvec(omega * time[:, None] * [0, 1, 0]).as_matrix()
    body = Skeleton()
    imu = synthesize(Motion(rot, np.zeros((t, 3)), fps), body, SMPL_SITES.subset(["left_elbow"]))
    offset = body.mount_offsets()[18]
    r = np.linalg.norm(offset[[0, 2]])  # distance from the vertical spin axis
    mag = np.linalg.norm(imu.acceleration[5:-5, 0], axis=-1)
    # second difference of a circle: (2 - 2 cos(w dt)) / dt^2 * r, which tends to w^2 r
    dt = 1 / fps
    expected = (2 - 2 * np.cos(omega * dt)) / dt**2 * r
    np.testing.assert_allclose(mag, expected, rtol=1e-4)
    assert expected == pytest.approx(omega**2 * r, rel=1e-3)


def test_orientation_is_global_joint_rotation():
    rot = _identity(10)
    r1 = Rotation.from_euler("x", 40, degrees=True).as_matrix()
    rot[:, 1] = r1  # left hip
    rot[:, 4] = r1  # left knee
    imu = synthesize(Motion(rot, np.zeros((10, 3)), 60), Skeleton())
    np.testing.assert_allclose(imu.orientation[0, 4], r1 @ r1, atol=1e-6)


def test_input_is_resampled_to_60hz():
    imu = synthesize(Motion(_identity(240), np.zeros((240, 3)), 120.0), Skeleton())
    assert imu.fps == 60 and imu.acceleration.shape[0] == 120


def test_finite_difference_validates():
    with pytest.raises(ValueError, match="smoothing"):
        finite_difference_acceleration(torch.zeros(10, 3), 60, 0)
    with pytest.raises(ValueError, match="3 frames"):
        finite_difference_acceleration(torch.zeros(2, 3), 60, 1)
