"""A user's arrays as a file: ``data.source = "arrays:FILE.npz"``.

The layout of :func:`placement.data.datasets.from_arrays`, one array per argument, read with
``np.load(allow_pickle=False)``:

=================  ==========================  =============================================
array              shape                       meaning
=================  ==========================  =============================================
``poses``          (N, T, 24, 3, 3)            local joint rotations (required)
``imu``            (N, T, S, 12)               orientation (9) then acceleration (3, m/s^2)
``orientation``    (N, T, S, 3, 3)             or these two instead of ``imu``
``acceleration``   (N, T, S, 3)
``sites``          (S,) str                    each sensor's site name
``joints``         (S,) int                    each sensor's SMPL joint, for other names
``subjects``       (N,) str                    labels (default: one subject per sequence)
``activities``     (N,) str
``fps``            ()                          frames per second (default 60)
``translation``    (N, T, 3)                   root position, m (motion only; default 0)
=================  ==========================  =============================================

With no IMU arrays, the file is motion only: the readings are synthesised on the built-in
skeleton at any pool, as for the built-in data.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from placement.body.filtering import Lowpass, capture_notes, captured, check_lowpass
from placement.body.motion import TARGET_FPS, Motion
from placement.body.pools import pool_from_spec
from placement.body.skeleton import Skeleton
from placement.core.errors import InputError
from placement.core.sites import SMPL_SITES, SitePool
from placement.data.datasets import PoseDataset, from_arrays, from_motions

KNOWN = ("poses", "imu", "orientation", "acceleration", "sites", "joints", "subjects",
         "activities", "fps", "translation")  # fmt: skip


def arrays_dataset(
    path: str | Path,
    *,
    pool: SitePool | str = SMPL_SITES,
    smoothing: int = 1,
    lowpass_hz: Lowpass = "auto",
) -> PoseDataset:
    """The dataset an ``.npz`` of arrays holds (the module's table); ``pool``, ``smoothing``
    and ``lowpass_hz`` (as :func:`placement.data.bvh.bvh_dataset`'s, per sequence) apply to a
    motion-only file, whose readings are synthesised."""
    check_lowpass(lowpass_hz)
    path = Path(path).expanduser()
    try:
        with np.load(path, allow_pickle=False) as f:
            arrays = {k: f[k] for k in f.files}
    except (OSError, ValueError) as exc:
        raise InputError(f"{path} is not an .npz of arrays ({exc})") from None
    unknown = sorted(set(arrays) - set(KNOWN))
    if unknown or "poses" not in arrays:
        raise InputError(
            f"{path}: "
            + (f"unknown arrays {unknown}; " if unknown else "no 'poses' array; ")
            + f"an arrays file holds {', '.join(KNOWN)} (docs/data.md)"
        )
    labels = {k: [str(v) for v in arrays[k]] for k in ("subjects", "activities", "sites")
              if k in arrays}  # fmt: skip
    fps = float(arrays["fps"]) if "fps" in arrays else 60.0
    try:
        if {"imu", "orientation", "acceleration"} & set(arrays):
            if "sites" not in arrays:
                raise InputError("IMU arrays need a 'sites' array naming each sensor")
            return from_arrays(
                arrays["poses"], labels["sites"], imu=arrays.get("imu"),
                orientation=arrays.get("orientation"), acceleration=arrays.get("acceleration"),
                subjects=labels.get("subjects"), activities=labels.get("activities"), fps=fps,
                joints=arrays["joints"].tolist() if "joints" in arrays else None,
                name=path.stem,
            )  # fmt: skip
        return _motion_only(arrays, labels, fps, pool, smoothing, lowpass_hz,
                            path.stem)  # fmt: skip
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None


def _motion_only(arrays, labels, fps, pool, smoothing, lowpass_hz, name) -> PoseDataset:
    """Poses (and root translation) only: IMUs synthesised on the built-in skeleton."""
    poses = np.asarray(arrays["poses"], dtype=np.float32)
    if poses.ndim != 5 or poses.shape[2:] != (24, 3, 3):
        raise InputError(f"poses must be (N, T, 24, 3, 3) local rotations; got {poses.shape}")
    n, t = poses.shape[:2]
    translation = np.asarray(arrays.get("translation", np.zeros((n, t, 3))), dtype=np.float32)
    if translation.shape != (n, t, 3):
        raise InputError(f"translation must be (N, T, 3) = {(n, t, 3)}; got {translation.shape}")
    subjects = labels.get("subjects", [f"seq{i:04d}" for i in range(n)])
    activities = labels.get("activities", ["unknown"] * n)
    if len(subjects) != n or len(activities) != n:
        raise InputError(f"subjects and activities need one label per sequence (N={n})")
    try:
        motions = [Motion(poses[i], translation[i], fps, subject=subjects[i],
                          activity=activities[i], source=name) for i in range(n)]  # fmt: skip
    except ValueError as exc:  # Motion's own checks: rotations, NaN, fps
        raise InputError(str(exc)) from None
    body = Skeleton()
    motions = [captured(m, lowpass_hz, body, f"sequence {i}").resample(TARGET_FPS)
               for i, m in enumerate(motions)]  # fmt: skip
    dataset = from_motions(motions, body, pool_from_spec(pool), smoothing=smoothing, name=name)
    dataset.notes = capture_notes(motions)
    return dataset
