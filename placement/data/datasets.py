"""Datasets of IMU recordings with pose ground truth: splits by subject, fixed-length windows.

A :class:`PoseDataset` holds :class:`Recording` objects whose IMUs all cover the same site pool.
Splits are by subject, never by window, so no person is seen in training and validation; one
subject's own captures, which cannot be split so, are split in time (each recording's first
frames train, its last ones test: :meth:`PoseDataset.split_in_time`).
"""

from __future__ import annotations

import hashlib
import json
import warnings
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from placement import runtime
from placement.body.imu import FEATURES_PER_SITE, IMU, imu_features, synthesize
from placement.body.motion import TARGET_FPS, Motion
from placement.body.rotations import check_rotation_matrices
from placement.compute import as_tensor
from placement.core.errors import InputError
from placement.core.sites import N_JOINTS, SMPL_SITES, Site, SitePool
from placement.data.windows import Windows


@dataclass(frozen=True, eq=False)
class Recording:
    """One sequence: IMU signals and (optionally) the pose they came from.

    Parameters
    ----------
    imu : IMU
        Orientation (T, S, 3, 3) and acceleration (T, S, 3).
    pose : ndarray, shape (T, 24, 3, 3) or None
        Local joint rotations (ground truth).
    subject, activity, source : str
    """

    imu: IMU
    pose: np.ndarray | None
    subject: str
    activity: str
    source: str

    @property
    def n_frames(self) -> int:
        return self.imu.acceleration.shape[0]

    def frames(self, start: int, stop: int) -> Recording:
        """Frames ``start:stop`` of this recording."""
        imu = replace(self.imu, orientation=self.imu.orientation[start:stop],
                      acceleration=self.imu.acceleration[start:stop])  # fmt: skip
        return replace(self, imu=imu, pose=None if self.pose is None else self.pose[start:stop])


