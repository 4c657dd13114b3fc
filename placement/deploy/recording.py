"""Real sensors' recordings: one documented format, its conventions named, its mistakes found.

A recording is a CSV with one row per sensor sample::

    time,sensor,q0,q1,q2,q3,ax,ay,az
    0.000,left_wrist,0.998,0.010,-0.052,0.021,0.12,-0.03,9.79
    ...

``time`` in seconds, ``sensor`` the bundle's site name, ``q0..q3`` the orientation quaternion
(sensor to the recording's global frame) in the order ``quat_order`` names, ``ax..az`` the
acceleration.  An ``.npz`` holds the same as arrays on one clock: ``time`` (T,), ``sensors``
(S,), ``quat`` (T, S, 4), ``acc`` (T, S, 3).  What the numbers mean is said, never guessed
(:class:`Conventions`); what the data shows is checked against it before anything is
predicted (:func:`check_conventions`), and each likely mistake is refused naming the flag
that fixes it.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from placement.body.sensor_errors import GRAVITY
from placement.core.errors import InputError

#: largest gap in a sensor's samples that is interpolated (longer: refused), s
MAX_GAP_S = 0.25
#: the span the conventions check takes as a sensor's rest, seconds (whatever its rate)
REST_S = 0.5
#: sensors whose first samples lie further apart than this (s) may be on clocks of other
#: time bases: refused unless their offsets are declared (``--clock-offset``)
CLOCK_SKEW_S = 1.0


#: the signed axes ``--up`` takes (``-z``: the z axis points down, as in NED frames)
AXES = ("z", "y", "x", "-z", "-y", "-x")


#: each convention's choices (the first is the default) and its command-line help
CONVENTION_CHOICES: dict[str, tuple[tuple[str, ...], str]] = {
    "quat_order": (("wxyz", "xyzw"), "quaternion component order (default wxyz: scalar first)"),
    "acc_units": (("m/s2", "g"), "acceleration units (default m/s2)"),
    "acc_frame": (("sensor", "global"),
                  "acceleration in the sensor's frame (default) or the global one"),
    "gravity": (("included", "removed"),
                "gravity in the acceleration, as an accelerometer reads it (default)"),
    "up": (AXES, "the recording's up axis: x, y or z, or -x, -y, -z where that axis points "
           "down (a z-down/NED frame: --up=-z; default z)"),
}  # fmt: skip


def add_convention_options(parser) -> None:
    """``--quat-order``, ``--acc-units``, ``--acc-frame``, ``--gravity``, ``--up`` and
    ``--clock-offset`` on an argparse parser; :meth:`Conventions.from_args` reads them back."""
    for name, (allowed, help_) in CONVENTION_CHOICES.items():
        parser.add_argument(f"--{name.replace('_', '-')}", choices=list(allowed),
                            default=allowed[0], help=help_)  # fmt: skip
    parser.add_argument(
        "--clock-offset",
        action="append",
        metavar="SENSOR=SECONDS",
        help="seconds added to SENSOR's timestamps, for a sensor whose clock counts from "
        "another moment (repeat per sensor; SENSOR=0: it shares the time base and started "
        "later)",
    )


def _clock_offset(text: str) -> tuple[str, float]:
    sensor, _, seconds = text.partition("=")
    try:
        return sensor, float(seconds)
    except ValueError:
        raise InputError(f"--clock-offset {text!r}: write SENSOR=SECONDS, e.g. "
                         f"left_wrist=-12.5") from None  # fmt: skip


@dataclass(frozen=True)
class Conventions:
    """What a recording's numbers mean.

    Parameters
    ----------
    quat_order : {"wxyz", "xyzw"}
        Quaternion component order (scalar first or last).
    acc_units : {"m/s2", "g"}
    acc_frame : {"sensor", "global"}
        Acceleration in the sensor's own frame (an accelerometer's reading) or already
        rotated to the recording's global frame.
    gravity : {"included", "removed"}
        Specific force as an accelerometer measures it (gravity included) or free
        acceleration.
    up : {"z", "y", "x", "-z", "-y", "-x"}
        The recording's up axis (most IMU vendors: z; a z-down NED frame: ``"-z"``).
    clock_offsets : tuple of (str, float)
        Seconds added to a sensor's timestamps to put them on the recording's time base,
        for sensors whose clocks count from another moment; ``0`` declares that a sensor
        shares the time base and only started later.
    """

    quat_order: str = "wxyz"
    acc_units: str = "m/s2"
    acc_frame: str = "sensor"
    gravity: str = "included"
    up: str = "z"
    clock_offsets: tuple[tuple[str, float], ...] = ()

    def __post_init__(self) -> None:
        for name, (allowed, _) in CONVENTION_CHOICES.items():
            if getattr(self, name) not in allowed:
                raise InputError(f"--{name.replace('_', '-')} must be one of {', '.join(allowed)}")
        for sensor, offset in self.clock_offsets:
            if not np.isfinite(offset):
                raise InputError(f"--clock-offset {sensor}: {offset} is not a number of seconds")

    @classmethod
    def from_args(cls, args: Any) -> Conventions:
        """From the options :func:`add_convention_options` added."""
        offsets = tuple(_clock_offset(text) for text in getattr(args, "clock_offset", None) or ())
        return cls(**{name: getattr(args, name) for name in CONVENTION_CHOICES},
                   clock_offsets=offsets)  # fmt: skip

    @property
    def up_vector(self) -> np.ndarray:
        return axis_vector(self.up)


def axis_vector(axis: str) -> np.ndarray:
    """The unit vector of a signed axis name (``"z"``, ``"-y"``)."""
    out = np.zeros(3)
    out["xyz".index(axis[-1])] = -1.0 if axis.startswith("-") else 1.0
    return out


def nearest_axis(direction: np.ndarray) -> tuple[str, float]:
    """The signed axis nearest ``direction`` (3,), and the angle to it, degrees."""
    unit = direction / np.linalg.norm(direction)
    angles = {a: float(np.degrees(np.arccos(np.clip(unit @ axis_vector(a), -1, 1)))) for a in AXES}
    best = min(angles, key=angles.get)
    return best, angles[best]


@dataclass
class Recording:
    """Resampled readings on one clock, in the recording's global frame.

    Parameters
    ----------
    sensors : tuple of str
    fps : float
    orientation : ndarray, shape (T, S, 3, 3)
        Sensor to the recording's global frame.
    acceleration : ndarray, shape (T, S, 3)
        Free acceleration in the recording's global frame, m/s^2.
    notes : list of str
        What was done to the data (resampling, filled gaps).
    """

    sensors: tuple[str, ...]
    fps: float
    orientation: np.ndarray
    acceleration: np.ndarray
    notes: list[str]


def read_samples(path: str | Path) -> dict[str, dict[str, np.ndarray]]:
    """Per sensor, its ``time`` (N,), ``quat`` (N, 4) and ``acc`` (N, 3), as stored."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"no recording at {str(path)!r}")
    if path.suffix == ".npz":
        with np.load(path, allow_pickle=False) as f:
            missing = {"time", "sensors", "quat", "acc"} - set(f.files)
            if missing:
                raise InputError(f"{path}: an .npz recording needs arrays {sorted(missing)}")
            t, names, q, a = f["time"], f["sensors"], f["quat"], f["acc"]
        return {str(n): {"time": t, "quat": q[:, i], "acc": a[:, i]} for i, n in enumerate(names)}
    rows: dict[str, list[list[float]]] = {}
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        need = ["time", "sensor", "q0", "q1", "q2", "q3", "ax", "ay", "az"]
        if reader.fieldnames is None or not set(need) <= set(reader.fieldnames):
            raise InputError(f"{path}: a CSV recording needs the columns {','.join(need)}")
        for line, row in enumerate(reader, start=2):
            try:
                values = [float(row[k]) for k in need if k != "sensor"]
            except (TypeError, ValueError):
                raise InputError(f"{path}, line {line}: not a number in {row}") from None
            rows.setdefault(row["sensor"], []).append(values)
    out = {}
    for name, values in rows.items():
        v = np.asarray(values, dtype=np.float64)
        out[name] = {"time": v[:, 0], "quat": v[:, 1:5], "acc": v[:, 5:8]}
    return out


