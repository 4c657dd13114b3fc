"""Fixed-length windows of IMU features and poses: what surrogates train and score on.

Windows come in two layouts with one interface.  *Stacked* windows hold every window's
frames in two tensors (fast, simple, the default).  *Frame-backed* windows hold each frame
once, in arrays that may be memory-mapped files (:meth:`Windows.from_frames`, written by
:meth:`placement.data.datasets.PoseDataset.windows` with ``store=``), plus the first frame of
each window; :meth:`Windows.batch` gathers only the windows asked for, so training can stream
over a collection larger than memory.  Overlapping windows (the default stride is half a
window) also cost half the memory there.
"""

from __future__ import annotations

import hashlib
import mmap
import os
import socket
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from placement.body.imu import features_to_imu, imu_features
from placement.body.sensor_errors import ErrorModel, corrupt
from placement.body.sensor_profiles import SensorSpec, sensor_models
from placement.core.errors import InputError
from placement.core.io import atomic_write_arrays
from placement.core.sites import SitePool

#: The site root-relative features are taken relative to (TransPose's root sensor).
ROOT_SITE = "pelvis"


def required_sites(normalization: str) -> frozenset[str]:
    """Sites every placement needs under ``normalization``: the pelvis for root-relative
    features, whose every leaf orientation and acceleration is taken relative to the pelvis
    sensor (a placement without it would read a sensor it does not have)."""
    return frozenset({ROOT_SITE}) if normalization == "root_relative" else frozenset()


#: Windows gathered per step when a frame-backed set is read whole (hashing, ``x``/``y``).
_CHUNK = 256


