"""Xsens MVN captures in MVNX files (the XML export of MVN Analyze) as a dataset.

``data.source = "mvnx:PATH"`` (a file, a folder searched recursively, or a glob), parsed with
the standard library.  A file holds, per frame, the 23 segments' orientations (quaternion
``q0 q1 q2 q3``, scalar first, segment to the global frame, z up) and positions (m), and, for
the up to 17 sensors of the suit, their orientation (``sensorOrientation``) and free
acceleration in the global frame (``sensorFreeAcceleration``, m/s^2, gravity removed).
Frames of type ``identity``, ``tpose`` and ``tpose-isb`` describe the calibration poses;
the ``tpose`` frame is the rest the motion is retargeted from.

``readings``:

- ``"synthesised"`` (the default): the segments' motion is retargeted onto the built-in
  skeleton (:mod:`placement.data.retarget`) and IMUs are synthesised at any pool;
- ``"sensors"``: the suit's own readings at its sensor sites, a real-IMU dataset with the
  file's poses as ground truth.  A site is named by the SMPL joint of the sensor's segment
  (the ``RightForeArm`` sensor is ``right_elbow``); readings are turned into the body's frame
  as the poses are.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from placement.body.filtering import Lowpass, check_lowpass
from placement.body.imu import IMU
from placement.core.errors import InputError
from placement.core.sites import JOINT_NAMES, SMPL_SITES, SitePool
from placement.data.datasets import PoseDataset, Recording
from placement.data.retarget import (
    Skeletal,
    check_matches,
    motion_of,
    source_files,
    subjects_of,
    synthesised,
    world_frame,
)

#: MVN's 23 segments (the order of its files) and their parent segment
SEGMENTS = ("Pelvis", "L5", "L3", "T12", "T8", "Neck", "Head", "RightShoulder", "RightUpperArm",
            "RightForeArm", "RightHand", "LeftShoulder", "LeftUpperArm", "LeftForeArm",
            "LeftHand", "RightUpperLeg", "RightLowerLeg", "RightFoot", "RightToe",
            "LeftUpperLeg", "LeftLowerLeg", "LeftFoot", "LeftToe")  # fmt: skip
PARENT = {"L5": "Pelvis", "L3": "L5", "T12": "L3", "T8": "T12", "Neck": "T8", "Head": "Neck",
          "RightShoulder": "T8", "RightUpperArm": "RightShoulder",
          "RightForeArm": "RightUpperArm", "RightHand": "RightForeArm", "LeftShoulder": "T8",
          "LeftUpperArm": "LeftShoulder", "LeftForeArm": "LeftUpperArm",
          "LeftHand": "LeftForeArm", "RightUpperLeg": "Pelvis",
          "RightLowerLeg": "RightUpperLeg", "RightFoot": "RightLowerLeg",
          "RightToe": "RightFoot", "LeftUpperLeg": "Pelvis", "LeftLowerLeg": "LeftUpperLeg",
          "LeftFoot": "LeftLowerLeg", "LeftToe": "LeftFoot"}  # fmt: skip
#: segment -> the SMPL joint that rotates it (T12 has none: its rotation goes to T8's)
SMPL_OF = {"Pelvis": "pelvis", "L5": "spine1", "L3": "spine2", "T8": "spine3", "Neck": "neck",
           "Head": "head", "RightShoulder": "right_collar", "RightUpperArm": "right_shoulder",
           "RightForeArm": "right_elbow", "RightHand": "right_wrist",
           "LeftShoulder": "left_collar", "LeftUpperArm": "left_shoulder",
           "LeftForeArm": "left_elbow", "LeftHand": "left_wrist", "RightUpperLeg": "right_hip",
           "RightLowerLeg": "right_knee", "RightFoot": "right_ankle", "RightToe": "right_foot",
           "LeftUpperLeg": "left_hip", "LeftLowerLeg": "left_knee", "LeftFoot": "left_ankle",
           "LeftToe": "left_foot"}  # fmt: skip
READINGS = ("synthesised", "sensors")


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def _children(elem: ET.Element, name: str) -> list[ET.Element]:
    return [c for c in elem if _local(c.tag) == name]


def _numbers(frame: ET.Element, name: str, width: int, count: int, where: str) -> np.ndarray:
    found = _children(frame, name)
    if not found or not (found[0].text or "").split():
        raise InputError(f"{where}: a frame has no <{name}>; export it from MVN with that field")
    try:
        values = np.array(found[0].text.split(), dtype=np.float64)
    except ValueError:
        raise InputError(f"{where}: <{name}> holds something that is not a number") from None
    if values.size != width * count or not np.isfinite(values).all():
        raise InputError(f"{where}: <{name}> must hold {width} finite numbers for each of "
                         f"{count}; it holds {values.size}")  # fmt: skip
    return values.reshape(count, width)


def read_mvnx(path: Path, with_sensors: bool = False) -> dict:
    """A file's segments, frame rate, rest (``tpose``) frame and motion frames as arrays:
    ``labels``, ``fps``, ``rest_q`` (23, 4) and ``rest_p`` (23, 3), ``q`` (T, 23, 4), ``p``
    (T, 23, 3), and with ``with_sensors`` the ``sensors`` labels, ``sensor_q`` (T, S, 4) and
    ``sensor_acc`` (T, S, 3)."""
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise InputError(f"{path} is not an MVNX file (XML: {exc})") from None
    subject = next((e for e in root.iter() if _local(e.tag) == "subject"), None)
    if subject is None:
        raise InputError(f"{path} is not an MVNX file: it has no <subject>")
    labels = [s.get("label") for e in subject.iter() if _local(e.tag) == "segments"
              for s in e if _local(s.tag) == "segment"]  # fmt: skip
    unknown = [s for s in labels if s not in SEGMENTS]
    if not labels or unknown:
        raise InputError(f"{path}: segments {unknown or 'missing'}; an MVNX file of MVN's "
                         f"23-segment model names {', '.join(SEGMENTS)}")  # fmt: skip
    sensors = [s.get("label") for e in subject.iter() if _local(e.tag) == "sensors"
               for s in e if _local(s.tag) == "sensor"]  # fmt: skip
    try:
        fps = float(subject.get("frameRate", "nan"))
    except ValueError:
        fps = float("nan")
    if not np.isfinite(fps) or fps <= 0:
        raise InputError(f"{path}: <subject frameRate> is {subject.get('frameRate')!r}, not a "
                         f"rate in Hz")  # fmt: skip
    frames = [f for e in subject.iter() if _local(e.tag) == "frames"
              for f in e if _local(f.tag) == "frame"]  # fmt: skip
    n = len(labels)
    tpose = [f for f in frames if f.get("type") == "tpose"]
    motion = [f for f in frames if f.get("type", "normal") == "normal"]
    if not tpose:
        raise InputError(f"{path}: no frame of type 'tpose' (the rest the motion is read "
                         f"from); export the file with its calibration frames")  # fmt: skip
    if len(motion) < 2:
        raise InputError(f"{path} holds {len(motion)} motion frame(s); it needs two or more")
    where = str(path)
    out = {
        "labels": labels, "fps": fps,
        "rest_q": _numbers(tpose[0], "orientation", 4, n, where),
        "rest_p": _numbers(tpose[0], "position", 3, n, where),
        "q": np.stack([_numbers(f, "orientation", 4, n, where) for f in motion]),
        "p": np.stack([_numbers(f, "position", 3, n, where) for f in motion]),
    }  # fmt: skip
    if with_sensors:
        if not sensors:
            raise InputError(f"{path} has no sensors: its real readings cannot be used "
                             f"(readings = 'synthesised' makes them from its motion)")  # fmt: skip
        s = len(sensors)
        out["sensors"] = sensors
        out["sensor_q"] = np.stack([_numbers(f, "sensorOrientation", 4, s, where) for f in motion])
        out["sensor_acc"] = np.stack(
            [_numbers(f, "sensorFreeAcceleration", 3, s, where) for f in motion]
        )
    return out


def _rotations(q: np.ndarray) -> np.ndarray:
    """Rotation matrices of scalar-first quaternions (..., 4)."""
    flat = q.reshape(-1, 4)[:, [1, 2, 3, 0]]
    return Rotation.from_quat(flat).as_matrix().reshape(*q.shape[:-1], 3, 3)


def skeletal(data: dict) -> Skeletal:
    """The segments' motion relative to the T-pose frame, as retargeting takes it."""
    labels = data["labels"]
    parents = [labels.index(PARENT[s]) if s in PARENT else -1 for s in labels]
    rest = _rotations(data["rest_q"])
    glob = _rotations(data["q"]) @ np.swapaxes(rest, -1, -2)[None]
    return Skeletal(list(labels), parents, data["rest_p"], glob, data["p"][:, 0], data["fps"])


