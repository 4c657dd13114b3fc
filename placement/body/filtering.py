"""Low-pass filtering of captured motion, and how much of its acceleration lies above a cutoff.

Synthesised acceleration is a second difference of positions, so measurement noise in
captured motion grows with the square of the frame rate: marker jitter of a millimetre at
100 Hz becomes metres per second squared.  Human movement's acceleration lies mostly below
10 Hz (docs/howto/bvh.md gives the measurement behind the defaults), so a zero-phase
low-pass before synthesis removes the noise and keeps the movement.

The filter is scipy's Butterworth run forwards and backwards (``sosfiltfilt``): no delay, and
the magnitude response is the square of the single pass's (``order`` 2 gives a fourth-order
roll-off, -6 dB at the cutoff).  Rotations are filtered as unit quaternions made continuous in
sign along time, then renormalised, the usual approximation for the small frame-to-frame
steps of motion capture; renormalising keeps every filtered value a rotation.

:func:`captured` applies the policy the file sources share (``lowpass_hz="auto"``: filter a
capture only when most of its acceleration lies above :data:`CUTOFF_HZ`, which the built-in
activities never reach: at most 0.3 of it, a jog's footfalls) and records what it found in
the motion's ``meta``.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import butter, sosfiltfilt
from scipy.spatial.transform import Rotation

from placement.body.motion import Motion
from placement.core.errors import InputError
from placement.core.sites import N_JOINTS

#: the cutoff of ``lowpass_hz="auto"``, Hz: measured with experiments/lowpass_cutoff.py
CUTOFF_HZ = 10.0
#: a capture whose acceleration has more than this share of its power above CUTOFF_HZ is noise
NOISY_SHARE = 0.5

Lowpass = float | str | None


def _filtered(values: np.ndarray, fps: float, cutoff_hz: float, order: int) -> np.ndarray:
    """``values`` (T, ...) low-passed along time."""
    sos = butter(order, cutoff_hz, btype="low", fs=fps, output="sos")
    pad = min(3 * (2 * len(sos) + 1), values.shape[0] - 1)
    return np.ascontiguousarray(sosfiltfilt(sos, values, axis=0, padlen=pad))


def continuous_quaternions(rotations: np.ndarray) -> np.ndarray:
    """(T, J, 4) quaternions of (T, J, 3, 3) rotations, each joint's sign flipped where needed
    so that neighbouring frames lie in the same hemisphere (q and -q are one rotation)."""
    t, j = rotations.shape[:2]
    quat = Rotation.from_matrix(rotations.reshape(-1, 3, 3)).as_quat().reshape(t, j, 4)
    flips = np.einsum("tjc,tjc->tj", quat[1:], quat[:-1]) < 0
    signs = np.concatenate([np.ones((1, j)), np.where(np.cumsum(flips, 0) % 2, -1.0, 1.0)])
    return quat * signs[..., None]


def lowpass(motion: Motion, cutoff_hz: float, order: int = 2) -> Motion:
    """``motion`` with its joint rotations and root translation low-passed at ``cutoff_hz``.

    Parameters
    ----------
    motion : Motion
    cutoff_hz : float
        Cutoff frequency, Hz (> 0).  At or above the motion's Nyquist rate (``fps / 2``)
        there is nothing to remove and the motion is returned as it is.
    order : int
        Butterworth order of one pass (the zero-phase filter doubles it).

    Returns
    -------
    Motion
        Same frames, rate and labels; ``meta["lowpass_hz"]`` records the cutoff.
    """
    if not np.isfinite(cutoff_hz) or cutoff_hz <= 0:
        raise ValueError(f"cutoff_hz must be a positive number of Hz; got {cutoff_hz!r}")
    if cutoff_hz >= motion.fps / 2 or motion.n_frames < 4:
        return motion
    quat = _filtered(continuous_quaternions(motion.rotations), motion.fps, cutoff_hz, order)
    rot = Rotation.from_quat(quat.reshape(-1, 4)).as_matrix().reshape(-1, N_JOINTS, 3, 3)
    trans = _filtered(motion.translation, motion.fps, cutoff_hz, order)
    out = motion._replace(rot, trans, motion.fps)
    out.meta["lowpass_hz"] = float(cutoff_hz)
    return out


def high_frequency_share(acceleration: np.ndarray, fps: float, cutoff_hz: float) -> float:
    """Share of the power of ``acceleration`` (T, S, 3), mean removed, above ``cutoff_hz``.

    Returns 0.0 for a signal without power (a still body) or a cutoff at or above Nyquist.
    """
    acc = np.asarray(acceleration, dtype=np.float64)
    power = np.abs(np.fft.rfft(acc - acc.mean(0), axis=0)) ** 2
    freq = np.fft.rfftfreq(acc.shape[0], 1.0 / fps)
    total = power.sum()
    return float(power[freq > cutoff_hz].sum() / total) if total > 0 else 0.0


def capture_noise(motion: Motion, body) -> float:
    """Share of the power of the acceleration synthesised at all 24 joints of ``body``, at the
    motion's own frame rate, above :data:`CUTOFF_HZ`: near 0 for clean human motion (at most
    0.3, a jog's footfalls, among the built-in activities), near 1 for a capture whose jitter
    the second difference has amplified."""
    from placement.body.imu import synthesize

    if motion.n_frames < 8 or CUTOFF_HZ >= motion.fps / 2:
        return 0.0
    imu = synthesize(motion, body, fps=motion.fps)
    return high_frequency_share(imu.acceleration, motion.fps, CUTOFF_HZ)


def check_lowpass(lowpass_hz: Lowpass) -> None:
    """Refuse a ``lowpass_hz`` that is not ``"auto"``, ``"none"``, ``None`` or a positive
    number."""
    if lowpass_hz is None or lowpass_hz in ("auto", "none"):
        return
    if (
        isinstance(lowpass_hz, bool)
        or not isinstance(lowpass_hz, (int, float))
        or not (np.isfinite(lowpass_hz) and lowpass_hz > 0)
    ):
        raise InputError(
            f'lowpass_hz must be "auto", a cutoff in Hz (> 0) or "none"; got {lowpass_hz!r}'
        )


def captured(motion: Motion, lowpass_hz: Lowpass, body, label: str = "") -> Motion:
    """A file's motion made ready for synthesis under the ``lowpass_hz`` policy.

    Parameters
    ----------
    motion : Motion
        At the file's own frame rate.
    lowpass_hz : "auto", float, "none" or None
        ``"auto"``: low-pass at :data:`CUTOFF_HZ` when :func:`capture_noise` exceeds
        :data:`NOISY_SHARE`; a number: always at that cutoff; ``"none"`` or ``None``: never.
    body : BodyModel
        The subject's body, for the noise measure.
    label : str
        What the notes call the motion (a file's name; default: its activity).

    Returns
    -------
    Motion
        ``meta["noise_share"]`` holds :func:`capture_noise` (measured unless a cutoff was
        given and applied); ``meta["lowpass_hz"]`` the cutoff applied, if any.
    """
    check_lowpass(lowpass_hz)
    if lowpass_hz not in (None, "auto", "none"):  # a cutoff given: no measurement needed
        out = lowpass(motion, float(lowpass_hz))
    else:  # the noise measured, for "auto" and for the notes
        share = capture_noise(motion, body)
        if lowpass_hz == "auto" and share > NOISY_SHARE:
            out = lowpass(motion, CUTOFF_HZ)
        else:  # a copy, so that the caller's motion keeps its meta
            out = motion._replace(motion.rotations, motion.translation, motion.fps)
        out.meta["noise_share"] = share
    out.meta["label"] = label or motion.activity
    return out


def capture_notes(motions: list[Motion]) -> list[str]:
    """What :func:`captured` did, for a dataset's notes: the files it low-passed and those it
    found noisy but was told not to filter, by their labels."""
    notes = []
    done: dict[float, list[str]] = {}
    for m in motions:
        if "lowpass_hz" in m.meta:
            done.setdefault(m.meta["lowpass_hz"], []).append(m.meta["label"])
    for cutoff, names in done.items():
        notes.append(f"low-passed at {cutoff:g} Hz: {', '.join(names)}")
    unfiltered = [m for m in motions if "lowpass_hz" not in m.meta]
    noisy = [f"{m.meta['label']} ({m.meta['noise_share']:.0%})" for m in unfiltered
             if m.meta.get("noise_share", 0.0) > NOISY_SHARE]  # fmt: skip
    if noisy:
        notes.append(
            f"noisy for its frame rate (share of acceleration power above {CUTOFF_HZ:g} Hz): "
            f'{", ".join(noisy)}; set data.params.lowpass_hz = {CUTOFF_HZ:g} (or "auto")'
        )
    return notes