@dataclass(frozen=True, eq=False)
class _Frames:
    """Per-frame storage behind frame-backed windows (see :meth:`Windows.from_frames`)."""

    x: np.ndarray  # (F, S0, 12) float32, possibly np.memmap
    y: np.ndarray  # (F, 24, 3, 3) float32
    starts: np.ndarray  # (N,) int64: first frame of each window
    length: int
    sites: np.ndarray | None  # indices into S0 of the windows' pool, or None for all
    keep: np.ndarray | None  # (S,) float32 multiplier per pool site (masking), or None

    def rows(self, index: np.ndarray) -> np.ndarray:
        return self.starts[index][:, None] + np.arange(self.length)

    def gather_x(self, index: np.ndarray) -> torch.Tensor:
        rows = self.rows(index)
        x = self.x[rows] if self.sites is None else self.x[rows[..., None], self.sites]
        x = torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32))
        if self.keep is not None:
            x = x * torch.from_numpy(self.keep)[:, None]
        return x

    def gather_y(self, index: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(np.ascontiguousarray(self.y[self.rows(index)], dtype=np.float32))

    def __reduce__(self):
        # frames mapped from .npy files travel as the files' names (a job or a copy reopens
        # them), not as their contents: a worker reads a store from disk, however large
        refs = _file_ref(self.x), _file_ref(self.y)
        rest = (self.starts, self.length, self.sites, self.keep)
        if None in refs:
            return _Frames, (self.x, self.y, *rest)
        return _reopen_frames, (*refs, *rest)


def _file_ref(a: np.ndarray) -> tuple[str, int, int] | None:
    """``(path, size, mtime_ns)`` of the ``.npy`` file ``a`` maps whole (``np.load`` with
    ``mmap_mode``), else ``None`` (an array in memory, or a view of part of a file)."""
    if isinstance(a, np.memmap) and isinstance(a.base, mmap.mmap) and a.filename:
        st = os.stat(a.filename)
        return os.fspath(a.filename), st.st_size, st.st_mtime_ns
    return None


def _reopen(ref: tuple[str, int, int]) -> np.ndarray:
    path, size, mtime = ref
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise InputError(
            f"window file {path} is not on this machine ({socket.gethostname()}): jobs read "
            f"frame-backed windows from their files, so put the window store "
            f"(data.window_store) on a folder every worker sees at the same path"
        ) from None
    if (st.st_size, st.st_mtime_ns) != (size, mtime):
        raise InputError(
            f"window file {path} changed after its windows were made (another run wrote the "
            f"same store?); give each run its own data.window_store folder"
        )
    return np.load(path, mmap_mode="r")


def _reopen_frames(xref, yref, starts, length, sites, keep) -> _Frames:
    return _Frames(_reopen(xref), _reopen(yref), starts, length, sites, keep)


class Windows:
    """Fixed-length windows ready for a surrogate.

    Parameters
    ----------
    x : Tensor, shape (N, W, S, 12)
        Features per site: 9 orientation entries then 3 scaled accelerations.
    y : Tensor, shape (N, W, 24, 3, 3)
        Local joint rotations.
    subjects, activities, sources : ndarray of str, shape (N,)
    pool : SitePool
    fps : float
    normalization : {"global", "root_relative"}
        How the features were normalised (:func:`placement.body.imu.imu_features`); the
        sensor error model needs it to recover the signals.
    draws : int
        How many error-model draws of the same windows these are, draw-major (windows ``i``
        and ``i + r * len(self) // draws`` share their ground truth; see :meth:`with_errors`).

    Notes
    -----
    ``x`` and ``y`` of frame-backed windows are assembled on each access (a full copy in
    memory); code that should stream reads :meth:`batch` or :meth:`batches` instead.
    """

    def __init__(
        self,
        x: torch.Tensor | None,
        y: torch.Tensor | None,
        subjects: np.ndarray,
        activities: np.ndarray,
        sources: np.ndarray,
        pool: SitePool,
        fps: float,
        *,
        normalization: str = "global",
        draws: int = 1,
        _frames: _Frames | None = None,
    ):
        self._x, self._y, self._frames = x, y, _frames
        self.subjects = subjects
        self.activities = activities
        self.sources = sources
        self.pool = pool
        self.fps = fps
        self.normalization = normalization
        self.draws = draws
        self._fingerprint: str | None = None

    def _like(self, x, y, labels=None, pool=None, frames=None, draws=None) -> Windows:
        """Windows with these contents and this set's fps, normalisation and draws."""
        labels = labels if labels is not None else (self.subjects, self.activities, self.sources)
        return Windows(
            x,
            y,
            *labels,
            pool if pool is not None else self.pool,
            self.fps,
            normalization=self.normalization,
            draws=self.draws if draws is None else draws,
            _frames=frames,
        )

    @classmethod
    def from_frames(
        cls,
        x: np.ndarray,
        y: np.ndarray,
        starts: np.ndarray,
        length: int,
        subjects: np.ndarray,
        activities: np.ndarray,
        sources: np.ndarray,
        pool: SitePool,
        fps: float,
        *,
        normalization: str = "global",
    ) -> Windows:
        """Windows over per-frame arrays: window ``i`` is frames ``starts[i] : starts[i] +
        length``.

        Parameters
        ----------
        x : ndarray, shape (F, S, 12), float32
            Features of every frame (a ``np.memmap`` keeps them on disk).
        y : ndarray, shape (F, 24, 3, 3), float32
            Local joint rotations of every frame.
        starts : ndarray of int, shape (N,)
            First frame of each window; a window must not run past ``F``.
        length : int
            Frames per window.
        """
        starts = np.asarray(starts, dtype=np.int64)
        n_frames = x.shape[0]
        if x.ndim != 3 or x.shape[1:] != (len(pool), 12) or y.shape[0] != n_frames:
            raise InputError(
                f"frame arrays must be x (F, {len(pool)}, 12) and y (F, 24, 3, 3) with one F; "
                f"got {x.shape} and {y.shape}"
            )
        if len(starts) and (starts.min() < 0 or starts.max() + length > n_frames):
            raise InputError(f"window starts must lie in [0, {n_frames - length}] for {length}")
        frames = _Frames(x, y, starts, int(length), None, None)
        return cls(
            None,
            None,
            subjects,
            activities,
            sources,
            pool,
            fps,
            normalization=normalization,
            _frames=frames,
        )

    def __len__(self) -> int:
        return len(self.subjects)

    @property
    def lazy(self) -> bool:
        """Whether the windows are frame-backed (gathered per batch) rather than stacked."""
        return self._frames is not None

    @property
    def length(self) -> int:
        """Frames per window."""
        return self._frames.length if self._frames is not None else self._x.shape[1]

    @property
    def x(self) -> torch.Tensor:
        """Features, shape (N, W, S, 12), float32."""
        if self._frames is None:
            return self._x
        return self._frames.gather_x(np.arange(len(self)))

    @property
    def y(self) -> torch.Tensor:
        """Local joint rotations, shape (N, W, 24, 3, 3), float32."""
        if self._frames is None:
            return self._y
        return self._frames.gather_y(np.arange(len(self)))

    @property
    def flat(self) -> torch.Tensor:
        """Features as (N, W, S*12), site i owning columns 12*i..12*i+11."""
        return self.x.flatten(-2)

    def batch(self, index: np.ndarray | torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Features (B, W, S, 12) and rotations (B, W, 24, 3, 3) of the windows ``index``, on
        the CPU; frame-backed windows read only those frames."""
        if self._frames is None:
            t = torch.as_tensor(np.asarray(index))
            return self._x[t], self._y[t]
        idx = np.asarray(index, dtype=np.int64)
        return self._frames.gather_x(idx), self._frames.gather_y(idx)

    def batches(self, size: int = _CHUNK) -> Iterator[tuple[torch.Tensor, torch.Tensor]]:
        """``(x, y)`` for consecutive runs of ``size`` windows, in order."""
        for i in range(0, len(self), size):
            yield self.batch(np.arange(i, min(i + size, len(self))))

    def _replace(self, index: np.ndarray | None = None, **changes) -> Windows:
        """Frame-backed windows with other starts (``index``) or ``_Frames`` fields."""
        labels = (self.subjects, self.activities, self.sources)
        if index is not None:
            labels = tuple(a[index] for a in labels)
            changes["starts"] = self._frames.starts[index]
        frames = _Frames(**{**self._frames.__dict__, **changes})
        return self._like(None, None, labels, frames=frames)

    def select(self, index: np.ndarray | torch.Tensor, *, draws: int = 1) -> Windows:
        """The windows ``index``; ``draws``: how many error-model draws they hold, draw-major
        (the caller's promise; 1 for an arbitrary selection)."""
        idx = np.asarray(index)
        if self._frames is not None:
            return self._replace(idx)
        t = torch.as_tensor(idx)
        labels = (self.subjects[idx], self.activities[idx], self.sources[idx])
        return self._like(self._x[t], self._y[t], labels, draws=draws)

    @property
    def required_sites(self) -> frozenset[str]:
        """Sites every placement over these windows must hold (:func:`required_sites`)."""
        return required_sites(self.normalization)

    def check_placement(self, sites: Sequence[str]) -> None:
        """Raise :class:`InputError` when ``sites`` lacks a :attr:`required_sites` site."""
        missing = sorted(self.required_sites - set(sites))
        if missing:
            raise InputError(
                f"placement {list(sites)} lacks {missing}: these windows' root-relative "
                f"features are relative to the pelvis sensor, so every placement needs it; "
                f"add {missing[0]!r}, or use normalization='global'"
            )

    def with_sites(self, sites: Sequence[str]) -> Windows:
        """Only ``sites`` (in pool order), e.g. to train a surrogate on one candidate."""
        self.check_placement(sites)
        pool = self.pool.subset(sites)
        pos = np.array([self.pool.index(n) for n in pool.names], dtype=np.int64)
        if self._frames is not None:
            f = self._frames
            stored = pos if f.sites is None else f.sites[pos]
            keep = None if f.keep is None else f.keep[pos]
            new = _Frames(f.x, f.y, f.starts, f.length, stored, keep)
            return self._like(None, None, pool=pool, frames=new)
        return self._like(self._x[:, :, torch.from_numpy(pos)], self._y, pool=pool)

    def masked(self, sites: Sequence[str]) -> Windows:
        """The same pool with every site but ``sites`` zeroed (the masking convention), e.g. to
        fine-tune a whole-pool surrogate on one candidate."""
        self.check_placement(sites)
        wanted = set(sites)
        keep = np.array([n in wanted for n in self.pool.names], dtype=np.float32)
        if self._frames is not None:
            old = self._frames.keep
            return self._replace(keep=keep if old is None else old * keep)
        return self._like(self._x * torch.from_numpy(keep).to(self._x.device)[:, None], self._y)

    def to(self, device: torch.device | str) -> Windows:
        """Stacked windows with their tensors on ``device`` (the same object where they are
        there already); frame-backed windows stay on the host, gathered per batch.  The
        fingerprint is the host copy's (computed before the move)."""
        dev = torch.device(device)
        if self._frames is not None or self._x.device == dev:
            return self
        fingerprint = self.fingerprint()
        moved = self._like(self._x.to(dev), self._y.to(dev))
        moved._fingerprint = fingerprint
        return moved

    @classmethod
    def concat(cls, parts: Sequence[Windows]) -> Windows:
        """Stacked windows holding every window of ``parts`` in order (e.g. synthetic and
        recorded training windows together).

        Raises
        ------
        InputError
            When the parts differ in sites, window length, frame rate or normalisation, or
            hold error-model draws.
        """
        parts = list(parts)
        if not parts:
            raise InputError("concat needs at least one set of windows")
        first = parts[0]
        for w in parts[1:]:
            same = (
                w.pool.names == first.pool.names,
                w.length == first.length,
                abs(w.fps - first.fps) < 1e-9,
                w.normalization == first.normalization,
            )
            if not all(same):
                raise InputError(
                    "windows to concatenate must share sites, window length, fps and "
                    f"normalisation; got {len(first.pool)} sites/{first.length} frames/"
                    f"{first.fps} Hz/{first.normalization} and {len(w.pool)}/{w.length}/"
                    f"{w.fps}/{w.normalization}"
                )
        if any(w.draws != 1 for w in parts):
            raise InputError("concatenate windows before drawing sensor errors (with_errors)")
        labels = tuple(
            np.concatenate([getattr(w, k) for w in parts])
            for k in ("subjects", "activities", "sources")
        )
        x = torch.cat([w.x for w in parts])
        y = torch.cat([w.y for w in parts])
        return first._like(x, y, labels)

    @property
    def nbytes(self) -> int:
        """Bytes the windows hold in memory: their tensors, or 0 for frame-backed ones (whose
        frames are files or the caller's arrays)."""
        if self._frames is not None:
            return 0
        return sum(t.element_size() * t.numel() for t in (self._x, self._y))

    def stored(self, folder: str | Path) -> Windows:
        """The same windows, frame-backed on files under ``folder`` (memory-mapped): a copy
        that pickles as the files' names, so jobs on other processes or machines sharing the
        folder read it from disk instead of receiving it.  Each window's frames are written
        once per content (``folder/<fingerprint>/``, reused when there), so equal windows
        share their files.  Frame-backed windows are returned as they are.
        """
        if self._frames is not None:
            return self
        where = Path(folder) / self.fingerprint()
        n, w = self._x.shape[:2]
        if not where.is_dir():  # written whole or not at all; a concurrent writer's is kept
            atomic_write_arrays(where, {
                name: t.detach().cpu().reshape(n * w, *t.shape[2:]).numpy()
                for name, t in (("x", self._x), ("y", self._y))
            })  # fmt: skip
        x, y = (np.load(where / f"{name}.npy", mmap_mode="r") for name in ("x", "y"))
        if x.shape != (n * w, *self._x.shape[2:]) or y.shape != (n * w, *self._y.shape[2:]):
            raise InputError(f"{where} holds other windows' frames; remove it and run again")
        frames = _Frames(x, y, np.arange(n, dtype=np.int64) * w, w, None, None)
        out = self._like(None, None, frames=frames)
        out._fingerprint = self._fingerprint
        return out

    def materialize(self) -> Windows:
        """Stacked windows in memory with the same contents (frame-backed ones are read)."""
        if self._frames is None:
            return self
        return self._like(self.x, self.y)

    @property
    def root(self) -> int | None:
        """Position of the root sensor (pelvis) in the pool, or None."""
        return self.pool.names.index(ROOT_SITE) if ROOT_SITE in self.pool.names else None

    def with_errors(self, sensors: SensorSpec, draws: int = 1, seed: int = 0) -> Windows:
        """The windows as real sensors would report them: ``draws`` independent draws of the
        error model (:mod:`placement.body.sensor_errors`), stacked draw-major.

        Each window is its own session (its own biases, mounting offset, slip and dropouts).

        Parameters
        ----------
        sensors : sensor spec
            A profile name, an ErrorModel, or per-site ones
            (:func:`placement.body.sensor_profiles.sensor_models`).
        draws : int
            Independent draws (R); the result has ``R * len(self)`` windows and ``draws=R``.
        seed : int
            Draw ``r`` comes from ``numpy.random.default_rng([seed, r])``.
        """
        if isinstance(draws, bool) or not isinstance(draws, int) or draws < 1:
            raise InputError(f"draws must be a positive integer; got {draws!r}")
        if self.draws != 1:
            raise InputError("these windows already are error-model draws; start from ideal ones")
        models = sensor_models(sensors, self.pool.names)
        xs = []
        for r in range(draws):
            rng = np.random.default_rng([seed, r])
            xs.extend(self.corrupt(x, models, rng) for x, _ in self.batches())
        ys = [self.y] * draws
        labels = tuple(np.tile(a, draws) for a in (self.subjects, self.activities, self.sources))
        return self._like(torch.cat(xs), torch.cat(ys), labels, draws=draws)

    def corrupt(
        self, x: torch.Tensor, models: Sequence[ErrorModel], rng: np.random.Generator
    ) -> torch.Tensor:
        """Features ``x`` (B, W, S, 12) of these windows' pool with one error-model draw."""
        if self.normalization == "root_relative" and self.root is None:
            raise InputError(
                "root-relative features cannot be given sensor errors without the pelvis "
                "sensor in the pool; add errors before dropping sites"
            )
        kw = {"normalization": self.normalization, "root": self.root}
        ori, acc = features_to_imu(x, **kw)
        ori, acc = corrupt(ori.numpy(), acc.numpy(), self.fps, models, rng)
        return imu_features(ori, acc, **kw).to(x.dtype)

    @property
    def sequences(self) -> np.ndarray:
        """A label per window naming its subject and activity, shape (N,): the unit paired
        statistics resample (windows of one sequence are not independent)."""
        return np.char.add(np.char.add(self.subjects.astype(str), "/"), self.activities.astype(str))

    def where(self, activity: str | None = None, subject: str | None = None) -> Windows:
        keep = np.ones(len(self), dtype=bool)
        if activity is not None:
            keep &= self.activities == activity
        if subject is not None:
            keep &= self.subjects == subject
        return self.select(np.nonzero(keep)[0])

    def fingerprint(self) -> str:
        """A hash of the contents; equal for stacked and frame-backed windows alike.  Computed
        once (windows are not modified in place; every view is a new object)."""
        if self._fingerprint is None:
            h = hashlib.sha1()
            if self._frames is None:
                h.update(self._x.numpy().tobytes())
                h.update(self._y.numpy().tobytes())
            else:  # the same bytes in the same order, read a chunk at a time
                for gather in (self._frames.gather_x, self._frames.gather_y):
                    for i in range(0, len(self), _CHUNK):
                        h.update(gather(np.arange(i, min(i + _CHUNK, len(self)))).numpy())
            h.update(",".join(self.pool.names).encode())
            self._fingerprint = h.hexdigest()[:16]
        return self._fingerprint