def quat_rotations(quat: np.ndarray, order: str) -> Rotation:
    q = quat if order == "xyzw" else quat[..., [1, 2, 3, 0]]  # scipy: scalar last
    return Rotation.from_quat(q)


def check_samples(samples: dict, sites: tuple[str, ...], conv: Conventions, path: Any) -> None:
    """Refuse what cannot be a recording of ``sites`` read with ``conv``, naming the fix."""
    have = set(samples)
    missing, extra = sorted(set(sites) - have), sorted(have - set(sites))
    if missing or extra:
        raise InputError(
            f"{path}: the sensors do not match the bundle's sites: missing {missing}, "
            f"unexpected {extra}; name each sensor by its site ({', '.join(sites)})"
        )
    for name in sites:
        s = samples[name]
        t, q = s["time"], s["quat"]
        if len(t) < 2:
            raise InputError(
                f"{path}: sensor {name} has {len(t)} sample(s); a recording needs at least "
                f"two (a calibration pose, a few seconds): record it again"
            )
        if not np.all(np.isfinite(t)):
            i = int(np.argmax(~np.isfinite(t)))
            raise InputError(f"{path}: sensor {name}'s timestamp at sample {i} is {t[i]}; "
                             f"fix or drop that sample")  # fmt: skip
        for what, values in (("quaternion", q), ("acceleration", s["acc"])):
            bad = ~np.isfinite(values).all(axis=-1)
            if bad.any():
                i = int(np.argmax(bad))
                raise InputError(
                    f"{path}: sensor {name}'s {what} at sample {i} (t = {t[i]:.3f} s) is "
                    f"NaN or infinite; fix or drop that sample"
                )
        if np.any(np.diff(t) <= 0):
            back = int(np.argmax(np.diff(t) <= 0)) if len(t) > 1 else 0
            raise InputError(
                f"{path}: sensor {name}'s clock does not increase (at sample {back}, t = "
                f"{t[back]:.3f} s): a clock jump; fix its timestamps"
            )
        gaps = np.diff(t)
        if gaps.max() > MAX_GAP_S:
            i = int(np.argmax(gaps))
            raise InputError(
                f"{path}: sensor {name} has a {gaps[i]:.2f} s gap after t = {t[i]:.3f} s "
                f"(more than {MAX_GAP_S} s cannot be filled); record it again or cut it there"
            )
        norms = np.linalg.norm(q, axis=-1)
        if np.abs(norms - 1).max() > 0.01:
            raise InputError(
                f"{path}: sensor {name}'s quaternions are not unit length (|q| from "
                f"{norms.min():.3f} to {norms.max():.3f}); check the q0..q3 columns"
            )