class PoseDataset:
    """A collection of recordings over one site pool.

    Parameters
    ----------
    recordings : iterable of Recording
    pool : SitePool
    name : str
    """

    def __init__(self, recordings: Iterable[Recording], pool: SitePool, name: str = "dataset"):
        self.recordings = list(recordings)
        self.pool = pool
        self.name = name
        #: subject lists {"train", "val", "test"} a source prescribes (e.g. DIP-IMU's), or None
        self.preferred_split: dict[str, list[str]] | None = None
        #: names of sequences a loader dropped, and why it may have (see the loader)
        self.dropped: list[str] = []
        #: what a loader did to the data that a user should know (joints it held, ...)
        self.notes: list[str] = []
        for r in self.recordings:
            if r.imu.sites != pool.names:
                raise ValueError(
                    f"recording {r.subject}/{r.activity} has sites {r.imu.sites}, expected "
                    f"the dataset pool {pool.names}"
                )

    def __len__(self) -> int:
        return len(self.recordings)

    def __repr__(self) -> str:
        return (
            f"PoseDataset({self.name!r}, {len(self)} recordings, {self.n_frames} frames, "
            f"{len(self.subjects)} subjects, {len(self.activities)} activities)"
        )

    @property
    def subjects(self) -> list[str]:
        return sorted({r.subject for r in self.recordings})

    @property
    def activities(self) -> list[str]:
        return sorted({r.activity for r in self.recordings})

    @property
    def n_frames(self) -> int:
        return sum(r.n_frames for r in self.recordings)

    def fingerprint(self) -> str:
        """A hash of every recording's signals, pose and labels and of the pool's sites: two
        datasets with the same fingerprint give the same windows."""
        h = hashlib.sha1(json.dumps(self.pool.names).encode())
        for r in self.recordings:
            h.update(json.dumps([r.subject, r.activity, r.source, r.imu.fps]).encode())
            arrays = (r.imu.orientation, r.imu.acceleration, r.pose)
            for a in arrays:
                if a is not None:
                    h.update(np.ascontiguousarray(a).tobytes())
        return h.hexdigest()[:16]

    def subset(
        self, subjects: Iterable[str] | None = None, activities: Iterable[str] | None = None
    ) -> PoseDataset:
        subj = set(subjects) if subjects is not None else None
        act = set(activities) if activities is not None else None
        recs = [
            r
            for r in self.recordings
            if (subj is None or r.subject in subj) and (act is None or r.activity in act)
        ]
        return PoseDataset(recs, self.pool, self.name)

    def split(
        self, val: float = 0.2, test: float = 0.2, seed: int = 0
    ) -> tuple[PoseDataset, PoseDataset, PoseDataset]:
        """Split by subject into train, validation and test.

        Each of validation and test gets at least one subject when the fraction is positive;
        with fewer than 3 subjects a ``ValueError`` says so.
        """
        subjects = self.subjects
        n_val = max(1, round(val * len(subjects))) if val > 0 else 0
        n_test = max(1, round(test * len(subjects))) if test > 0 else 0
        if not (0 <= val < 1 and 0 <= test < 1):
            raise InputError(f"split fractions must lie in [0, 1); got val={val}, test={test}")
        if len(subjects) - n_val - n_test < 1:
            raise InputError(
                f"{len(subjects)} subjects cannot be split into train/val/test by subject "
                f"({n_val} val + {n_test} test leave none to train on); give more subjects "
                f"(the built-in data: --set data.params.n_subjects=N; files: more files, or "
                f"data.params.subjects naming each file's subject), lower the split's "
                f"fractions (--set data.split=[VAL,TEST]; a test share of 0 leaves the test "
                f"part out), or split each recording in time (--set data.split_by=time)"
            )
        order = list(np.random.default_rng(seed).permutation(subjects))
        test_s, val_s, train_s = (
            order[:n_test],
            order[n_test : n_test + n_val],
            order[n_test + n_val :],
        )
        return self.subset(train_s), self.subset(val_s), self.subset(test_s)

    def split_in_time(
        self, val: float = 0.2, test: float = 0.2
    ) -> tuple[PoseDataset, PoseDataset, PoseDataset]:
        """Split every recording in time: its first ``1 - val - test`` of frames train, the
        next ``val`` validate and the last ``test`` test.

        For captures of one subject, which a split by subject cannot hold out: the errors
        then say how a placement does on new motion of the same person, not on a new person.
        """
        if not (0 <= val < 1 and 0 <= test < 1 and val + test < 1):
            raise InputError(f"split fractions must lie in [0, 1) and sum to less than 1; got "
                             f"val={val}, test={test}")  # fmt: skip
        parts: tuple[list[Recording], ...] = ([], [], [])
        for r in self.recordings:
            n = r.n_frames
            cuts = (0, round(n * (1 - val - test)), round(n * (1 - test)), n)
            for part, start, stop in zip(parts, cuts, cuts[1:]):
                if stop > start:
                    part.append(r.frames(start, stop))
        return tuple(PoseDataset(part, self.pool, self.name) for part in parts)  # type: ignore[return-value]

    def split_by_subjects(
        self, subjects: dict[str, Sequence[str]]
    ) -> tuple[PoseDataset, PoseDataset, PoseDataset]:
        """Split by given subject lists ``{"train": [...], "val": [...], "test": [...]}``."""
        parts = tuple(self.subset(subjects.get(k, [])) for k in ("train", "val", "test"))
        for key, part in zip(("train", "val"), parts):
            if len(part) == 0:
                raise ValueError(
                    f"the {key} split is empty: none of {subjects.get(key)} is in "
                    f"{self.name!r} (subjects: {self.subjects})"
                )
        return parts

    def split_windows(
        self,
        length: int = 64,
        stride: int | None = None,
        *,
        normalization: str = "global",
        split: tuple[float, float] = (0.2, 0.2),
        seed: int = 0,
        store: str | Path | None = None,
        split_by: str = "subject",
        val_stride: int | None = None,
    ) -> tuple[Windows, Windows, Windows, dict[str, list[str]]]:
        """Split by subject (the source's own split where it prescribes one, else
        ``split=(val, test)`` fractions drawn with ``seed``), or with ``split_by="time"``
        every recording in time (:meth:`split_in_time`), and cut each part into windows
        every ``stride`` frames, the validation part every ``val_stride`` (default:
        ``stride``), frame-backed under ``store/train``, ``store/val``, ``store/test`` when
        ``store`` is given (see :meth:`windows`).

        Returns
        -------
        train, val, test : Windows
        subjects : dict
            ``{"train": [...], "val": [...], "test": [...]}``, for the record.
        """
        if split_by == "time":
            parts = self.split_in_time(*split)
        elif self.preferred_split:
            parts = self.split_by_subjects(self.preferred_split)
        else:
            parts = self.split(*split, seed=seed)
        strides = (stride, val_stride or stride, stride)
        train_w, val_w, test_w = (
            p.windows(
                length,
                step,
                normalization=normalization,
                store=None if store is None else Path(store) / part,
            )
            if len(p)
            else None
            for p, part, step in zip(parts, ("train", "val", "test"), strides)
        )
        if test_w is None:  # no test subjects: the caller validates on the validation split
            test_w = val_w
        subjects = dict(zip(("train", "val", "test"), (p.subjects for p in parts)))
        return train_w, val_w, test_w, subjects

    def windows(
        self,
        length: int = 64,
        stride: int | None = None,
        *,
        normalization: str = "global",
        store: str | Path | None = None,
    ) -> Windows:
        """Cut every recording into windows of ``length`` frames every ``stride`` frames.

        Recordings shorter than ``length`` are dropped with a warning that counts them.
        Features are normalised per :func:`placement.body.imu.imu_features`.

        Parameters
        ----------
        length, stride : int
            Frames per window and between window starts (default half a window).
        normalization : {"global", "root_relative"}
        store : path, optional
            A folder to write each frame's features and pose to once (``x.npy``, ``y.npy``,
            overwritten) and to read them back from memory-mapped: the windows are then
            frame-backed (:meth:`Windows.from_frames`), memory holds one recording at a time
            while writing, and training streams batches from the files, so a collection
            larger than memory still trains.  Default: stacked windows in memory.
        """
        stride = stride or length // 2
        if length < 4 or stride < 1:
            raise InputError(
                f"window length must be >= 4 and stride >= 1; got window={length}, stride={stride}"
            )
        kept = self._long_enough(length)
        root = self.pool.names.index("pelvis") if "pelvis" in self.pool.names else None

        def features(r: Recording) -> torch.Tensor:
            return imu_features(
                r.imu.orientation, r.imu.acceleration, normalization=normalization, root=root
            )

        starts = [list(range(0, r.n_frames - length + 1, stride)) for r in kept]
        labels = [
            np.array([getattr(r, key) for r, s in zip(kept, starts) for _ in s])
            for key in ("subject", "activity", "source")
        ]
        meta = (self.pool, self.recordings[0].imu.fps)
        if store is None:
            xs, ys = [], []
            for r, rec_starts in zip(kept, starts):
                feats, pose = features(r), as_tensor(r.pose)
                xs.extend(feats[s : s + length] for s in rec_starts)
                ys.extend(pose[s : s + length] for s in rec_starts)
            x, y = torch.stack(xs), torch.stack(ys).float()
            return Windows(x, y, *labels, *meta, normalization=normalization)
        x, y, frame_starts = self._write_frames(Path(store), kept, starts, features)
        return Windows.from_frames(
            x, y, frame_starts, length, *labels, *meta, normalization=normalization
        )

    def _long_enough(self, length: int) -> list[Recording]:
        """The recordings of at least ``length`` frames (a warning counts the others)."""
        for r in self.recordings:
            if r.pose is None:
                raise InputError(f"recording {r.subject}/{r.activity} has no pose ground truth")
        kept = [r for r in self.recordings if r.n_frames >= length]
        short = [r for r in self.recordings if r.n_frames < length]
        if not kept:
            longest = max(r.n_frames for r in self.recordings) if self.recordings else 0
            raise InputError(
                f"no recording of {self.name!r} is at least {length} frames long (the longest "
                f"has {longest}); use shorter windows (data.window in a run file, --set "
                f"data.window=N on the command line)"
            )
        if short:
            names = Counter(r.activity for r in short)
            warnings.warn(
                f"{len(short)} of {len(self.recordings)} recordings of {self.name!r} are shorter "
                f"than the {length}-frame window and were dropped "
                f"({', '.join(f'{a} x{n}' for a, n in sorted(names.items()))}); use a shorter "
                f"window to keep them",
                UserWarning,
                stacklevel=3,
            )
        return kept

    def _write_frames(self, folder: Path, kept, starts, features):
        """Every kept frame's features and pose written once to ``folder/x.npy`` and
        ``y.npy`` (one recording in memory at a time), reopened read-only and memory-mapped;
        with each window's first frame."""
        folder.mkdir(parents=True, exist_ok=True)
        n_frames = sum(r.n_frames for r in kept)
        shape_x = (n_frames, len(self.pool), FEATURES_PER_SITE)
        x = np.lib.format.open_memmap(folder / "x.npy", "w+", np.float32, shape_x)
        y = np.lib.format.open_memmap(
            folder / "y.npy", "w+", np.float32, (n_frames, N_JOINTS, 3, 3)
        )
        offset, frame_starts = 0, []
        for r, rec_starts in zip(kept, starts):
            x[offset : offset + r.n_frames] = features(r).numpy()
            y[offset : offset + r.n_frames] = np.asarray(r.pose, dtype=np.float32)
            frame_starts.extend(offset + s for s in rec_starts)
            offset += r.n_frames
        x.flush()
        y.flush()
        del x, y  # reopen read-only: nothing downstream may write the store
        x = np.load(folder / "x.npy", mmap_mode="r")
        y = np.load(folder / "y.npy", mmap_mode="r")
        return x, y, np.array(frame_starts)


