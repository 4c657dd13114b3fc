"""AMASS: a folder of SMPL-H ``.npz`` sequences, IMUs synthesised on SMPL bodies.

Layout: ``ROOT/<dataset>/<subject>/<sequence>.npz`` (ACCAD, CMU, BioMotionLab_NTroje,
TotalCapture, ...).  The top folder becomes each recording's ``source``, so placements can be
compared per dataset as the IMUOptimize paper does; the second folder is the subject.

Per file (docs/reference.md §1): ``poses`` (N, 156) axis-angle SMPL-H (the body is the first 66
numbers, SMPL joints 22/23 take SMPL-H's first finger joint of each hand, indices 22 and 37),
``trans`` (N, 3), ``betas`` (first 10 used), ``mocap_framerate`` or ``mocap_frame_rate``.
AMASS is z-up: roots and translations are rotated by ``[[1,0,0],[0,0,1],[0,-1,0]]`` to SMPL's y-up.
Sequences are resampled to 60 Hz (decimation for integer multiples, slerp otherwise); those of
12 frames or fewer are dropped.  Synthesised IMUs are cached on disk as memory-mappable ``.npy``
files; sequences synthesise in parallel worker processes with ``n_jobs``.
"""

from __future__ import annotations

import functools
import hashlib
import shutil
import warnings
import zipfile
from collections.abc import Iterable
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation
from tqdm.auto import tqdm

from placement import runtime
from placement.body.base import BodyModel
from placement.body.imu import IMU, synthesize
from placement.body.motion import Motion
from placement.core.cache import resolve_cache_dir
from placement.core.errors import CorruptFileError, InputError
from placement.core.io import atomic_write_arrays, content_hash
from placement.core.sites import SMPL_SITES, SitePool
from placement.data.datasets import PoseDataset, Recording

Z_UP_TO_Y_UP = np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]])
MIN_FRAMES = 12


def read_amass_file(path: str | Path) -> tuple[Motion, np.ndarray] | None:
    """One AMASS sequence as a y-up Motion at its own rate, plus its betas (10,).

    Returns ``None`` for files that hold no motion (e.g. ``shape.npz``).
    """
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            if not isinstance(z, np.lib.npyio.NpzFile):
                raise ValueError("a single array, not an .npz archive")
            if "poses" not in z.files:
                return None
            if "trans" not in z.files:
                raise InputError(f"{path}: AMASS file without 'trans' (root translation)")
            poses = np.asarray(z["poses"], dtype=np.float64)
            trans = np.asarray(z["trans"], dtype=np.float64)
            keys = ("mocap_framerate", "mocap_frame_rate")
            fps_key = next((k for k in keys if k in z.files), None)
            if fps_key is None:
                raise InputError(f"{path}: no mocap_framerate or mocap_frame_rate")
            fps = float(z[fps_key])
            betas = np.zeros(10)
            if "betas" in z.files:
                b = np.asarray(z["betas"], dtype=np.float64).ravel()[:10]
                betas[: len(b)] = b
    except InputError:
        raise
    except (ValueError, OSError, EOFError, zipfile.BadZipFile, KeyError) as exc:
        raise CorruptFileError(
            f"{path}: not a readable AMASS .npz ({type(exc).__name__}: {exc}); re-download or "
            f"re-extract it, or move it out of the AMASS folder"
        ) from None
    if poses.ndim != 2 or poses.shape[1] not in (72, 156, 165) or trans.shape != (len(poses), 3):
        raise InputError(
            f"{path}: poses must be (N, 156) or (N, 72) and trans (N, 3); "
            f"got {poses.shape} and {trans.shape}"
        )
    if poses.shape[1] == 72:
        aa = poses.reshape(-1, 24, 3)
    else:
        aa = np.concatenate([poses[:, :66], poses[:, 66:69], poses[:, 111:114]], 1)
        aa = aa.reshape(-1, 24, 3)
    if not (np.isfinite(aa).all() and np.isfinite(trans).all()):
        raise InputError(f"{path}: poses or trans hold NaN/inf")
    rot = Rotation.from_rotvec(aa.reshape(-1, 3)).as_matrix().reshape(-1, 24, 3, 3)
    rot[:, 0] = Z_UP_TO_Y_UP @ rot[:, 0]
    trans = trans @ Z_UP_TO_Y_UP.T
    rel = path.parts
    return Motion(
        rot, trans, fps, activity=path.stem, source=rel[-3] if len(rel) >= 3 else ""
    ), betas