def check_clocks(samples: dict, conv: Conventions, path: Any) -> None:
    """Put each sensor's timestamps on the recording's time base (``conv.clock_offsets``,
    in place), and refuse sensors whose first samples lie more than :data:`CLOCK_SKEW_S`
    from the others' with no offset declared: their clocks may count from another moment."""
    declared = dict(conv.clock_offsets)
    unknown = sorted(set(declared) - set(samples))
    if unknown:
        raise InputError(f"--clock-offset names {unknown}, not sensors of {path} "
                         f"({', '.join(samples)})")  # fmt: skip
    for name, offset in declared.items():
        samples[name]["time"] = samples[name]["time"] + offset
    starts = {name: float(s["time"][0]) for name, s in samples.items()}
    middle = float(np.median(list(starts.values())))
    odd = [n for n, t in starts.items() if abs(t - middle) > CLOCK_SKEW_S and n not in declared]
    if odd:
        name = max(odd, key=lambda n: abs(starts[n] - middle))
        raise InputError(
            f"{path}: sensor {name}'s first sample is at {starts[name]:.3f} s, the others' "
            f"near {middle:.3f} s: its clock may count from another moment. Declare the "
            f"offset added to its timestamps (--clock-offset {name}={middle - starts[name]:.3f}"
            f"), or --clock-offset {name}=0 if it shares the time base and started later"
        )


def check_conventions(samples: dict, sites, conv: Conventions, path: Any) -> None:
    """The common mistakes, from the data: units in g, gravity or frame misdeclared, the
    quaternion order swapped.  Uses the stillest second of every sensor."""
    for name in sites:
        s = samples[name]
        acc = s["acc"] * (GRAVITY if conv.acc_units == "g" else 1.0)
        mag = np.linalg.norm(acc, axis=-1)
        calm = _stillest(mag, s["time"])
        rest = float(np.median(mag[calm]))
        if np.std(mag[calm]) > 0.05 * max(rest, 1e-9):
            continue  # no second of rest in this sensor's recording: nothing to judge by
        if conv.acc_units == "m/s2" and conv.gravity == "included" and 0.8 < rest < 1.2:
            raise InputError(
                f"{path}: sensor {name} reads |a| = {rest:.2f} at rest, gravity in g, not "
                f"m/s^2: pass --acc-units g"
            )
        if conv.gravity == "removed" and abs(rest - GRAVITY) < 1.5:
            raise InputError(
                f"{path}: sensor {name} reads |a| = {rest:.2f} m/s^2 at rest, gravity's size: "
                f"gravity is included (pass --gravity included), or the acceleration is in "
                f"the sensor frame (--acc-frame sensor)"
            )
        if conv.gravity == "included":
            _check_up(name, s["quat"][calm], acc[calm], conv, path)


