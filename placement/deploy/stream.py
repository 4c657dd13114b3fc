"""Poses as readings arrive: resampled to the model's rate, buffered, with a stated latency.

``PoseStream(bundle, calibration)`` takes ``push(timestamp, readings)`` calls, one per sample
of any sensor or of all at once, at whatever times they come.  The model's clock ticks every
``1 / bundle.fps`` seconds from the first push; a tick's frame is made once every sensor has
a sample at or after it, of every sensor's reading interpolated to that instant (slerp,
linear), and a sensor that has sent nothing for ``stale_s`` reads zeros, the absent-site
convention the models are trained with.  The
bidirectional models need frames after the one they pose: the pose of frame ``t`` comes once
frame ``t + latency`` has, from the window of the bundle's length ending there.  A causal
bundle (``imuopt train --causal``) needs none, so its default latency is 0.

When the recording ends, :meth:`PoseStream.flush` poses the frames still waiting for their
latency, from the window ending at the newest frame.

``hop`` trades latency for throughput: the model runs once every ``hop`` frames and poses the
``hop`` frames that became ready, so a pose waits ``latency`` to ``latency + hop - 1`` frames
and the poses per second a core can make grow about ``hop``-fold (docs/performance.md).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from placement.body.sensor_errors import GRAVITY
from placement.core.errors import InputError
from placement.deploy.bundle import Bundle
from placement.deploy.calibration import Calibration
from placement.deploy.predict import Runner, features, torch_runner
from placement.deploy.recording import Conventions, Recording, quat_rotations


class PoseStream:
    """Streaming inference of a bundle's model.

    Parameters
    ----------
    bundle : Bundle
    calibration : Calibration
    latency : int, optional
        Frames after a frame before it is posed (default: half the window, 0 for a causal
        bundle).  0 poses each frame at once, from past frames only (the bidirectional models
        then see no future).
    hop : int
        Frames posed per model run (1: every frame as soon as its latency has passed).
        ``latency + hop`` must fit in the window.
    conventions : Conventions
        What the pushed numbers mean (as for recordings).
    runner : callable, optional
        Features (B, T, S*12) to rotations; PyTorch by default (``predict.onnx_runner`` for
        ONNX Runtime).
    stale_s : float
        A sensor silent this long reads as absent (zeros).
    """

    def __init__(
        self,
        bundle: Bundle,
        calibration: Calibration,
        *,
        latency: int | None = None,
        hop: int = 1,
        conventions: Conventions = Conventions(),
        runner: Runner | None = None,
        stale_s: float = 0.25,
    ):
        calibration.check_bundle(bundle)
        w = bundle.window
        if latency is None:
            latency = 0 if bundle.causal else w // 2
        self.latency, self.hop = int(latency), int(hop)
        if self.hop < 1 or not 0 <= self.latency <= w - self.hop:
            raise InputError(
                f"latency {latency} and hop {hop} do not fit the {w}-frame window: give a hop "
                f"of 1 or more and a latency of 0 .. {w} - hop"
            )
        self.bundle, self.calibration, self.conv = bundle, calibration, conventions
        self.run = runner or torch_runner(bundle)
        self.stale_s = stale_s
        self.dt = 1.0 / bundle.fps
        self._last: dict[str, tuple[float, Rotation, np.ndarray]] = {}
        # each sensor's samples from just before the oldest tick not made yet: a tick reads
        # the two around it, however many samples of a fast sensor came since
        self._history: dict[str, deque[tuple[float, Rotation, np.ndarray]]] = {}
        self._frames: deque[np.ndarray] = deque(maxlen=w)
        self._t0: float | None = None
        self._ticks = 0
        self.frames_made = 0
        self.frames_posed = 0

    @property
    def latency_s(self) -> float:
        """The longest a pose waits, in seconds: ``latency + hop - 1`` frames after the posed
        one, at the model's rate."""
        return (self.latency + self.hop - 1) * self.dt

    def push(self, timestamp: float, readings: Mapping[str, Any]) -> list[tuple[float, np.ndarray]]:
        """Add samples: ``readings`` maps a site to ``(quaternion, acceleration)`` in the
        stream's conventions.  Returns ``(time, rotations (24, 3, 3))`` for every frame that
        became ready, oldest first."""
        unknown = sorted(set(readings) - set(self.bundle.sites))
        if unknown:
            raise InputError(f"readings for {unknown}: the bundle's sites are {self.bundle.sites}")
        out = []
        if self._t0 is None:
            self._t0 = float(timestamp)
        for name, (quat, acc) in readings.items():
            self._store(name, float(timestamp), np.asarray(quat, float), np.asarray(acc, float))
        now = float(timestamp)
        while self._ready(self._t0 + self._ticks * self.dt, now):
            out += self._tick(self._t0 + self._ticks * self.dt)
            self._ticks += 1  # ticks counted, not summed: no drift over a long session
        self._forget(self._t0 + self._ticks * self.dt)
        return out

    def flush(self) -> list[tuple[float, np.ndarray]]:
        """The poses of the frames made but still waiting for their latency (the last
        ``latency`` frames, and those a hop holds back), from the window ending at the newest
        frame: call it when the recording ends.  ``(time, rotations (24, 3, 3))``, oldest
        first; nothing when every frame made is posed."""
        pending = self.frames_made - self.frames_posed
        if pending <= 0:
            return []
        window = self.run(np.stack(self._frames)[None])[0]
        newest = self._t0 + (self._ticks - 1) * self.dt
        self.frames_posed = self.frames_made
        return [(newest - b * self.dt, window[-1 - b]) for b in range(pending - 1, -1, -1)]

    def reset_heading(self) -> float:
        """Turn the calibration's heading so that the subject, standing still and facing
        forward now, faces forward (:func:`~placement.deploy.calibration.reset_heading` on
        each sensor's latest reading); the mountings are kept.  Returns the turn, degrees."""
        from placement.deploy.calibration import reset_heading
        from placement.deploy.predict import rest_orientations

        sites = self.bundle.sites
        missing = [n for n in sites if n not in self._last]
        if missing:
            raise InputError(f"no reading yet from {missing}: push one before a heading reset")
        ori = np.stack([self._last[n][1].as_matrix() for n in sites])[None]
        acc = np.stack([self._global_acc(*self._last[n][1:]) for n in sites])[None]
        rec = Recording(tuple(sites), self.bundle.fps, ori, acc, [])
        joints = [m["joint"] for m in self.bundle.mounting]
        rest = rest_orientations(self.bundle)
        self.calibration, turned = reset_heading(self.calibration, rec, rest, joints)
        return turned

    def _ready(self, tick: float, now: float) -> bool:
        """Whether frame ``tick`` can be made: every sensor has a sample at or after it, or
        has been silent long enough to count as absent."""
        if tick > now + 1e-9:
            return False
        for name in self.bundle.sites:
            last = self._last.get(name)
            if last is not None and last[0] >= tick - 1e-9:
                continue
            if last is not None and now - last[0] <= self.stale_s:
                return False  # it is late, not gone: wait for it
            if last is None and now - self._t0 <= self.stale_s:
                return False
        return True

    def _store(self, name: str, t: float, quat: np.ndarray, acc: np.ndarray) -> None:
        if name in self._last and t <= self._last[name][0]:
            raise InputError(f"sensor {name}: timestamp {t} is not after its previous one")
        # kept as read (in m/s^2): a tick interpolates the readings, then turns them into
        # the global frame, in the order offline recordings are read (read_recording)
        acc = acc * (GRAVITY if self.conv.acc_units == "g" else 1.0)
        rot = quat_rotations(quat / np.linalg.norm(quat), self.conv.quat_order)
        self._last[name] = (t, rot, acc)
        self._history.setdefault(name, deque()).append((t, rot, acc))

    def _forget(self, tick: float) -> None:
        """Drop the samples no tick from ``tick`` on can read: keep the last one at or before
        it (the interpolation's left end), and every later one."""
        for samples in self._history.values():
            while len(samples) > 1 and samples[1][0] <= tick + 1e-9:
                samples.popleft()

    def _reading(self, name: str, t: float) -> tuple[np.ndarray, np.ndarray] | None:
        """The sensor's reading at ``t``: interpolated between its samples on either side
        (slerp, linear), held from the nearest one at the ends, ``None`` when it is stale."""
        samples = self._history.get(name)
        if not samples or t - samples[-1][0] > self.stale_s:
            return None
        after = next((i for i, s in enumerate(samples) if s[0] >= t - 1e-12), None)
        if after is None or after == 0:
            ref = samples[-1] if after is None else samples[0]
            return ref[1].as_matrix(), self._global_acc(ref[1], ref[2])
        (t0, r0, a0), (t1, r1, a1) = samples[after - 1], samples[after]
        f = (t - t0) / (t1 - t0)
        rot = Slerp([t0, t1], Rotation.concatenate([r0, r1]))([t])[0]
        return rot.as_matrix(), self._global_acc(rot, (1 - f) * a0 + f * a1)

    def _global_acc(self, rot: Rotation, acc: np.ndarray) -> np.ndarray:
        """A reading's free acceleration in the global frame, m/s^2."""
        if self.conv.acc_frame == "sensor":
            acc = rot.apply(acc)
        if self.conv.gravity == "included":
            acc = acc - GRAVITY * self.conv.up_vector
        return acc

    def _tick(self, t: float) -> list[tuple[float, np.ndarray]]:
        sites = self.bundle.sites
        ori = np.zeros((1, len(sites), 3, 3))
        acc = np.zeros((1, len(sites), 3))
        present = np.zeros(len(sites), dtype=bool)
        for j, name in enumerate(sites):
            got = self._reading(name, t)
            if got is not None:
                ori[0, j], acc[0, j], present[j] = got[0], got[1], True
        rec = Recording(tuple(sites), self.bundle.fps, ori, acc, [])
        o, a = self.calibration.apply(rec)
        x = features(self.bundle, o, a)[0]
        x = x.reshape(len(sites), -1) * present[:, None]  # absent sites read zeros
        self._frames.append(x.reshape(-1))
        self.frames_made += 1
        ready = self.frames_made - self.latency  # frames whose latency has passed
        if ready <= 0 or ready % self.hop:
            return []
        self.frames_posed = ready
        window = self.run(np.stack(self._frames)[None])[0]
        # the hop newest ready frames, oldest first: each ``latency`` or more from the end
        back = range(self.latency + self.hop - 1, self.latency - 1, -1)
        return [(t - b * self.dt, window[-1 - b]) for b in back]