def _cache_key(path: Path, body_id: str, pool: SitePool, smoothing: int) -> str:
    st = path.stat()
    payload = [
        str(path.resolve()),
        st.st_size,
        st.st_mtime_ns,
        body_id,
        pool.names,
        [s.vertex for s in pool],
        smoothing,
        CACHE_VERSION,
    ]
    return content_hash(payload, 20)


#: Cache entry version: 2 made entries folders of ``.npy`` files (memory-mappable); 3 resamples
#: other frame rates on splines instead of slerp and linear interpolation.
CACHE_VERSION = 3
_ENTRY_ARRAYS = ("ori", "acc", "pose", "fps")


def _read_entry(folder: Path, pool: SitePool, mmap: bool) -> tuple[IMU, np.ndarray] | None:
    """A cached synthesis (memory-mapped when ``mmap``), or ``None`` (after removing the
    entry) when it is unreadable."""
    mode = "r" if mmap else None
    try:
        z = {
            n: np.load(folder / f"{n}.npy", mmap_mode=mode, allow_pickle=False)
            for n in _ENTRY_ARRAYS
        }
        return IMU(z["ori"], z["acc"], pool.names, float(z["fps"])), z["pose"]
    except (ValueError, OSError, EOFError, KeyError) as exc:
        warnings.warn(
            f"cached AMASS synthesis {folder} is corrupt ({type(exc).__name__}); rebuilding it",
            stacklevel=3,
        )
        shutil.rmtree(folder, ignore_errors=True)
        return None


@functools.lru_cache(maxsize=2)
def _model_arrays(path: str, mtime_ns: int) -> dict[str, np.ndarray]:
    """An SMPL model file's arrays, loaded once per process (workers included): every
    sequence's body then shares one array set and one smplx model."""
    from placement.body.smpl import load_smpl_model

    return load_smpl_model(path)


def _synthesise_file(
    path: Path,
    arrays: dict | tuple[str, int] | None,
    fixed_body: BodyModel | None,
    vertices: str,
    pool: SitePool,
    smoothing: int,
    entry: Path | None,
) -> dict[str, np.ndarray] | bool | None:
    """Read and synthesise one sequence (in a worker process or here).

    ``arrays`` is the loaded SMPL model, or its (file, mtime) to load here once per process
    (so a worker is not sent 50 MB of model with every sequence).

    Returns ``None`` when the file holds no usable motion, ``True`` when the result was
    written to the cache ``entry`` (so no large arrays travel back from a worker), else the
    arrays themselves.
    """
    read = read_amass_file(path)
    if read is None:
        return None
    motion, betas = read
    if isinstance(arrays, tuple):
        arrays = _model_arrays(*arrays)
    motion = motion.resample(60.0)
    if motion.n_frames <= MIN_FRAMES:
        return None
    b: BodyModel
    if fixed_body is not None:
        b = fixed_body
    elif arrays is None:
        from placement.body.skeleton import Skeleton

        b = Skeleton()
    else:
        from placement.body.smpl import SMPLBody

        b = SMPLBody(arrays, betas, vertices=vertices)
    imu = synthesize(motion, b, pool, smoothing=smoothing)
    out = {
        "ori": imu.orientation,
        "acc": imu.acceleration,
        "pose": motion.rotations,
        "fps": np.asarray(imu.fps),
    }
    if entry is None:
        return out
    atomic_write_arrays(entry, out)
    return True


