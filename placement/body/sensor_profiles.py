"""Device profiles: error-model parameters of real sensor classes, with where each value
comes from, and the per-site assignment ("a watch on the wrist, a phone in the pocket").

Noise densities and bias figures come from datasheets.  What matters most for pose
estimation from consumer devices (the fusion filter's orientation residual, the mounting
error left after calibration, slip, latency, stream rate, radio dropouts) has no datasheet;
those values are *assumptions* stated as such in :data:`PROFILES` and docs/sensors.md.
Change them for your hardware: ``ErrorModel`` fields can be given per site directly.
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace

from placement.body.sensor_errors import GRAVITY, ErrorModel
from placement.core.errors import InputError

_UG = 1e-6 * GRAVITY  # one micro-g, m/s^2

XSENS_MTI1 = (
    "Xsens MTi-1 datasheet figures as tabulated in Transactions on Aerospace Research "
    "(2023), doi:10.2478/tar-2023-0022, table 'Characteristics of IMU Xsens MTi-1'"
)
LSM6DSV = (
    "STMicroelectronics LSM6DSV typical noise densities, high-performance mode "
    "(https://docs.luxonis.com/hardware/platform/sensors/imu/lsm6dsv.md, from ST's datasheet)"
)
XSENS_MTI1_RANGE = "the standard full ranges of the Xsens MTi 1-series datasheet (MT0512P)"
MEASURED_CLIP = (
    "a shoe-mounted research IMU's heel strikes were measured clipping at ~16 g (docs/sensors.md)"
)
ASSUMED = "assumption (no published measurement used; set it for your device)"
LSM6DSV_SCALES = (
    "LSM6DSV's full scales (+-2/4/8/16 g, +-125 to +-4000 deg/s; "
    "https://docs.luxonis.com/hardware/platform/sensors/imu/lsm6dsv.md, from ST's datasheet)"
)
ASSUMED_SETTING = "; which one the device sets: " + ASSUMED


@dataclass(frozen=True)
class Profile:
    """A named device class: its error model, what it stands for, and a source per value."""

    name: str
    description: str
    model: ErrorModel
    sources: dict[str, str] = field(default_factory=dict)


PROFILES: dict[str, Profile] = {
    p.name: p
    for p in (
        Profile("ideal", "no error: the synthetic signals as they are", ErrorModel()),
        Profile(
            "xsens",
            "a strapped research IMU (Xsens MTi-1 class) with its own orientation filter, "
            "mounting calibrated by a T-pose",
            ErrorModel(
                acc_noise_density=120 * _UG,
                acc_bias_sd=0.03e-3 * GRAVITY,
                orientation_noise_deg=0.5,
                mount_offset_deg=2.0,
                acc_range_g=16.0,
                gyro_range_dps=2000.0,
            ),
            {
                "acc_noise_density": f"120 ug/sqrt(Hz): {XSENS_MTI1}",
                "acc_bias_sd": "0.03 mg zero-offset instability as the per-session bias (a "
                "lower bound): " + XSENS_MTI1,
                "orientation_noise_deg": "0.5 deg per axis: " + ASSUMED,
                "mount_offset_deg": "2 deg left after T-pose calibration: " + ASSUMED,
                "acc_range_g": f"+-16 g: {XSENS_MTI1_RANGE}; {MEASURED_CLIP}",
                "gyro_range_dps": f"+-2000 deg/s: {XSENS_MTI1_RANGE}",
            },
        ),
        Profile(
            "watch",
            "a smartwatch on the wrist (LSM6DSV-class MEMS, the OS's fused orientation, "
            "streamed over Bluetooth)",
            ErrorModel(
                acc_noise_density=60 * _UG,
                acc_bias_sd=0.02 * GRAVITY,
                orientation_noise_deg=2.0,
                mount_offset_deg=5.0,
                slip_deg=3.0,
                slip_tau_s=3.0,
                latency_s=0.02,
                rate_hz=50.0,
                acc_range_g=16.0,
                gyro_range_dps=2000.0,
                dropout_per_s=0.02,
                dropout_s=0.3,
            ),
            {
                "acc_noise_density": "60 ug/sqrt(Hz): " + LSM6DSV,
                "acc_bias_sd": "20 mg residual offset per session: " + ASSUMED,
                "orientation_noise_deg": "2 deg fusion residual: " + ASSUMED,
                "mount_offset_deg": "5 deg: " + ASSUMED,
                "slip_deg": "3 deg, band turning around the wrist: " + ASSUMED,
                "latency_s": "20 ms: " + ASSUMED,
                "rate_hz": "50 Hz stream: " + ASSUMED,
                "acc_range_g": "+-16 g, the largest of the " + LSM6DSV_SCALES + ASSUMED_SETTING,
                "gyro_range_dps": "+-2000 deg/s, one of the " + LSM6DSV_SCALES + ASSUMED_SETTING,
                "dropout_per_s": "one 0.3 s gap per 50 s: " + ASSUMED,
            },
        ),
        Profile(
            "phone_pocket",
            "a phone in a trouser pocket (phone-class MEMS, fused orientation, loose mounting)",
            ErrorModel(
                acc_noise_density=60 * _UG,
                acc_bias_sd=0.02 * GRAVITY,
                orientation_noise_deg=3.0,
                mount_offset_deg=15.0,
                slip_deg=8.0,
                slip_tau_s=2.0,
                latency_s=0.04,
                rate_hz=60.0,
                acc_range_g=8.0,
                gyro_range_dps=2000.0,
                dropout_per_s=0.01,
                dropout_s=0.3,
            ),
            {
                "acc_noise_density": "60 ug/sqrt(Hz): " + LSM6DSV,
                "acc_bias_sd": "20 mg residual offset per session: " + ASSUMED,
                "orientation_noise_deg": "3 deg fusion residual: " + ASSUMED,
                "mount_offset_deg": "15 deg, the phone's attitude in the pocket: " + ASSUMED,
                "slip_deg": "8 deg, the phone shifting in the pocket: " + ASSUMED,
                "latency_s": "40 ms: " + ASSUMED,
                "rate_hz": "60 Hz stream: " + ASSUMED,
                "acc_range_g": "+-8 g, one of the " + LSM6DSV_SCALES + ASSUMED_SETTING,
                "gyro_range_dps": "+-2000 deg/s, one of the " + LSM6DSV_SCALES + ASSUMED_SETTING,
                "dropout_per_s": "one 0.3 s gap per 100 s: " + ASSUMED,
            },
        ),
        Profile(
            "earbud",
            "an earbud (low-power accelerometer-class MEMS, coarse stream, frequent gaps)",
            ErrorModel(
                acc_noise_density=2 * 60 * _UG,
                acc_bias_sd=0.03 * GRAVITY,
                orientation_noise_deg=3.0,
                mount_offset_deg=10.0,
                slip_deg=2.0,
                slip_tau_s=5.0,
                latency_s=0.06,
                rate_hz=25.0,
                acc_range_g=8.0,
                gyro_range_dps=2000.0,
                dropout_per_s=0.05,
                dropout_s=0.5,
            ),
            {
                "acc_noise_density": "twice the LSM6DSV figure (low-power mode): " + ASSUMED,
                "acc_bias_sd": "30 mg: " + ASSUMED,
                "orientation_noise_deg": "3 deg: " + ASSUMED,
                "mount_offset_deg": "10 deg, fit in the ear: " + ASSUMED,
                "slip_deg": "2 deg, the bud settling in the ear: " + ASSUMED,
                "latency_s": "60 ms: " + ASSUMED,
                "rate_hz": "25 Hz stream: " + ASSUMED,
                "acc_range_g": "+-8 g, one of the " + LSM6DSV_SCALES + ASSUMED_SETTING,
                "gyro_range_dps": "+-2000 deg/s, one of the " + LSM6DSV_SCALES + ASSUMED_SETTING,
                "dropout_per_s": "one 0.5 s gap per 20 s: " + ASSUMED,
            },
        ),
    )
}

#: what a sensor spec may name per site: a profile, a model, or a profile's fields changed
SiteSensor = str | ErrorModel | Mapping[str, float]
SensorSpec = str | ErrorModel | Mapping[str, SiteSensor] | None


def profile(name: str) -> Profile:
    """The profile called ``name``; an unknown one is refused with the known names."""
    if name not in PROFILES:
        close = difflib.get_close_matches(name, PROFILES, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise InputError(f"unknown sensor profile {name!r}{hint}; profiles: {', '.join(PROFILES)}")
    return PROFILES[name]


def _one(value: SiteSensor, where: str) -> ErrorModel:
    if isinstance(value, ErrorModel):
        return value
    if isinstance(value, str):
        return profile(value).model
    if isinstance(value, Mapping):
        base = profile(str(value.get("profile", "ideal"))).model
        params = {k: v for k, v in value.items() if k != "profile"}
        known = set(ErrorModel.__dataclass_fields__)
        unknown = sorted(set(params) - known)
        if unknown:
            raise InputError(
                f"{where}: unknown ErrorModel fields {unknown}; known: {sorted(known)}"
            )
        return replace(base, **params)
    raise InputError(f"{where}: a sensor is a profile name, an ErrorModel or a dict; got {value!r}")


def parse_sensor_spec(text: str) -> dict[str, str]:
    """The command line's form ``"xsens,left_wrist=watch,right_hip=phone_pocket"``: a bare
    name is the default for every site, ``site=profile`` sets one site."""
    out: dict[str, str] = {}
    for item in filter(None, (part.strip() for part in text.split(","))):
        site, sep, name = item.partition("=")
        if sep:
            out[site.strip()] = name.strip()
        elif "*" in out:
            raise InputError(f"sensor spec {text!r} names two defaults ({out['*']}, {item})")
        else:
            out["*"] = item
    return out


def sensor_models(spec: SensorSpec, sites: Sequence[str]) -> list[ErrorModel]:
    """One :class:`ErrorModel` per site.

    Parameters
    ----------
    spec : str, ErrorModel, mapping or None
        ``None``: ideal sensors.  A profile name or model: every site.  A mapping site ->
        profile / model / ``{"profile": ..., field: value}``, with ``"*"`` for the other
        sites (default ideal); a string with ``=`` is read by :func:`parse_sensor_spec`.
    sites : sequence of str
        The pool's site names, in order.
    """
    if spec is None:
        return [ErrorModel()] * len(sites)
    if isinstance(spec, str):
        spec = parse_sensor_spec(spec) if "=" in spec or "," in spec else {"*": spec}
    if isinstance(spec, ErrorModel):
        return [spec] * len(sites)
    if not isinstance(spec, Mapping):
        raise InputError(f"a sensor spec is a profile name, an ErrorModel or a dict; got {spec!r}")
    unknown = sorted(set(spec) - set(sites) - {"*"})
    if unknown:
        raise InputError(f"sensor spec names sites not in the pool: {unknown}; pool: {list(sites)}")
    default = _one(spec.get("*", "ideal"), "sensor spec '*'")
    return [_one(spec[s], f"sensor spec {s!r}") if s in spec else default for s in sites]


def check_sensor_spec(spec: SensorSpec) -> None:
    """Refuse a spec with an unknown profile or field, before any site is known."""
    if isinstance(spec, str) and ("=" in spec or "," in spec):
        spec = parse_sensor_spec(spec)
    sites = [k for k in spec if k != "*"] if isinstance(spec, Mapping) else []
    sensor_models(spec, sites)


def describe_spec(spec: SensorSpec, sites: Sequence[str]) -> dict[str, dict[str, float]]:
    """The resolved parameters per site, for the record (configs, reports)."""
    return {s: m.to_dict() for s, m in zip(sites, sensor_models(spec, sites))}
