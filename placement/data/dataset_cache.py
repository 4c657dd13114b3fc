"""Generated datasets kept on disk, so a second run reads what the first one made.

A dataset the library generates (the built-in synthetic activities) is a pure function of its
parameters and of the code that makes it.  :func:`cached` keys an entry by both (the code by
a hash of the source files that generate and synthesise motion), writes it once into
``CACHE/datasets/NAME/KEY/`` (written to a temporary folder, then renamed: a reader sees a
whole entry or none) and reads it back memory-mapped: the recordings' arrays are read-only
views of three ``.npy`` files (orientation, acceleration, pose), ``index.npy`` the labels.
A damaged entry is rebuilt with a warning.
"""

from __future__ import annotations

import functools
import hashlib
import json
import shutil
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from placement import runtime
from placement.body.imu import IMU
from placement.core.cache import resolve_cache_dir
from placement.core.io import atomic_write_arrays, content_hash
from placement.core.sites import SitePool
from placement.data.datasets import PoseDataset, Recording

#: the arrays an entry holds, recordings concatenated along frames
ARRAYS = ("orientation", "acceleration", "pose")


@functools.lru_cache(maxsize=1)
def code_version() -> str:
    """A hash of the source files that generate motion and synthesise IMUs: another version
    of them is another cache entry."""
    root = Path(__file__).resolve().parents[1]
    files = (
        sorted((root / "body").glob("*.py"))
        + [
            root / "data" / name
            for name in (
                "activities.py",
                "extended_activities.py",
                "generator.py",
                "synthetic.py",
                "datasets.py",
            )  # fmt: skip
        ]
        + [root / "core" / "sites.py"]
    )
    h = hashlib.sha1()
    for f in files:
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:12]


def pool_key(pool: SitePool) -> list:
    """What a pool synthesises: each site's name, joint, vertex and surface point."""
    return [[s.name, s.joint, s.vertex, list(s.surface) if s.surface else None] for s in pool]


def cached(
    name: str,
    params: dict[str, Any],
    pool: SitePool,
    make: Callable[[], PoseDataset],
) -> PoseDataset:
    """``make()``'s dataset, from the cache in force (:mod:`placement.runtime`) when an entry
    for ``params`` (JSON values) and ``pool`` exists, else made and stored there (a cache of
    ``""``: never cached)."""
    root = resolve_cache_dir(runtime.current().cache_dir)
    if root is None:
        return make()
    key = content_hash({"params": params, "pool": pool_key(pool), "code": code_version()})
    folder = root / "datasets" / name / key
    if folder.is_dir():
        got = _read(folder, pool, name)
        if got is not None:
            return got
    dataset = make()
    _write(dataset, folder, params)
    return dataset


def _write(dataset: PoseDataset, folder: Path, params: dict[str, Any]) -> None:
    recs = dataset.recordings
    index = [{"subject": r.subject, "activity": r.activity, "source": r.source,
              "fps": r.imu.fps, "frames": r.n_frames} for r in recs]  # fmt: skip
    arrays = {field: np.concatenate([getattr(r.imu, field) if field != "pose" else r.pose
                                     for r in recs]) for field in ARRAYS}  # fmt: skip
    # the index as a text array: one atomic folder of .npy files, read without pickle
    arrays["index"] = np.array(json.dumps({"params": params, "recordings": index}))
    atomic_write_arrays(folder, arrays)


def _read(folder: Path, pool: SitePool, name: str) -> PoseDataset | None:
    """The entry's dataset, memory-mapped, or ``None`` after removing a damaged entry."""
    try:
        index = json.loads(str(np.load(folder / "index.npy", allow_pickle=False)))["recordings"]
        arrays = {f: np.load(folder / f"{f}.npy", mmap_mode="r", allow_pickle=False)
                  for f in ARRAYS}  # fmt: skip
        total = sum(r["frames"] for r in index)
        if any(len(a) != total for a in arrays.values()):
            raise ValueError(f"the arrays do not hold the index's {total} frames")
        recs, start = [], 0
        for r in index:
            stop = start + r["frames"]
            imu = IMU(arrays["orientation"][start:stop], arrays["acceleration"][start:stop],
                      pool.names, r["fps"])  # fmt: skip
            recs.append(Recording(imu, arrays["pose"][start:stop], r["subject"], r["activity"],
                                  r["source"]))  # fmt: skip
            start = stop
        return PoseDataset(recs, pool, name)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        warnings.warn(
            f"cached dataset {folder} is damaged ({type(exc).__name__}); generating it again",
            RuntimeWarning,
            stacklevel=3,
        )
        shutil.rmtree(folder, ignore_errors=True)
        return None