def _resolve_pool(pool, arrays) -> SitePool:
    """A pool name made concrete: ``vertices:N`` needs the SMPL model's arrays."""
    if not isinstance(pool, str):
        return pool
    name, _, count = pool.partition(":")
    if name == "vertices":
        if arrays is None:
            raise InputError(
                f"pool {pool!r} samples SMPL mesh vertices: give the SMPL model (body=PATH, "
                f"--body smpl:PATH)"
            )
        if not count.isdigit() or int(count) < 1:
            raise InputError(f"a vertex pool is 'vertices:N' with N >= 1; got {pool!r}")
        from placement.body.smpl import SMPLBody

        return SMPLBody(arrays).surface_pool(int(count))
    from placement.body.pools import pool_from_spec

    return pool_from_spec(pool)


def _sequence_files(root: Path, datasets, max_files: int | None) -> list[Path]:
    """The AMASS ``.npz`` files under ``root/<dataset>/...``, of the named sub-datasets."""
    files = sorted(root.glob("*/**/*.npz"))
    if datasets is not None:
        wanted = set(datasets)
        files = [f for f in files if f.relative_to(root).parts[0] in wanted]
    if max_files is not None:
        files = files[:max_files]
    if not files:
        raise FileNotFoundError(f"no AMASS .npz files under {root}/<dataset>/...")
    return files


def _recording(root: Path, path: Path, imu: IMU, pose: np.ndarray) -> Recording:
    """A sequence's recording: its sub-dataset and subject from its path under ``root``."""
    rel = path.relative_to(root).parts
    dataset, subject = rel[0], "/".join(rel[:2]) if len(rel) > 2 else rel[0]
    return Recording(imu, pose, subject, path.stem, dataset)


def _body_model(body):
    """``(body model, (model file, mtime), SMPL arrays)`` for ``body``: a BodyModel as is,
    an SMPL model file found and read, or ``None`` (the built-in skeleton)."""
    if isinstance(body, BodyModel):
        return body, None, None
    if body is None:
        return None, None, None
    from placement.body.smpl import find_model_file

    model_file = find_model_file(body)
    model_ref = (str(model_file), model_file.stat().st_mtime_ns)
    return None, model_ref, _model_arrays(*model_ref)


def _synthesised(out, entry: Path | None, pool: SitePool, mmap: bool):
    """A worker's result as ``(IMU, poses)``: read back from the cache entry it wrote
    (``True``), unpacked from its arrays, or ``None`` for a sequence it could not use."""
    if out is True:
        return _read_entry(entry, pool, mmap)
    if out is None:
        return None
    return IMU(out["ori"], out["acc"], pool.names, float(out["fps"])), out["pose"]


def _body_id(fixed_body: BodyModel | None, arrays) -> str:
    """What the cache keys name the body by: a body model's fingerprint, the skeleton, or a
    hash of the SMPL model's template."""
    if fixed_body is not None:
        return fixed_body.fingerprint
    if arrays is None:
        return "skeleton"
    template = np.ascontiguousarray(arrays["v_template"], dtype=np.float32)
    return hashlib.sha1(template.tobytes()).hexdigest()[:10]


def _synthesise_all(args: list[tuple], n_jobs: int):
    """:func:`_synthesise_file` over ``args``, in order: in worker processes (as they finish
    in order) or here."""
    if n_jobs != 1 and len(args) > 1:
        from joblib import Parallel, delayed

        return Parallel(n_jobs=n_jobs, backend="loky", return_as="generator")(
            delayed(_synthesise_file)(*a) for a in args
        )
    return (_synthesise_file(*a) for a in args)


def _cached(
    entries: list[Path | None], pool: SitePool, mmap: bool
) -> tuple[dict[int, tuple[IMU, np.ndarray] | None], list[int]]:
    """The sequences the cache already holds, by index, and the indices still to synthesise."""
    results: dict[int, tuple[IMU, np.ndarray] | None] = {}
    todo = []
    for i, entry in enumerate(entries):
        got = _read_entry(entry, pool, mmap) if entry is not None and entry.is_dir() else None
        if got is not None:
            results[i] = got
        else:
            todo.append(i)
    return results, todo