def _match(labels: list[str]) -> dict[int, int]:
    return {JOINT_NAMES.index(SMPL_OF[s]): i for i, s in enumerate(labels) if s in SMPL_OF}


def mvnx_dataset(
    path: str | Path,
    *,
    readings: str = "synthesised",
    subjects: Mapping[str, str] | None = None,
    pool: SitePool | str = SMPL_SITES,
    smoothing: int = 1,
    lowpass_hz: Lowpass = "auto",
) -> PoseDataset:
    """MVNX captures as a dataset (see the module's text).

    Parameters
    ----------
    path : path
        An ``.mvnx`` file, a folder (searched recursively) or a glob.
    readings : {"synthesised", "sensors"}
        IMUs synthesised on the built-in skeleton at ``pool``, or the suit's own readings.
    subjects, pool, smoothing, lowpass_hz
        As :func:`placement.data.bvh.bvh_dataset`'s; ``pool`` and ``lowpass_hz`` act on
        synthesised readings only (the suit's own readings keep the file's poses).
    """
    check_lowpass(lowpass_hz)
    if readings not in READINGS:
        raise InputError(f"readings must be one of {', '.join(READINGS)}; got {readings!r}")
    files = source_files(path, ".mvnx", "MVNX")
    motions, bodies, recs, held = [], {}, [], {}
    site_pool = None
    for f, subject in zip(files, subjects_of(path, files, subjects)):
        data = read_mvnx(f, with_sensors=readings == "sensors")
        src = skeletal(data)
        match = _match(data["labels"])
        check_matches(match, src.names, f, held)
        motion, body = motion_of(src, match, "m", subject, f.stem, "mvnx",
                                   lowpass_hz if readings == "synthesised" else None)  # fmt: skip
        if readings == "synthesised":
            motions.append(motion)
            bodies.setdefault(subject, body)
            continue
        imu, site_pool = _sensor_imu(data, src, match, f, site_pool)
        t = min(len(imu.orientation), len(motion.rotations))
        recs.append(Recording(IMU(imu.orientation[:t], imu.acceleration[:t], imu.sites, 60.0),
                              motion.rotations[:t], subject, f.stem, "mvnx"))  # fmt: skip
    if readings == "synthesised":
        return synthesised(motions, bodies, pool, smoothing, "mvnx", held)
    dataset = PoseDataset(recs, site_pool, "mvnx")
    dataset.notes = [f"held (no matching segment): {j} in {', '.join(w)}" for j, w in held.items()]
    return dataset