def from_motions(
    motions: Iterable[Motion],
    bodies: dict[str, object] | object,
    pool: SitePool = SMPL_SITES,
    *,
    smoothing: int = 1,
    name: str = "motions",
) -> PoseDataset:
    """Synthesise IMUs for ``motions`` and wrap them as a dataset.

    ``bodies`` is one body model for all, or a dict subject -> body model.  A bar over the
    motions shows where progress bars are on (:mod:`placement.runtime`).
    """
    motions = list(motions)
    recs = []
    for m in tqdm(motions, desc=f"synthesise {name}", disable=not runtime.bars(), leave=False):
        body = bodies[m.subject] if isinstance(bodies, dict) else bodies
        imu = synthesize(m, body, pool, smoothing=smoothing)
        recs.append(Recording(imu, m.resample(imu.fps).rotations, m.subject, m.activity, m.source))
    return PoseDataset(recs, pool, name)


def _imu_arrays(imu, orientation, acceleration, n: int, t: int, s: int):
    """Orientation ``(N, T, S, 3, 3)`` and acceleration ``(N, T, S, 3)`` from ``imu``
    ``(N, T, S, 12)`` or given as they are, their shapes checked against the poses' N and T
    and the ``s`` site names."""
    if imu is not None:
        imu = np.asarray(imu, dtype=np.float32)
        if imu.ndim != 4 or imu.shape[-1] != FEATURES_PER_SITE or imu.shape[:2] != (n, t):
            raise InputError(
                f"imu must be (N, T, S, 12) with N={n}, T={t} from poses (9 orientation "
                f"entries then 3 acceleration per sensor); got {imu.shape}"
            )
        orientation = imu[..., :9].reshape(*imu.shape[:3], 3, 3)
        acceleration = imu[..., 9:]
    if orientation is None or acceleration is None:
        raise InputError("give imu=(N,T,S,12) or both orientation=(N,T,S,3,3) and acceleration")
    orientation = np.asarray(orientation, dtype=np.float32)
    acceleration = np.asarray(acceleration, dtype=np.float32)
    if orientation.ndim == 5 and orientation.shape[2] != s:
        raise InputError(
            f"{s} site names were given for {orientation.shape[2]} sensors (axis 2 of "
            f"the IMU arrays); name every sensor once"
        )
    if orientation.shape != (n, t, s, 3, 3) or acceleration.shape != (n, t, s, 3):
        raise InputError(
            f"orientation must be {(n, t, s, 3, 3)} and acceleration {(n, t, s, 3)}; got "
            f"{orientation.shape} and {acceleration.shape}"
        )
    return orientation, acceleration