def amass_dataset(
    root: str | Path,
    body: str | Path | None = None,
    *,
    datasets: Iterable[str] | None = None,
    pool: SitePool | str = SMPL_SITES,
    smoothing: int = 1,
    vertices: str = "max_weight",
    max_files: int | None = None,
    cache_dir: str | Path | None = None,
    n_jobs: int = 1,
    mmap: bool = True,
) -> PoseDataset:
    """Load AMASS sequences and synthesise IMUs.

    Parameters
    ----------
    root : path
        The AMASS folder (holding one folder per dataset).
    body : path, BodyModel or None
        SMPL model file or folder (each sequence's betas shape it; see
        :func:`placement.body.smpl.load_smpl_model`), one :class:`BodyModel` for every
        sequence (betas ignored), or ``None`` for the built-in skeleton (betas ignored).
    datasets : iterable of str, optional
        Top folders to load (all by default).
    pool : SitePool or str
        Sites to synthesise: a pool, or a name: ``"joints"``, ``"surface:N"`` (the built-in
        skeleton's surface, ``body=None``) or ``"vertices:N"`` (N mesh vertices of the SMPL
        model, :meth:`placement.body.smpl.SMPLBody.surface_pool` on its neutral shape).
    smoothing : int
        The finite-difference half-width.
    vertices : str
        Mounting vertices (see :class:`placement.body.smpl.SMPLBody`).
    max_files : int, optional
        Stop after this many sequences (quick looks).
    cache_dir : path, optional
        Where synthesised IMUs are cached (``CACHE/amass``, one folder of ``.npy`` files per
        sequence); ``None``: the cache in force (:mod:`placement.runtime`: a run's
        ``compute.cache_dir``, else ``$IMUOPT_CACHE``), ``""`` disables it.
    n_jobs : int
        Worker processes synthesising sequences side by side (``-1``: one per core).  With
        the cache on, workers write their results there and send nothing large back.
    mmap : bool
        Memory-map cached sequences instead of reading them (only with the cache on), so a
        collection larger than RAM opens; the windows a surrogate trains on are still built
        in memory.
    """
    if isinstance(n_jobs, bool) or not isinstance(n_jobs, int) or n_jobs == 0 or n_jobs < -1:
        raise InputError(f"n_jobs must be a positive integer or -1; got {n_jobs!r}")
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"AMASS folder {root} does not exist")
    files = _sequence_files(root, datasets, max_files)
    fixed_body, model_ref, arrays = _body_model(body)
    pool = _resolve_pool(pool, arrays)
    cache_root = resolve_cache_dir(runtime.current().cache_dir if cache_dir is None else cache_dir)
    cache = cache_root / "amass" if cache_root is not None else None
    body_id = _body_id(fixed_body, arrays)
    entries: list[Path | None] = [
        cache / f"{_cache_key(path, body_id + vertices, pool, smoothing)}" if cache else None
        for path in files
    ]
    results, todo = _cached(entries, pool, mmap)
    # workers load the model file themselves, once each, rather than receive it per sequence
    model = model_ref if arrays is not None and n_jobs != 1 else arrays
    args = [(files[i], model, fixed_body, vertices, pool, smoothing, entries[i]) for i in todo]
    bar = tqdm(total=len(files), initial=len(files) - len(todo), desc="AMASS",
               disable=not runtime.bars())  # fmt: skip
    for i, out in zip(todo, _synthesise_all(args, n_jobs)):
        bar.update(1)
        results[i] = _synthesised(out, entries[i], pool, mmap)
    bar.close()
    recs = [_recording(root, path, *results[i]) for i, path in enumerate(files) if results.get(i)]
    if not recs:
        raise InputError(f"no usable AMASS sequence under {root} (all shorter than "
                         f"{MIN_FRAMES + 1} frames at 60 Hz, or without poses)")  # fmt: skip
    return PoseDataset(recs, pool, "amass")
