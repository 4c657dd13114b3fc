"""Physics and statistics of the IMU error model: gravity in the sensor frame, the calibration
back to global free acceleration, noise and bias random walk at their stated sizes, gyro drift,
mounting offset, dropout, seeding."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from placement.body.imu import IMU
from placement.body.sensor_errors import (
    GRAVITY,
    UP,
    ErrorModel,
    _integrated_orientation,
    apply_errors,
    calibrate_to_global,
    specific_force,
)
from placement.core.errors import InputError


def _imu(t: int, s: int, fps: float = 60.0, seed: int = 0, still: bool = True) -> IMU:
    rng = np.random.default_rng(seed)
    if still:
        ori = np.broadcast_to(Rotation.random(s, random_state=seed).as_matrix(), (t, s, 3, 3))
        acc = np.zeros((t, s, 3))
    else:
        angles = np.cumsum(rng.normal(0, 0.05, size=(t, s, 3)), axis=0)
        ori = Rotation.from_rotvec(angles.reshape(-1, 3)).as_matrix().reshape(t, s, 3, 3)
        acc = rng.normal(0, 3.0, size=(t, s, 3))
    return IMU(
        ori.astype(np.float32), acc.astype(np.float32), tuple(f"s{i}" for i in range(s)), fps
    )


def test_a_still_sensor_reads_gravity_up_in_its_own_frame():
    r = Rotation.random(5, random_state=1).as_matrix()
    f = specific_force(r, np.zeros((5, 3)))
    np.testing.assert_allclose(f, np.einsum("nji,j->ni", r, GRAVITY * UP), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(f, axis=-1), GRAVITY)
    # a sensor lying level (identity) reads +9.81 on its y axis
    np.testing.assert_allclose(specific_force(np.eye(3), np.zeros(3)), [0, GRAVITY, 0])


def test_calibration_recovers_the_global_free_acceleration():
    rng = np.random.default_rng(2)
    r = Rotation.random(50, random_state=3).as_matrix()
    a = rng.normal(0, 5, size=(50, 3))
    np.testing.assert_allclose(calibrate_to_global(r, specific_force(r, a)), a, atol=1e-12)


def test_an_ideal_model_changes_nothing():
    imu = _imu(40, 3, still=False)
    out = apply_errors(imu, ErrorModel(), seed=0)
    np.testing.assert_allclose(out.orientation, imu.orientation, atol=1e-6)
    np.testing.assert_allclose(out.acceleration, imu.acceleration, atol=1e-4)


def test_white_noise_has_the_stated_density():
    fps, density = 100.0, 0.02  # m/s^2/sqrt(Hz)
    imu = _imu(20_000, 2, fps=fps)
    out = apply_errors(imu, ErrorModel(acc_noise_density=density), seed=4)
    # still sensors, exact orientation: the calibrated acceleration is the noise, rotated
    sd = out.acceleration.astype(np.float64).std(axis=0)
    expected = density * np.sqrt(fps)
    # the standard deviation of a sample sd is sd / sqrt(2n): 0.5 % here, allow 4 of them
    np.testing.assert_allclose(sd, expected, rtol=0.02)


def test_bias_random_walk_grows_with_the_square_root_of_time():
    fps, walk, t = 60.0, 0.05, 601  # m/s^2/sqrt(s)
    imu = _imu(t, 300, fps=fps)
    out = apply_errors(imu, ErrorModel(acc_bias_walk=walk), seed=5)
    acc = out.acceleration.astype(np.float64)
    final = acc[-1] - acc[0]  # bias moved over (t-1)/fps seconds, 900 draws (300 sensors x 3)
    expected_var = walk**2 * (t - 1) / fps
    # the sample variance of 900 normals is within 4 x sqrt(2/900) = 19 % of the truth
    assert final.var() == pytest.approx(expected_var, rel=0.19)
    half = acc[t // 2] - acc[0]
    assert half.var() == pytest.approx(expected_var / 2, rel=0.19)


def test_a_constant_gyro_bias_tilts_the_orientation_and_leaks_gravity():
    fps, t = 60.0, 121
    imu = IMU(
        np.broadcast_to(np.eye(3, dtype=np.float32), (t, 1, 3, 3)).copy(),
        np.zeros((t, 1, 3), dtype=np.float32),
        ("s0",),
        fps,
    )
    b = np.deg2rad(5.0)  # rad/s about x, a horizontal axis; N(0, b) drawn: fix it instead
    ori = imu.orientation.astype(np.float64)
    err = np.zeros((t, 1, 3))
    err[..., 0] = b
    drifted = _integrated_orientation(ori, err, ori[0], 1 / fps)
    angle = Rotation.from_matrix(drifted[-1, 0]).magnitude()
    assert angle == pytest.approx(b * (t - 1) / fps, rel=1e-9)  # 10 degrees after 2 s
    leak = calibrate_to_global(drifted, specific_force(ori, np.zeros((t, 1, 3))))
    assert np.linalg.norm(leak[-1, 0]) == pytest.approx(2 * GRAVITY * np.sin(angle / 2), rel=1e-6)


def test_integration_without_error_reproduces_the_motion():
    imu = _imu(200, 4, still=False)
    ori = imu.orientation.astype(np.float64)
    again = _integrated_orientation(ori, np.zeros((200, 4, 3)), ori[0], 1 / 60)
    np.testing.assert_allclose(again, ori, atol=1e-5)


def test_mounting_offset_rotates_the_frame_but_calibration_follows_it():
    imu = _imu(30, 2, still=False)
    out = apply_errors(imu, ErrorModel(mount_offset_deg=20.0), seed=6)
    angle = np.rad2deg(
        Rotation.from_matrix(
            np.einsum("tsji,tsjk->tsik", imu.orientation, out.orientation).reshape(-1, 3, 3)
        ).magnitude()
    )
    assert angle.max() > 5 and np.ptp(angle.reshape(30, 2), axis=0).max() < 1e-3  # fixed offset
    # the reported orientation is the sensor's own, so the calibration still recovers a
    np.testing.assert_allclose(out.acceleration, imu.acceleration, atol=1e-3)


def test_dropout_reads_zero_for_spans_and_errors_are_seeded():
    imu = _imu(6000, 4, still=False)
    model = ErrorModel(acc_noise_density=0.01, dropout_per_s=0.2, dropout_s=0.5)
    a, b, c = (apply_errors(imu, model, seed=s) for s in (7, 7, 8))
    np.testing.assert_array_equal(a.acceleration, b.acceleration)
    assert not np.array_equal(a.acceleration, c.acceleration)
    dropped = ~a.orientation.any(axis=(-1, -2))
    assert np.array_equal(dropped, ~a.acceleration.any(axis=-1))  # both arrays zero together
    # 100 s per sensor at 0.2 drops/s of ~0.5 s: about 10 % of samples (loosely: overlaps)
    assert 0.03 < dropped.mean() < 0.2


@pytest.mark.parametrize("bad", [{"acc_noise_density": -1}, {"gyro_bias_sd": float("nan")},
                                 {"dropout_s": 0}, {"mount_offset_deg": "5"}])  # fmt: skip
def test_bad_parameters_are_named(bad):
    with pytest.raises(InputError, match=next(iter(bad))):
        ErrorModel(**bad)


def test_a_gyro_scale_error_over_or_under_turns_in_proportion():
    fps, t, w = 60.0, 121, np.deg2rad(30.0)  # 30 deg/s about x for 2 s: 60 deg
    angles = w * np.arange(t) / fps
    ori = Rotation.from_rotvec(np.outer(angles, [1.0, 0, 0])).as_matrix()[:, None]
    for scale in (0.9, 1.0, 1.05):
        out = _integrated_orientation(ori, np.zeros((t, 1, 3)), ori[0], 1 / fps, scale)
        turned = Rotation.from_matrix(out[-1, 0]).magnitude()
        assert turned == pytest.approx(w * (t - 1) / fps * scale, rel=1e-9)
    # through the error model: a 5 % scale error, drawn per sensor and axis, is a drift
    imu = IMU(ori.astype(np.float32), np.zeros((t, 1, 3), np.float32), ("s0",), fps)
    drifted = apply_errors(imu, ErrorModel(gyro_scale_sd=0.05), seed=3)
    err = Rotation.from_matrix(
        (imu.orientation[-1, 0].T @ drifted.orientation[-1, 0]).astype(np.float64)
    ).magnitude()
    assert 0 < np.rad2deg(err) < 20


def test_an_accelerometer_saturates_at_its_full_scale_on_each_axis():
    """A level sensor under 5 g sideways reads its 4 g full scale on x and gravity on y."""
    t = 30
    imu = IMU(np.broadcast_to(np.eye(3, dtype=np.float32), (t, 1, 3, 3)).copy(),
              np.tile(np.float32([5 * GRAVITY, 0, 0]), (t, 1, 1)), ("s0",), 60.0)  # fmt: skip
    out = apply_errors(imu, ErrorModel(acc_range_g=4.0), seed=0)
    np.testing.assert_allclose(out.acceleration[:, 0], [[4 * GRAVITY, 0, 0]] * t, rtol=1e-6)
    # within range, nothing changes; a 1 g range clips gravity itself, as a real sensor does
    assert np.allclose(apply_errors(imu, ErrorModel(acc_range_g=8.0)).acceleration,
                       imu.acceleration)  # fmt: skip
    still = IMU(imu.orientation, np.zeros_like(imu.acceleration), ("s0",), 60.0)
    tipped = apply_errors(still, ErrorModel(acc_range_g=0.5)).acceleration
    np.testing.assert_allclose(tipped[:, 0, 1], -0.5 * GRAVITY, rtol=1e-6)


def test_a_gyroscope_saturates_so_a_fast_turn_is_under_integrated():
    fps, t, w = 100.0, 11, np.deg2rad(1000.0)  # 1000 deg/s about x for 0.1 s: 100 deg
    angles = w * np.arange(t) / fps
    ori = Rotation.from_rotvec(np.outer(angles, [1.0, 0, 0])).as_matrix()[:, None]
    limit = np.array([np.deg2rad(500.0)])
    out = _integrated_orientation(ori, np.zeros((t, 1, 3)), ori[0], 1 / fps, 1.0, limit)
    assert np.rad2deg(Rotation.from_matrix(out[-1, 0]).magnitude()) == pytest.approx(50.0)
    free = _integrated_orientation(ori, np.zeros((t, 1, 3)), ori[0], 1 / fps, 1.0, limit * 0)
    assert np.rad2deg(Rotation.from_matrix(free[-1, 0]).magnitude()) == pytest.approx(100.0)