def from_arrays(
    poses: np.ndarray,
    sites: Sequence[str],
    *,
    imu: np.ndarray | None = None,
    orientation: np.ndarray | None = None,
    acceleration: np.ndarray | None = None,
    subjects: Sequence[str] | None = None,
    activities: Sequence[str] | None = None,
    fps: float = TARGET_FPS,
    joints: Sequence[int] | None = None,
    name: str = "arrays",
) -> PoseDataset:
    """A dataset from the user's own arrays.

    Parameters
    ----------
    poses : ndarray, shape (N, T, 24, 3, 3)
        Local joint rotations.
    sites : sequence of str
        Name of each of the S sensors.  SMPL joint names map to their joint; other names
        need ``joints``.
    imu : ndarray, shape (N, T, S, 12), optional
        Orientation (9, row-major) then acceleration (3, m/s^2) per sensor.  Give either this
        or ``orientation`` and ``acceleration``.
    orientation : ndarray, shape (N, T, S, 3, 3), optional
        Sensor-to-global rotation matrices.
    acceleration : ndarray, shape (N, T, S, 3), optional, m/s^2
    subjects, activities : sequence of str, length N, optional
        Labels; each sequence is its own subject by default.
    fps : float
        Frames per second, > 0.
    joints : sequence of int, optional
        SMPL joint index of each sensor when ``sites`` are not SMPL joint names.

    Raises
    ------
    InputError
        Naming the array and what is wrong with it: shape, NaN/inf, matrices that are not
        rotations, a wrong number of site names, duplicate names, ``fps <= 0``.
    """
    if not np.isfinite(fps) or fps <= 0:
        raise InputError(f"fps must be a positive number of frames per second; got {fps}")
    poses = np.asarray(poses, dtype=np.float32)
    if poses.ndim != 5 or poses.shape[2:] != (N_JOINTS, 3, 3):
        raise InputError(f"poses must be (N, T, 24, 3, 3) local rotations; got {poses.shape}")
    n, t = poses.shape[:2]
    sites = [sites] if isinstance(sites, str) else list(sites)
    dupes = sorted(n_ for n_, c in Counter(sites).items() if c > 1)
    if dupes:
        raise InputError(f"site names must be unique; repeated: {dupes}")
    orientation, acceleration = _imu_arrays(imu, orientation, acceleration, n, t, len(sites))
    s = len(sites)
    for label, arr in (
        ("poses", poses),
        ("orientation", orientation),
        ("acceleration", acceleration),
    ):
        if not np.isfinite(arr).all():
            raise InputError(f"{label} holds NaN or inf values; fill or drop those frames first")
    check_rotation_matrices(poses, "poses", ("sequence", "frame", "joint"))
    check_rotation_matrices(orientation, "orientation", ("sequence", "frame", "sensor"))
    if joints is None:
        joints = [SMPL_SITES.index(name) for name in sites]
    elif len(joints) != s:
        raise InputError(f"joints needs one SMPL joint index per site ({s}); got {len(joints)}")
    pool = SitePool(Site(name, int(j)) for name, j in zip(sites, joints))
    subjects = list(subjects) if subjects is not None else [f"seq{i:04d}" for i in range(n)]
    activities = list(activities) if activities is not None else ["unknown"] * n
    if len(subjects) != n or len(activities) != n:
        raise InputError(f"subjects and activities need one label per sequence (N={n})")
    imus = [IMU(orientation[i], acceleration[i], pool.names, fps) for i in range(n)]
    recs = [Recording(*r, name) for r in zip(imus, poses, subjects, activities)]
    return PoseDataset(recs, pool, name)
