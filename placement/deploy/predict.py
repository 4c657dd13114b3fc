"""Poses from a calibrated recording: features as the model was trained on, windows over the
whole recording, and SMPL pose parameters in AMASS's layout."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from placement.core.sites import Site, SitePool
from placement.deploy.bundle import Bundle

Runner = Callable[[np.ndarray], np.ndarray]


def site_pool(bundle: Bundle) -> SitePool:
    """The bundle's sites as a pool (their joints, vertices and skin points)."""
    return SitePool(
        Site(
            m["site"],
            m["joint"],
            m["vertex"],
            tuple(m["surface"]) if m["surface"] is not None else None,
        )  # fmt: skip
        for m in bundle.mounting
    )


def rest_orientations(bundle: Bundle, pose: str = "tpose") -> np.ndarray:
    """Each site's sensor orientation in a calibration pose (the rest T-pose, or ``"npose"``),
    (S, 3, 3): what a calibration aligns the real sensors to."""
    from placement.body.imu import synthesize
    from placement.body.motion import Motion
    from placement.body.skeleton import Skeleton
    from placement.deploy.calibration import pose_rotations

    rest = Motion(np.tile(pose_rotations(pose), (3, 1, 1, 1)), np.zeros((3, 3)), bundle.fps)
    return synthesize(rest, Skeleton(), site_pool(bundle)).orientation[0].astype(np.float64)


def features(bundle: Bundle, orientation: np.ndarray, acceleration: np.ndarray) -> np.ndarray:
    """Model inputs (T, S*12) from model-frame orientation (T, S, 3, 3) and acceleration
    (T, S, 3), with the bundle's normalization."""
    from placement.body.imu import imu_features

    root = bundle.sites.index("pelvis") if bundle.normalization == "root_relative" else None
    x = imu_features(orientation, acceleration, normalization=bundle.normalization, root=root)
    return x.flatten(-2).numpy()


def torch_runner(bundle: Bundle) -> Runner:
    return lambda x: bundle.predict(x).numpy()


def onnx_runner(
    path: str | Path, threads: int | None = None, bundle: Bundle | None = None
) -> Runner:
    """ONNX Runtime on an exported model (``threads``: its intra-op threads; default all).
    Given the ``bundle`` it will feed, a file that is no model, or another bundle's export,
    is refused first (:func:`~placement.deploy.export.check_onnx`)."""
    from placement.deploy.export import INPUT, check_onnx, onnx_session

    if bundle is not None:
        check_onnx(path, bundle)

    session = onnx_session(path, threads=threads)
    return lambda x: session.run(None, {INPUT: np.ascontiguousarray(x, dtype=np.float32)})[0]


def predict_frames(bundle: Bundle, x: np.ndarray, run: Runner | None = None) -> np.ndarray:
    """Local joint rotations (T, 24, 3, 3) for features (T, S*12): windows of the bundle's
    length every half window, each frame taken from the window it is most central in (the
    bidirectional models see context on both sides there), or, for a causal bundle, the one
    it is latest in (the most past context)."""
    run = run or torch_runner(bundle)
    t, w = len(x), bundle.window
    if t <= w:
        return run(x[None])[0]
    step = max(1, w // 2)
    starts = list(range(0, t - w + 1, step))
    if starts[-1] != t - w:
        starts.append(t - w)
    out = np.empty((t, 24, 3, 3), dtype=np.float32)
    best = np.full(t, np.inf)
    windows = np.stack([x[s : s + w] for s in starts])
    pred = np.concatenate([run(windows[i : i + 64]) for i in range(0, len(windows), 64)])
    for s, p in zip(starts, pred):
        frames = np.arange(s, s + w)
        off = (s + w - 1) - frames if bundle.causal else np.abs(frames - (s + (w - 1) / 2))
        take = off < best[frames]
        out[frames[take]] = p[take]
        best[frames[take]] = off[take]
    return out


def to_amass(rotations: np.ndarray, fps: float) -> dict[str, np.ndarray]:
    """SMPL pose parameters in AMASS's npz layout: ``poses`` (T, 72) axis-angle, ``trans``
    (T, 3) (zeros: IMUs alone do not give the root's position here), ``betas`` (10,),
    ``mocap_framerate``, ``gender``."""
    t = len(rotations)
    aa = Rotation.from_matrix(rotations.reshape(-1, 3, 3).astype(np.float64)).as_rotvec()
    return {
        "poses": aa.reshape(t, 72).astype(np.float32),
        "trans": np.zeros((t, 3), dtype=np.float32),
        "betas": np.zeros(10, dtype=np.float32),
        "mocap_framerate": np.array(fps),
        "gender": np.array("neutral"),
    }
