"""What a real IMU adds to ideal synthetic signals: gravity in its own frame, noise, bias,
drift, mounting offset, saturation and dropout, then the calibration back to the global frame.

Ideal synthesis (:func:`placement.body.imu.synthesize`) gives each sensor's orientation
(sensor-to-global, y up) and its free acceleration in the global frame.  A real accelerometer
measures *specific force in its own frame*, ``f = R^T (a - g)`` with ``g = (0, -9.81, 0)`` m/s^2,
so a still sensor reads +9.81 m/s^2 along the global up axis expressed in its frame.  The
sparse-IMU pipelines (DIP, TransPose) rotate readings back with the measured orientation and
remove gravity, ``a' = R' f' + g``; every error below enters before that step, so the error of
the calibration itself (a tilted orientation leaks gravity into the acceleration) is modelled.

Noise follows the continuous-time convention of datasheets and of Kalibr's IMU noise model
(https://github.com/ethz-asl/kalibr/wiki/IMU-Noise-Model): a white-noise density ``N`` (units
per sqrt(Hz)) gives a per-sample standard deviation ``N * sqrt(fs)``; a bias random walk of
density ``B`` (units per sqrt(s)) moves the bias by ``B * sqrt(dt)`` per sample.  Gyroscope errors
reach the orientation by integration (``R'(t+1) = R'(t) exp((w + e) dt)``, exact when e = 0),
which is the pessimistic case of a sensor without magnetometer/gravity correction; an
orientation-noise term models a fusion filter's residual instead.

Mounting *slip* is modelled as a slowly wandering extra rotation of the sensor on its segment
(an Ornstein-Uhlenbeck process on the rotation vector): the band turns around the wrist, the
phone tilts in the pocket.  Because the calibration uses the measured orientation, a pure
rotation leaves the calibrated acceleration right and corrupts the orientation.  *Slide*, the
sensor's point wandering over the skin, adds the lever-arm acceleration of that moving point,
the second difference of ``R(t) d(t)``.  *Latency* delays a sensor's
stream by whole frames; a lower *sample rate* holds each sample until the next (zero-order
hold).  Parameters can differ per site (:func:`apply_errors` takes one model per sensor); the
device profiles in :mod:`placement.body.sensor_profiles` give sourced values.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, fields
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation

from placement.core.errors import InputError

if TYPE_CHECKING:
    from placement.body.imu import IMU

#: Standard gravity, m/s^2 (the synthetic frame is y up).
GRAVITY = 9.80665
UP = np.array([0.0, 1.0, 0.0])


def specific_force(orientation: np.ndarray, free_acceleration: np.ndarray) -> np.ndarray:
    """What an ideal accelerometer reads in its own frame, m/s^2.

    Parameters
    ----------
    orientation : ndarray, shape (..., 3, 3)
        Sensor-to-global rotation.
    free_acceleration : ndarray, shape (..., 3)
        Acceleration of the sensor in the global frame, gravity excluded, m/s^2.

    Returns
    -------
    ndarray, shape (..., 3)
        ``R^T (a + 9.81 * up)``.
    """
    f_global = np.asarray(free_acceleration, dtype=np.float64) + GRAVITY * UP
    return np.einsum("...ji,...j->...i", np.asarray(orientation, dtype=np.float64), f_global)


def calibrate_to_global(orientation: np.ndarray, sensor_force: np.ndarray) -> np.ndarray:
    """The pipelines' calibration: rotate readings to the global frame, remove gravity.

    ``R f - 9.81 * up``, the inverse of :func:`specific_force` for the same ``R``.
    """
    f = np.asarray(sensor_force, dtype=np.float64)
    return (
        np.einsum("...ij,...j->...i", np.asarray(orientation, dtype=np.float64), f) - GRAVITY * UP
    )


@dataclass(frozen=True)
class ErrorModel:
    """Parameters of one sensor's errors (all zero: an ideal sensor).

    Parameters
    ----------
    acc_noise_density : float
        Accelerometer white noise, m/s^2/sqrt(Hz).
    acc_bias_sd : float
        Constant accelerometer bias per sequence and axis, standard deviation, m/s^2.
    acc_bias_walk : float
        Accelerometer bias random walk, m/s^2/sqrt(s).
    acc_scale_sd : float
        Per-axis scale-factor error, standard deviation (0.01 = 1 %).
    gyro_noise_density : float
        Gyroscope white noise, rad/s/sqrt(Hz).
    gyro_bias_sd : float
        Constant gyroscope bias per sequence and axis, rad/s.
    gyro_bias_walk : float
        Gyroscope bias random walk, rad/s/sqrt(s).
    gyro_scale_sd : float
        Per-axis gyroscope scale-factor error, standard deviation (0.01 = 1 %).
    orientation_noise_deg : float
        White noise on the reported orientation (a fusion filter's residual), degrees per axis.
    mount_offset_deg : float
        Fixed sensor-to-segment rotation per sequence (uncalibrated mounting), degrees per axis.
    dropout_per_s : float
        Rate at which a sensor drops out, per second.
    dropout_s : float
        Mean length of a dropout, seconds (exponential); a dropped sensor reads zeros, the
        library's convention for an absent site.
    slip_deg : float
        Mounting slip: standard deviation of a wandering extra sensor-to-segment rotation,
        degrees per axis (stationary Ornstein-Uhlenbeck process).
    slip_tau_s : float
        Correlation time of the slip and the slide, seconds (> 0).
    slide_cm : float
        Mounting slide: the sensor's point wanders over the skin, a smooth random
        displacement in the segment frame (knots every ``slip_tau_s`` joined by a cubic
        spline), standard deviation per axis in cm; it adds the lever-arm acceleration of the
        moving point (:func:`lever_arm_acceleration`).
    latency_s : float
        Delay of the sensor's stream, seconds (rounded to whole frames).
    rate_hz : float
        The sensor's own sample rate, Hz; below the stream's rate each sample is held until the
        next (0: the stream's rate).
    acc_range_g : float
        Accelerometer full scale, in g (9.80665 m/s^2): each axis of the specific force reads
        at most this much either way, as a sensor saturates in an impact (0: no limit).
    gyro_range_dps : float
        Gyroscope full scale, degrees per second per axis (0: no limit).  It acts where the
        orientation is integrated from the gyroscope, i.e. when a gyroscope error is modelled.
    """

    acc_noise_density: float = 0.0
    acc_bias_sd: float = 0.0
    acc_bias_walk: float = 0.0
    acc_scale_sd: float = 0.0
    gyro_noise_density: float = 0.0
    gyro_bias_sd: float = 0.0
    gyro_bias_walk: float = 0.0
    gyro_scale_sd: float = 0.0
    orientation_noise_deg: float = 0.0
    mount_offset_deg: float = 0.0
    dropout_per_s: float = 0.0
    dropout_s: float = 0.5
    slip_deg: float = 0.0
    slip_tau_s: float = 2.0
    slide_cm: float = 0.0
    latency_s: float = 0.0
    rate_hz: float = 0.0
    acc_range_g: float = 0.0
    gyro_range_dps: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if (
                isinstance(v, bool)
                or not isinstance(v, (int, float))
                or not np.isfinite(v)
                or v < 0
            ):
                raise InputError(f"ErrorModel.{f.name} must be a number >= 0; got {v!r}")
        for name in ("dropout_s", "slip_tau_s"):
            if getattr(self, name) <= 0:
                raise InputError(f"ErrorModel.{name} must be > 0; got {getattr(self, name)!r}")

    @property
    def is_ideal(self) -> bool:
        """No error at all (the default model)."""
        return self == ErrorModel(dropout_s=self.dropout_s, slip_tau_s=self.slip_tau_s)

    @property
    def uses_gyro(self) -> bool:
        """A gyroscope error is modelled, so the orientation is integrated from its rates."""
        return bool(
            self.gyro_noise_density or self.gyro_bias_sd or self.gyro_bias_walk
            or self.gyro_scale_sd
        )  # fmt: skip

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


def _per_site(models: Sequence[ErrorModel]) -> dict[str, np.ndarray]:
    """Each parameter as an (S,) array, one entry per sensor."""
    return {f.name: np.array([getattr(m, f.name) for m in models]) for f in fields(ErrorModel)}


def _random_walk(rng, shape, step_sd: np.ndarray, start_sd: np.ndarray) -> np.ndarray:
    """Constant N(0, start_sd) plus a random walk of ``step_sd`` per sample along the time axis
    (axis 1 of ``shape`` = (B, T, S, 3)); the sds are per sensor, shape (S,)."""
    b, t, s, c = shape
    start = rng.normal(0.0, 1.0, size=(b, 1, s, c)) * start_sd[:, None]
    if not step_sd.any():
        return np.broadcast_to(start, shape).copy()
    steps = rng.normal(0.0, 1.0, size=shape) * step_sd[:, None]
    steps[:, 0] = 0.0
    return start + np.cumsum(steps, axis=1)


def _rotations(vec: np.ndarray) -> np.ndarray:
    return Rotation.from_rotvec(vec.reshape(-1, 3)).as_matrix().reshape(*vec.shape[:-1], 3, 3)


def _small_rotations(rng, shape, sd_rad: np.ndarray) -> np.ndarray:
    """Rotations whose rotation-vector components are N(0, sd_rad[site]), shape ``shape + (3,
    3)`` with the sensor axis last in ``shape``."""
    return _rotations(rng.normal(0.0, 1.0, size=(*shape, 3)) * sd_rad[:, None])


def _ou(rng, b: int, t: int, sd: np.ndarray, tau_s: np.ndarray, dt: float) -> np.ndarray:
    """(B, T, S, 3) stationary Ornstein-Uhlenbeck vectors: per-axis sd ``sd[site]``,
    correlation time ``tau_s[site]``."""
    a = np.exp(-dt / tau_s)[:, None]  # (S, 1)
    kick = np.sqrt(1.0 - a**2) * sd[:, None]
    vec = np.empty((b, t, len(sd), 3))
    vec[:, 0] = rng.normal(0.0, 1.0, size=(b, len(sd), 3)) * sd[:, None]
    draws = rng.normal(0.0, 1.0, size=(b, t, len(sd), 3))
    for i in range(1, t):  # a recursion in time; vectorised over windows and sensors
        vec[:, i] = a * vec[:, i - 1] + kick * draws[:, i]
    return vec


def _smooth_wander(rng, b: int, t: int, sd: np.ndarray, tau_s: np.ndarray, dt: float):
    """(B, T, S, 3) twice-differentiable wander: independent N(0, sd) knots every ``tau_s``
    seconds (random phase) joined by a cubic spline.  A position needs this smoothness: an
    Ornstein-Uhlenbeck path has no second derivative, and its second difference would grow
    without bound with the frame rate."""
    from scipy.interpolate import CubicSpline

    out = np.zeros((b, t, len(sd), 3))
    times = np.arange(t) * dt
    for j in np.flatnonzero(sd):
        n = int(np.ceil(times[-1] / tau_s[j])) + 4 if t > 1 else 4
        knots = (np.arange(n) - 1 - rng.uniform()) * tau_s[j]
        values = rng.normal(0.0, sd[j], size=(n, b, 3))
        out[:, :, j] = np.moveaxis(CubicSpline(knots, values, axis=0)(times), 0, 1)
    return out


def lever_arm_acceleration(orientation: np.ndarray, offset: np.ndarray, fps: float) -> np.ndarray:
    """Acceleration a point gains by sitting at ``offset`` (segment frame, metres) from the
    mounting point: the second difference of its global displacement ``R(t) d(t)``.

    Parameters
    ----------
    orientation : ndarray, shape (..., T, S, 3, 3)
        Segment-to-global rotations, time on axis -4.
    offset : ndarray, shape (..., T, S, 3)
    fps : float

    Returns
    -------
    ndarray, shape (..., T, S, 3), m/s^2
        The end frames copy their neighbours (as the synthesis' own second difference).
    """
    disp = np.einsum("...ij,...j->...i", orientation, offset)
    out = np.empty_like(disp)
    out[..., 1:-1, :, :] = (
        disp[..., 2:, :, :] - 2 * disp[..., 1:-1, :, :] + disp[..., :-2, :, :]
    ) * fps**2
    out[..., 0, :, :] = out[..., 1, :, :]
    out[..., -1, :, :] = out[..., -2, :, :]
    return out


def _saturated(values: np.ndarray, limit: np.ndarray) -> np.ndarray:
    """(..., S, 3) readings clipped per axis to +-``limit[site]`` (0: no limit)."""
    bound = np.where(limit > 0, limit, np.inf)[:, None]
    return np.clip(values, -bound, bound)


def _integrated_orientation(
    true: np.ndarray,
    gyro_error: np.ndarray,
    start: np.ndarray,
    dt: float,
    scale: np.ndarray | float = 1.0,
    limit: np.ndarray | None = None,
) -> np.ndarray:
    """Integrate the true body-frame angular velocity, times the per-axis ``scale``, plus
    ``gyro_error`` from ``start``, each rate clipped to +-``limit[site]`` rad/s (0: none).

    ``true`` is (..., T, S, 3, 3) with time on axis -4, ``gyro_error`` (..., T, S, 3) in rad/s,
    ``start`` (..., S, 3, 3), ``scale`` broadcasts to (..., T-1, S, 3)."""
    rel = np.swapaxes(true[..., :-1, :, :, :], -1, -2) @ true[..., 1:, :, :, :]  # R(t)^T R(t+1)
    omega_dt = Rotation.from_matrix(rel.reshape(-1, 3, 3)).as_rotvec().reshape(*rel.shape[:-1])
    rate = omega_dt / dt * scale + gyro_error[..., :-1, :, :]
    if limit is not None:
        rate = _saturated(rate, limit)
    steps = _rotations(rate * dt)
    out = np.empty_like(true)
    out[..., 0, :, :, :] = start
    for i in range(true.shape[-4] - 1):  # a product of rotations: sequential by nature
        out[..., i + 1, :, :, :] = out[..., i, :, :, :] @ steps[..., i, :, :, :]
    return out


def _dropout_mask(rng, b: int, t: int, fps: float, rate: np.ndarray, mean_s: np.ndarray):
    """(B, T, S) True where the sensor reads."""
    s = len(rate)
    keep = np.ones((b, t, s), dtype=bool)
    counts = rng.poisson(np.broadcast_to(rate * t / fps, (b, s)))
    for i, j in zip(*np.nonzero(counts)):
        for start in rng.integers(0, t, size=counts[i, j]):
            length = max(1, int(round(rng.exponential(mean_s[j]) * fps)))
            keep[i, start : start + length, j] = False
    return keep


def _timing(t: int, fps: float, latency_s: np.ndarray, rate_hz: np.ndarray) -> np.ndarray:
    """(T, S) frame each sensor reports at each frame: delayed by its latency, held between
    its own samples."""
    frames = np.arange(t)[:, None].repeat(len(latency_s), axis=1)
    slow = (rate_hz > 0) & (rate_hz < fps)
    if slow.any():
        step = fps / np.where(slow, rate_hz, fps)
        frames = np.where(slow, np.floor(np.floor(frames / step) * step), frames).astype(int)
    delay = np.round(latency_s * fps).astype(int)
    return np.clip(frames - delay, 0, t - 1)


def corrupt(
    orientation: np.ndarray,
    acceleration: np.ndarray,
    fps: float,
    models: ErrorModel | Sequence[ErrorModel],
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """The error model on arrays; :func:`apply_errors` is the same for one :class:`IMU`.

    Parameters
    ----------
    orientation : ndarray, shape (B, T, S, 3, 3)
        Ideal sensor-to-global rotations of B independent sequences (or windows).
    acceleration : ndarray, shape (B, T, S, 3), m/s^2
        Ideal global free acceleration.
    fps : float
    models : ErrorModel or sequence of S ErrorModel
        One model for every sensor, or one per sensor.
    rng : Generator

    Returns
    -------
    orientation, acceleration : ndarray, float64, the shapes of the inputs
        Measured orientation and calibrated acceleration; dropped samples are zero.
    """
    ori = np.asarray(orientation, dtype=np.float64)
    b, t, s = ori.shape[:3]
    if isinstance(models, ErrorModel):
        models = [models] * s
    if len(models) != s:
        raise InputError(f"one ErrorModel per sensor is needed ({s}); got {len(models)}")
    p = _per_site(models)
    dt = 1.0 / fps
    frames = _timing(t, fps, p["latency_s"], p["rate_hz"])
    sensors = np.arange(s)
    ori = ori[:, frames, sensors]  # each sensor's stream, delayed and held
    acc = np.asarray(acceleration, dtype=np.float64)[:, frames, sensors]
    if p["slide_cm"].any() and t > 2:  # the point itself wanders over the segment
        offset = _smooth_wander(rng, b, t, p["slide_cm"] / 100.0, p["slip_tau_s"], dt)
        acc = acc + lever_arm_acceleration(ori, offset, fps)
    # the sensor's own frame: the segment's, turned by a fixed mounting offset and the slip
    sensor = ori @ _small_rotations(rng, (b, 1, s), np.deg2rad(p["mount_offset_deg"]))
    if p["slip_deg"].any():
        slip = _ou(rng, b, t, np.deg2rad(p["slip_deg"]), p["slip_tau_s"], dt)
        sensor = sensor @ _rotations(slip)
    force = specific_force(sensor, acc)
    scale = 1.0 + rng.normal(0.0, 1.0, size=(b, 1, s, 3)) * p["acc_scale_sd"][:, None]
    bias = _random_walk(rng, (b, t, s, 3), p["acc_bias_walk"] * np.sqrt(dt), p["acc_bias_sd"])
    noise_sd = p["acc_noise_density"] * np.sqrt(fps)
    noise = rng.normal(0.0, 1.0, size=(b, t, s, 3)) * noise_sd[:, None]
    measured_force = _saturated(force * scale + bias + noise, p["acc_range_g"] * GRAVITY)
    measured = sensor
    if any(m.uses_gyro for m in models) and t > 1:
        gyro_bias = _random_walk(
            rng, (b, t, s, 3), p["gyro_bias_walk"] * np.sqrt(dt), p["gyro_bias_sd"]
        )
        gyro_sd = p["gyro_noise_density"] * np.sqrt(fps)
        gyro_noise = rng.normal(0.0, 1.0, size=(b, t, s, 3)) * gyro_sd[:, None]
        gyro_scale = 1.0 + rng.normal(0.0, 1.0, size=(b, 1, s, 3)) * p["gyro_scale_sd"][:, None]
        measured = _integrated_orientation(
            sensor, gyro_bias + gyro_noise, sensor[:, 0], dt, gyro_scale,
            np.deg2rad(p["gyro_range_dps"]),
        )  # fmt: skip
    if p["orientation_noise_deg"].any():
        measured = measured @ _small_rotations(
            rng, (b, t, s), np.deg2rad(p["orientation_noise_deg"])
        )
    acc = calibrate_to_global(measured, measured_force)
    keep = _dropout_mask(rng, b, t, fps, p["dropout_per_s"], p["dropout_s"])
    return np.where(keep[..., None, None], measured, 0.0), np.where(keep[..., None], acc, 0.0)


def apply_errors(
    imu: IMU, model: ErrorModel | Sequence[ErrorModel], seed: int | np.random.Generator = 0
) -> IMU:
    """A real sensor's version of ``imu``: errors applied in the sensor frame, then the
    calibration back to global free acceleration (see the module docstring).

    Parameters
    ----------
    imu : IMU
        Ideal orientation (T, S, 3, 3) and global free acceleration (T, S, 3).
    model : ErrorModel or sequence of ErrorModel
        The same model for every sensor, or one per sensor (in ``imu.sites`` order).
    seed : int or Generator
        Every draw comes from it, so the same seed gives the same errors.

    Returns
    -------
    IMU
        Measured orientation and calibrated acceleration, float32; dropped samples are zero.
    """
    from placement.body.imu import IMU  # here: the error models themselves need no torch

    rng = np.random.default_rng(seed)
    ori, acc = corrupt(imu.orientation[None], imu.acceleration[None], imu.fps, model, rng)
    return IMU(ori[0].astype(np.float32), acc[0].astype(np.float32), imu.sites, imu.fps)
