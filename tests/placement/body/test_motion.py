import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from placement.body.motion import Motion


def _motion(t=10, fps=60.0):
    rot = np.tile(np.eye(3), (t, 24, 1, 1))
    return Motion(rot, np.zeros((t, 3)), fps)


def test_valid_motion():
    m = _motion()
    assert m.n_frames == 10 and m.duration == pytest.approx(10 / 60)
    assert m.rotations.dtype == np.float32


@pytest.mark.parametrize(
    "rot_shape, trans_shape, match",
    [((10, 23, 3, 3), (10, 3), r"\(T, 24, 3, 3\)"), ((10, 72), (10, 3), "axis-angle"),
     ((10, 24, 3, 3), (9, 3), "translation")],
)  # fmt: skip
def test_bad_shapes_say_what_is_wrong(rot_shape, trans_shape, match):
    with pytest.raises(ValueError, match=match):
        Motion(np.zeros(rot_shape), np.zeros(trans_shape), 60)


def test_nan_is_refused_with_frame():
    rot = np.tile(np.eye(3), (10, 24, 1, 1))
    rot[4, 3, 0, 0] = np.nan
    with pytest.raises(ValueError, match=r"NaN.*\[4\]"):
        Motion(rot, np.zeros((10, 3)), 60)


def test_non_rotation_is_refused():
    rot = np.tile(np.eye(3), (10, 24, 1, 1))
    rot[2, 5] *= 1.1
    with pytest.raises(ValueError, match="frame 2, joint 5"):
        Motion(rot, np.zeros((10, 3)), 60)
    rot = np.tile(np.eye(3), (10, 24, 1, 1))
    rot[2, 5, 0, 0] = -1  # a reflection: orthonormal but det -1
    with pytest.raises(ValueError, match="not all rotation"):
        Motion(rot, np.zeros((10, 3)), 60)


def test_bad_fps():
    with pytest.raises(ValueError, match="fps"):
        _motion(fps=0)


def test_resample_decimates_integer_multiples():
    m = _motion(t=120, fps=120)
    r = m.resample(60)
    assert r.n_frames == 60 and r.fps == 60


def test_resample_interpolates_other_rates():
    t = 200
    fps = 59.94
    angle = np.linspace(0, 1.0, t)
    rot = np.tile(np.eye(3), (t, 24, 1, 1))
    rot[:, 4] = Rotation.from_rotvec(angle[:, None] * [1, 0, 0]).as_matrix()
    trans = np.stack([angle, angle, angle], -1)
    r = Motion(rot, trans, fps).resample(60)
    assert r.fps == 60
    assert r.n_frames == int((t - 1) / fps * 60) + 1
    times = np.arange(r.n_frames) / 60
    expected = np.interp(times, np.arange(t) / fps, angle)
    got = Rotation.from_matrix(r.rotations[:, 4]).as_rotvec()[:, 0]
    np.testing.assert_allclose(got, expected, atol=1e-5)
    np.testing.assert_allclose(r.translation[:, 0], expected, atol=1e-5)


def test_resampling_keeps_a_constant_acceleration_constant():
    # a 30 Hz recording of a body falling freely, upsampled to 60 Hz: linear interpolation
    # would read 0 between the source frames and 2 g at them; the spline reads g throughout
    import torch

    from placement.body.imu import finite_difference_acceleration

    t = np.arange(31) / 30.0
    trans = np.stack([0 * t, -0.5 * 9.81 * t**2, 0 * t], -1)
    angle = 0.5 * 3.0 * t**2  # constant angular acceleration of 3 rad/s^2 about x
    rot = np.tile(np.eye(3), (len(t), 24, 1, 1))
    rot[:, 4] = Rotation.from_rotvec(angle[:, None] * [1, 0, 0]).as_matrix()
    r = Motion(rot, trans, 30.0).resample(60)
    acc = finite_difference_acceleration(torch.from_numpy(r.translation), 60.0).numpy()
    np.testing.assert_allclose(acc[:, 1], -9.81, rtol=1e-6)
    got = np.unwrap(Rotation.from_matrix(r.rotations[:, 4].astype(np.float64)).as_rotvec()[:, 0])
    # RotationSpline's ends are natural (no angular acceleration), so check the interior
    np.testing.assert_allclose((np.diff(got, 2) * 60**2)[10:-10], 3.0, atol=0.05)