def _sensor_imu(data: dict, src: Skeletal, match, path: Path, pool: SitePool | None):
    """The suit's readings in the body's frame at 60 Hz, and the sensors' site pool (the
    same in every file, else refused)."""
    sites = [SMPL_OF.get(s) for s in data["sensors"]]
    if None in sites or len(set(sites)) != len(sites):
        raise InputError(f"{path}: sensors {data['sensors']} are not one per segment of MVN's "
                         f"model")  # fmt: skip
    here = SMPL_SITES.subset(sites)
    if pool is not None and here.names != pool.names:
        raise InputError(f"{path}: its sensors {list(here.names)} are not those of the other "
                         f"files ({list(pool.names)}); give files of one suit layout")  # fmt: skip
    world = world_frame(src, match)
    order = [sites.index(n) for n in here.names]
    ori = world[None, None] @ _rotations(data["sensor_q"])[:, order]
    acc = data["sensor_acc"][:, order] @ world.T
    # the readings at 60 Hz, as the poses are (slerp and linear between samples)
    t = np.arange(len(ori)) / data["fps"]
    grid = np.arange(0.0, t[-1] + 1e-9, 1.0 / 60.0)
    if len(grid) != len(t) or not np.allclose(grid, t):
        from scipy.spatial.transform import Slerp

        ori = np.stack([Slerp(t, Rotation.from_matrix(ori[:, s]))(grid).as_matrix()
                        for s in range(ori.shape[1])], 1)  # fmt: skip
        acc = np.stack([np.stack([np.interp(grid, t, acc[:, s, k]) for k in range(3)], -1)
                        for s in range(acc.shape[1])], 1)  # fmt: skip
    return IMU(ori.astype(np.float32), acc.astype(np.float32), here.names, 60.0), here