def _check_up(name, quat, acc, conv: Conventions, path) -> None:
    """At rest the measured force, rotated to the global frame, points up: which quaternion
    order and which frame make it do so."""
    if conv.acc_frame == "global":
        off = _angle_from_up(acc, conv.up_vector)
        if off > 20.0:
            axis, near = nearest_axis(acc.mean(0))
            fix = (f"the up axis is {axis} (pass --up={axis})" if near < 10.0 else
                   "the acceleration is in the sensor frame (pass --acc-frame sensor)")  # fmt: skip
            raise InputError(
                f"{path}: sensor {name}'s resting force points {off:.0f} deg away from the "
                f"{conv.up} axis: {fix}"
            )
        return
    other = "xyzw" if conv.quat_order == "wxyz" else "wxyz"
    off = {
        o: _angle_from_up(quat_rotations(quat, o).apply(acc), conv.up_vector)
        for o in (conv.quat_order, other)
    }
    if off[conv.quat_order] <= 20.0:
        return
    axis, near = nearest_axis(quat_rotations(quat, conv.quat_order).apply(acc).mean(0))
    if off[other] < 10.0:
        fix = f"pass --quat-order {other} (it points {off[other]:.1f} deg away with it)"
    elif near < 10.0:
        fix = f"the up axis is {axis} (pass --up={axis}; it points {near:.1f} deg from it)"
    else:
        fix = "check --up, --acc-frame and the quaternion columns"
    raise InputError(
        f"{path}: sensor {name}'s resting gravity points {off[conv.quat_order]:.0f} deg away "
        f"from the {conv.up} axis with {conv.quat_order} quaternions: {fix}"
    )


def _stillest(mag: np.ndarray, time: np.ndarray, seconds: float = REST_S) -> np.ndarray:
    """Indices of the calmest ``seconds`` of samples (least acceleration change): as many
    samples as that span holds at the sensor's rate, so 0.5 s at 60 Hz and at 10 kHz alike."""
    rate = 1.0 / float(np.median(np.diff(time)))
    n = min(max(2, int(round(seconds * rate))), len(mag))
    change = np.convolve(np.abs(np.diff(mag, prepend=mag[0])), np.ones(n), "valid")
    start = int(np.argmin(change))
    return np.arange(start, start + n)


def _angle_from_up(force: np.ndarray, up: np.ndarray) -> float:
    """Angle between the mean of forces (N, 3) and ``up``, degrees."""
    mean = force.mean(0)
    return float(np.degrees(np.arccos(np.clip(mean @ up / np.linalg.norm(mean), -1, 1))))


def read_recording(path, sites: tuple[str, ...], fps: float, conv: Conventions) -> Recording:
    """A recording checked (:func:`check_samples`, :func:`check_conventions`), resampled to
    ``fps`` on the sensors' common time span, with free global acceleration in m/s^2."""
    samples = read_samples(path)
    check_samples(samples, sites, conv, path)
    check_clocks(samples, conv, path)
    check_conventions(samples, sites, conv, path)
    start = max(samples[n]["time"][0] for n in sites)
    stop = min(samples[n]["time"][-1] for n in sites)
    if stop - start < 2.0 / fps:
        raise InputError(f"{path}: the sensors' recordings do not overlap in time")
    grid = start + np.arange(int(np.floor((stop - start) * fps)) + 1) / fps
    ori, acc, notes = [], [], []
    for name in sites:
        s = samples[name]
        rot = Slerp(s["time"], quat_rotations(s["quat"] / np.linalg.norm(s["quat"], axis=-1,
                                                                    keepdims=True),
                                          conv.quat_order))(grid)  # fmt: skip
        a = np.stack([np.interp(grid, s["time"], s["acc"][:, k]) for k in range(3)], -1)
        a = a * (GRAVITY if conv.acc_units == "g" else 1.0)
        if conv.acc_frame == "sensor":
            a = rot.apply(a)
        if conv.gravity == "included":
            a = a - GRAVITY * conv.up_vector
        ori.append(rot.as_matrix())
        acc.append(a)
        rate = 1.0 / float(np.median(np.diff(s["time"])))
        if abs(rate - fps) > 0.5:
            notes.append(f"{name}: recorded at {rate:.1f} Hz, resampled to {fps:g} Hz")
    return Recording(tuple(sites), fps, np.stack(ori, 1), np.stack(acc, 1), notes)


def write_csv(path, sites, time, quat, acc) -> Path:
    """Write arrays (T,), (T, S, 4), (T, S, 3) in the CSV format (e.g. to test with)."""
    path = Path(path)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["time", "sensor", "q0", "q1", "q2", "q3", "ax", "ay", "az"])
        for i, t in enumerate(time):
            for j, name in enumerate(sites):
                w.writerow([f"{t:.6f}", name, *(f"{v:.7g}" for v in quat[i, j]),
                            *(f"{v:.7g}" for v in acc[i, j])])  # fmt: skip
    return path
