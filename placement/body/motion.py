"""Motion: one sequence of SMPL-topology poses, validated on construction."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation, RotationSpline

from placement.body.mirror import JOINT_MIRROR, mirror_rotations, mirror_vectors
from placement.body.rotations import check_rotation_matrices
from placement.core.sites import N_JOINTS

#: All synthesis and learning runs at this rate (the anchors' convention, docs/reference.md §2).
TARGET_FPS = 60.0


@dataclass(frozen=True, eq=False)
class Motion:
    """One motion sequence.

    Parameters
    ----------
    rotations : ndarray, shape (T, 24, 3, 3)
        Local joint rotations (joint 0 is the root's global orientation), y-up frame.
    translation : ndarray, shape (T, 3)
        Root (pelvis) position in metres.
    fps : float
        Frames per second.
    subject, activity, source : str
        Labels used for splits and per-activity reports.
    meta : dict
        Free-form extra information (e.g. generator parameters).

    Raises
    ------
    ValueError
        When a shape is wrong, a value is not finite, or a matrix is not a rotation.
    """

    rotations: np.ndarray
    translation: np.ndarray
    fps: float
    subject: str = "unknown"
    activity: str = "unknown"
    source: str = "unknown"
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        rot = np.asarray(self.rotations, dtype=np.float32)
        trans = np.asarray(self.translation, dtype=np.float64)
        if rot.ndim != 4 or rot.shape[1:] != (N_JOINTS, 3, 3):
            raise ValueError(
                f"Motion.rotations must have shape (T, 24, 3, 3) (local joint rotation "
                f"matrices); got {rot.shape}. Convert axis-angle (T, 72) with "
                f"scipy.spatial.transform.Rotation.from_rotvec(x.reshape(-1, 3)).as_matrix()."
            )
        if trans.shape != (rot.shape[0], 3):
            raise ValueError(
                f"Motion.translation must have shape (T, 3) with T={rot.shape[0]} matching "
                f"rotations; got {trans.shape}"
            )
        if rot.shape[0] < 2:
            raise ValueError("a Motion needs at least 2 frames")
        if not np.isfinite(self.fps) or self.fps <= 0:
            raise ValueError(f"Motion.fps must be a positive number; got {self.fps}")
        for name, arr in (("rotations", rot), ("translation", trans)):
            bad = ~np.isfinite(arr)
            if bad.any():
                frames = np.unique(np.nonzero(bad)[0])
                raise ValueError(
                    f"Motion.{name} holds {int(bad.sum())} NaN/inf values (first frames: "
                    f"{frames[:5].tolist()}); fill or trim them before building a Motion"
                )
        check_rotation_matrices(rot, "Motion.rotations", ("frame", "joint"))
        object.__setattr__(self, "rotations", rot)
        object.__setattr__(self, "translation", trans)
        object.__setattr__(self, "fps", float(self.fps))

    @property
    def n_frames(self) -> int:
        return self.rotations.shape[0]

    @property
    def duration(self) -> float:
        """Length in seconds."""
        return self.n_frames / self.fps

    def resample(self, fps: float = TARGET_FPS) -> Motion:
        """Resample to ``fps``.

        Integer-multiple rates are decimated (every n-th frame, as the anchors do at 120 Hz);
        other rates are interpolated twice differentiably (:func:`interpolate_rotations`,
        :func:`interpolate_positions`).
        """
        if abs(self.fps - fps) < 1e-6:
            return self
        ratio = self.fps / fps
        if abs(ratio - round(ratio)) < 1e-6 and round(ratio) >= 1:
            step = int(round(ratio))
            return self._replace(self.rotations[::step], self.translation[::step], fps)
        return self._replace(*self._sample(1.0 / fps), fps)

    def _sample(self, step: float) -> tuple[np.ndarray, np.ndarray]:
        """Rotations and translation every ``step`` seconds of the original timeline."""
        t_src = np.arange(self.n_frames) / self.fps
        t_new = np.arange(0.0, t_src[-1] + 1e-9, step)
        rot = np.empty((len(t_new), N_JOINTS, 3, 3), dtype=np.float32)
        for j in range(N_JOINTS):
            r = Rotation.from_matrix(self.rotations[:, j])
            rot[:, j] = interpolate_rotations(t_src, r, t_new).as_matrix()
        return rot, interpolate_positions(t_src, self.translation, t_new)

    def retimed(self, speed: float) -> Motion:
        """The same movement performed ``speed`` times as fast (``speed > 1`` is quicker),
        at the same frame rate: poses are re-sampled (twice differentiably) along the original
        timeline."""
        if not np.isfinite(speed) or speed <= 0:
            raise ValueError(f"speed must be a positive factor; got {speed}")
        if abs(speed - 1.0) < 1e-9:
            return self
        if (self.n_frames - 1) / speed < 1:
            raise ValueError(f"a {self.duration:.2f} s motion sped up {speed}x has < 2 frames")
        out = self._replace(*self._sample(speed / self.fps), self.fps)
        out.meta["speed"] = self.meta.get("speed", 1.0) * speed
        return out

    def mirrored(self) -> Motion:
        """The motion reflected in the sagittal plane: left and right swap
        (:mod:`placement.body.mirror`); labels are kept and ``meta["mirrored"]`` toggles."""

        out = self._replace(
            mirror_rotations(self.rotations, JOINT_MIRROR, axis=1),
            mirror_vectors(self.translation),
            self.fps,
        )
        out.meta["mirrored"] = not self.meta.get("mirrored", False)
        return out

    def _replace(self, rot: np.ndarray, trans: np.ndarray, fps: float) -> Motion:
        # decimated or slerped rotations of a checked Motion are rotations: skip re-checking
        # them (the check measured a third of reading an AMASS file)
        out = object.__new__(Motion)
        fields = {
            "rotations": np.asarray(rot, dtype=np.float32),
            "translation": np.asarray(trans, dtype=np.float64),
            "fps": float(fps),
            "subject": self.subject,
            "activity": self.activity,
            "source": self.source,
            "meta": dict(self.meta),
        }
        for name, value in fields.items():
            object.__setattr__(out, name, value)
        return out


# Why splines and not slerp / linear interpolation: a piecewise-linear path has no second
# derivative, so the synthesised acceleration of a 30 Hz clip upsampled to 60 Hz alternates
# between 0 (between source frames) and twice the true value (at them) -- measured on the
# 30 Hz DeepMimic training clip ``run``: 60 % of its acceleration power above 12 Hz, against
# 35 % with splines (docs/sim-to-real.md).
def interpolate_rotations(
    times: np.ndarray, rotations: Rotation, new_times: np.ndarray
) -> Rotation:
    """Rotations at ``new_times`` on a C2 spline through ``rotations`` (scipy's RotationSpline:
    continuous angular velocity and acceleration).

    Parameters
    ----------
    times : ndarray, shape (T,)
        Strictly increasing sample times, seconds.
    rotations : Rotation, length T
    new_times : ndarray, shape (N,)
        Within ``[times[0], times[-1]]`` (rounding past the end is clipped).
    """
    return RotationSpline(times, rotations)(np.clip(new_times, times[0], times[-1]))


def interpolate_positions(
    times: np.ndarray, values: np.ndarray, new_times: np.ndarray
) -> np.ndarray:
    """``values`` (shape (T, ...)) at ``new_times`` on a cubic spline along time (not-a-knot:
    exact for polynomials up to degree 3, so a constant acceleration stays constant)."""
    return CubicSpline(times, values, axis=0)(np.clip(new_times, times[0], times[-1]))
