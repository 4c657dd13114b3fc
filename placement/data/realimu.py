"""Real IMU recordings: DIP-IMU and TotalCapture in DIP's preprocessing.

Both are pickles, read with the restricted unpickler (:mod:`placement.core.safe_pickle`).

DIP-IMU (``ROOT/s_XX/*.pkl``): ``imu_ori`` (N, 17, 3, 3), ``imu_acc`` (N, 17, 3), ``gt``
(N, 72) SMPL axis-angle, 60 Hz.  The 17 Xsens sensors form :data:`DIP_POOL`, each mapped to
the SMPL joint whose segment it sits on (e.g. the lower-arm sensor reads the elbow joint, as
TransPose's forearm sensor does).  NaNs are handled as the anchors do: filled from
neighbouring frames, 6 frames trimmed at each end, sequences still holding NaNs dropped.
Subjects s_01–s_08 train (s_08 validates), s_09–s_10 test.

TotalCapture (``ROOT/*.pkl`` such as ``s1_acting1.pkl``): ``ori`` (N, 6, 3, 3), ``acc`` (N, 6, 3),
``gt`` (N, 72); sensors legs first (left and right lower leg, left and right lower arm, head,
pelvis).  Real accelerations carry a per-sequence bias (PIP removes it); ``remove_bias``
subtracts each sensor's mean acceleration over the sequence, a first-order stand-in.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from placement.body.imu import IMU
from placement.core.errors import InputError
from placement.core.safe_pickle import safe_load
from placement.core.sites import Site, SitePool
from placement.data.datasets import PoseDataset, Recording

#: The 17 DIP-IMU sensors in file order (as corrected by aitviewer), with their SMPL joint.
DIP_SENSORS: tuple[tuple[str, int], ...] = (
    ("head", 15), ("sternum", 9), ("pelvis", 0), ("left_shoulder_pad", 13),
    ("right_shoulder_pad", 14), ("left_upper_arm", 16), ("right_upper_arm", 17),
    ("left_lower_arm", 18), ("right_lower_arm", 19), ("left_upper_leg", 1),
    ("right_upper_leg", 2), ("left_lower_leg", 4), ("right_lower_leg", 5),
    ("left_hand", 20), ("right_hand", 21), ("left_foot", 7), ("right_foot", 8),
)  # fmt: skip

#: TransPose's six (DIP indices [7, 8, 11, 12, 0, 2]).
DIP6 = ("left_lower_arm", "right_lower_arm", "left_lower_leg", "right_lower_leg", "head", "pelvis")

DIP_POOL = SitePool(
    (Site(n, j) for n, j in DIP_SENSORS),
    presets={"dip6": DIP6, "all17": tuple(n for n, _ in DIP_SENSORS)},
)

#: TotalCapture's sensor order in DIP's preprocessing.
TOTALCAPTURE_ORDER = (
    "left_lower_leg",
    "right_lower_leg",
    "left_lower_arm",
    "right_lower_arm",
    "head",
    "pelvis",
)
TOTALCAPTURE_POOL = DIP_POOL.subset(TOTALCAPTURE_ORDER)

DIP_SPLIT = {
    "train": [f"s_0{i}" for i in range(1, 8)],
    "val": ["s_08"],
    "test": ["s_09", "s_10"],
}
TRIM = 6
MIN_FRAMES = 12


def fill_nans(x: np.ndarray) -> np.ndarray:
    """Fill NaN frames of (T, ...) by linear interpolation between the nearest finite frames
    (constant beyond the ends), channel by channel.  Channels with no finite value stay NaN."""
    flat = x.reshape(len(x), -1).copy()
    t = np.arange(len(x))
    for c in range(flat.shape[1]):
        bad = ~np.isfinite(flat[:, c])
        if bad.any() and (~bad).any():
            flat[bad, c] = np.interp(t[bad], t[~bad], flat[~bad, c])
    return flat.reshape(x.shape)


def _clean(ori: np.ndarray, acc: np.ndarray, gt: np.ndarray):
    """Fill, trim and check one sequence; ``None`` when it is unusable."""
    ori, acc, gt = fill_nans(ori), fill_nans(acc), fill_nans(gt)
    ori, acc, gt = ori[TRIM:-TRIM], acc[TRIM:-TRIM], gt[TRIM:-TRIM]
    if len(gt) <= MIN_FRAMES:
        return None
    if not (np.isfinite(ori).all() and np.isfinite(acc).all() and np.isfinite(gt).all()):
        return None
    # interpolated rotation matrices are not exactly orthonormal: project back
    ori = Rotation.from_matrix(ori.reshape(-1, 3, 3)).as_matrix().reshape(ori.shape)
    pose = Rotation.from_rotvec(gt.reshape(-1, 3)).as_matrix().reshape(len(gt), 24, 3, 3)
    return ori.astype(np.float32), acc.astype(np.float32), pose.astype(np.float32)


def _read(path: Path, keys: tuple[str, str, str], n_sensors: int):
    data = safe_load(path)
    if not isinstance(data, dict) or not all(k in data for k in keys):
        raise InputError(f"{path}: expected a dict with keys {list(keys)}")
    try:
        ori, acc, gt = (np.asarray(data[k], dtype=np.float64) for k in keys)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{path}: {list(keys)} must be numeric arrays ({exc})") from None
    n = len(gt)
    if ori.shape != (n, n_sensors, 3, 3) or acc.shape != (n, n_sensors, 3) or gt.shape != (n, 72):
        raise InputError(
            f"{path}: shapes {ori.shape}, {acc.shape}, {gt.shape}; expected "
            f"(N, {n_sensors}, 3, 3), (N, {n_sensors}, 3), (N, 72)"
        )
    return ori, acc, gt


def _load(files, keys, n_sensors, pool: SitePool, source: str, subject_of, prepare=None):
    """Read, clean and wrap sequences; returns the dataset and the names of dropped files."""
    recs, dropped = [], []
    for f in files:
        cleaned = _clean(*_read(f, keys, n_sensors))
        if cleaned is None:
            dropped.append(f.name)
            continue
        ori, acc, pose = cleaned
        if prepare is not None:
            ori, acc = prepare(ori, acc)
        recs.append(Recording(IMU(ori, acc, pool.names, 60.0), pose, subject_of(f), f.stem, source))
    if not recs:
        raise InputError(f"every {source} sequence was unusable: {dropped}")
    ds = PoseDataset(recs, pool, source)
    ds.dropped = dropped
    return ds


def dip_imu_dataset(root: str | Path) -> PoseDataset:
    """DIP-IMU from ``ROOT/s_XX/*.pkl`` over the 17 real sensor sites (:data:`DIP_POOL`)."""
    root = Path(root)
    files = sorted(root.glob("s_*/*.pkl"))
    if not files:
        raise FileNotFoundError(f"no DIP-IMU files under {root}/s_XX/*.pkl")
    ds = _load(files, ("imu_ori", "imu_acc", "gt"), 17, DIP_POOL, "dip", lambda f: f.parent.name)
    ds.preferred_split = DIP_SPLIT
    return ds


def totalcapture_dataset(root: str | Path, *, remove_bias: bool = True) -> PoseDataset:
    """TotalCapture (DIP's preprocessing) over its six sensor sites."""
    root = Path(root)
    files = sorted(root.glob("*.pkl"))
    if not files:
        raise FileNotFoundError(f"no TotalCapture .pkl files in {root}")
    order = [TOTALCAPTURE_ORDER.index(n) for n in TOTALCAPTURE_POOL.names]

    def prepare(ori, acc):
        ori, acc = ori[:, order], acc[:, order]
        return ori, (acc - acc.mean(axis=0, keepdims=True)) if remove_bias else acc

    return _load(
        files,
        ("ori", "acc", "gt"),
        6,
        TOTALCAPTURE_POOL,
        "totalcapture",
        lambda f: f.stem.split("_")[0],
        prepare,
    )
