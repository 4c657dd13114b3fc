"""Motion the 13 parametric activities lack: flight, spins, floor work, free motion, transitions.

The built-in activities are upright, periodic and short; real motion capture (the DeepMimic
clips, AMASS) also has jumps with a flight phase, fast turns, lying, crawling, getting up and
rolling, aperiodic movement and transitions between activities.  Each generator here writes
the same :class:`~placement.data.activities.Pose` curves as the activities do, with the same
guarantees: every curve is infinitely differentiable in time except the free motion's latent
trajectories (cubic splines: twice continuously differentiable), and every joint angle is kept
inside its range of motion (:func:`placement.body.rom.soft_limit`, applied by the generator).

- ``jump``: repeated vertical (or broad, or half-turn) jumps.  The root's vertical acceleration
  is ``g (B(phase) / mean(B) - 1)`` with ``B`` a von Mises bump at each stance: it is ``-g`` to
  1 % in mid-flight (ballistic), pushes up in stance, and integrates exactly (its Fourier
  series) to a periodic height.
- ``spin``: fast turns of 180 to 360 degrees (logistic steps of heading) while stepping.
- ``lie``, ``crawl``, ``get_up``, ``roll``: non-upright roots (pitched face up or down, rolled
  about the body's long axis); the lowest point of the whole body, not the feet, touches the
  floor.
- ``free``: joint-space trajectories sampled from a low-dimensional coordination model (the
  principal components of the activities' joint angles), so joints move together as in the
  activities but without their periodic scripts, on a wandering path.
- ``transitions``: two or three activities in a row, blended over 0.5 to 1 s by a smooth
  partition of unity.

Apart from these, ``explore`` (:data:`EXPLORATION_ACTIVITIES`, not in the ``"all"`` set) is a
range-of-motion exploration: every joint angle wanders independently over most of its range
(cubic-spline paths through a tanh of Gaussian knots), with the root tilted and turned, so a
network sees joint configurations no scripted activity makes.  It trades coordination for
coverage: the motion is not a human's, the local-from-global mapping a surrogate must learn is.
``free_clips`` (also outside ``"all"``) is ``free`` with a coordination model fitted to the
activities and the DeepMimic *training* clips together (half the weight each, the clips
mirrored; never the held-out ones), so joints move together as in real motion capture too.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.special import ive

from placement.body.rom import JOINT_LIMITS
from placement.data.activities import _SIDES, ACTIVITIES, Pose, Trial, _bump, _s

GRAVITY = 9.81  # m/s^2


def _step(t: np.ndarray, centre: float, width: float) -> np.ndarray:
    """Logistic step from 0 to 1 around ``centre`` (seconds), ``width`` its time scale."""
    return 0.5 * (1.0 + np.tanh((t - centre) / (2.0 * width)))


def _duration(t: np.ndarray) -> float:
    """The trial's length in seconds, the same at every frame rate."""
    return float(round(t[-1] + (t[1] - t[0]), 6))


def ballistic_height(phase: np.ndarray, omega: float, k: float = 4.0, terms: int = 40):
    """Height (m) of a periodic jump whose vertical acceleration is ``g (B / mean(B) - 1)``.

    ``B = exp(k cos(phase))`` is the stance push; ``omega`` the jump rate (rad/s).  The Fourier
    series ``e^{k cos x} = I0(k) + 2 sum I_n(k) cos(n x)`` integrates twice in closed form; the
    height is 0 at mid-stance (phase 0) and peaks in mid-flight.
    """
    n = np.arange(1, terms + 1)
    ratio = ive(n, k) / ive(0, k)  # I_n(k) / I_0(k), overflow-free
    coef = 2.0 * GRAVITY * ratio / (n * omega) ** 2
    return (coef * (1.0 - np.cos(np.multiply.outer(phase, n)))).sum(-1)


def smooth_random(t: np.ndarray, rng: np.random.Generator, spacing: float, size: int = 1):
    """``(T, size)`` standard-normal knots every ``spacing`` seconds joined by a cubic spline
    (twice continuously differentiable); the knot count depends on the duration only, so the
    same draws give the same curve at any frame rate."""
    n_knots = int(np.ceil(_duration(t) / spacing)) + 5
    knots = (np.arange(n_knots) - 2) * spacing
    return CubicSpline(knots, rng.standard_normal((n_knots, size)), axis=0)(t)


def _jump(p: Pose, tr: Trial) -> None:
    hz = 1.6
    ph = tr.cycle(hz)
    crouch = 0.5 * (1.0 + np.cos(ph))  # limbs load and swing over the whole cycle, smoothly
    for side in _SIDES:
        a = tr.side_amp(side)
        p.leg(side, hip=10 + 45 * crouch * a, knee=10 + 60 * crouch * a, ankle=-12 * crouch)
        p.add(f"{side}_ankle", x=25 * (1 - crouch))
        p.arm(side, flex=-20 * crouch + 60 * (1 - crouch) * a, abd=20, elbow=20 + 25 * crouch)
    p.trunk(flex=25 * crouch)
    p.hop += ballistic_height(ph, 2 * np.pi * hz * tr.tempo, k=3.0)
    if tr.variant % 3 == 1:  # broad jumps travel
        p.speed[:] = 0.9 * tr.amp
    elif tr.variant % 3 == 2:  # a half turn in each flight, none in stance
        cycles = (ph - tr.phase) / (2 * np.pi)
        direction = 1 if tr.rng is None or tr.rng.random() < 0.5 else -1
        p.yaw += direction * 180 * (cycles - np.sin(2 * np.pi * cycles) / (2 * np.pi))


def _spin(p: Pose, tr: Trial) -> None:
    rng = tr.rng
    duration = _duration(tr.t)
    n_turns = max(1, int(duration / 1.6))
    centres = (np.arange(n_turns) + rng.uniform(0.3, 0.7, n_turns)) * duration / n_turns
    sizes = rng.choice([-1, 1]) * rng.uniform(180, 360, n_turns)
    widths = rng.uniform(0.08, 0.14, n_turns)
    turn = sum(s * _step(tr.t, c, w) for s, c, w in zip(sizes, centres, widths))
    p.yaw += turn
    turning = sum(np.exp(-(((tr.t - c) / (3 * w)) ** 2)) for c, w in zip(centres, widths))
    ph = tr.cycle(1.4)
    for side, off in zip(_SIDES, (0.0, np.pi)):
        step = _bump(ph + off, 3.0) * tr.side_amp(side)
        p.leg(side, hip=15 * step + 10 * turning, knee=35 * step + 15 * turning, abd=5)
        p.arm(side, abd=30 - 20 * turning, flex=20 + 30 * turning, elbow=40 + 60 * turning)
    p.add("head", y=np.sign(sizes[0]) * 25 * turning)


def _lying_limbs(p: Pose, tr: Trial, arms_up: bool) -> None:
    rng = tr.rng
    for side in _SIDES:
        a = tr.side_amp(side)
        bend = _s(tr.cycle(0.2) + rng.uniform(0, 2 * np.pi))
        p.leg(side, hip=35 * bend * a, knee=70 * bend * a, ankle=15)
        if arms_up:
            p.arm(side, abd=150 + 10 * np.sin(tr.cycle(0.15)), elbow=15)
        else:
            p.arm(side, abd=15 + 40 * _s(tr.cycle(0.25) + rng.uniform(0, 6)) * a, elbow=25)


def _lie(p: Pose, tr: Trial) -> None:
    face_down = tr.variant % 2 == 1
    p.pitch[:] = 88.0 if face_down else -88.0
    p.roll += 15 * tr.amp * np.sin(tr.cycle(0.1))
    _lying_limbs(p, tr, arms_up=tr.variant % 3 == 0)
    p.add("head", x=(-20 if face_down else 15) * np.ones_like(tr.t))
    p.ground = "body"


def _crawl(p: Pose, tr: Trial) -> None:
    ph = tr.cycle(0.7)
    p.pitch[:] = 85.0
    for side, off in zip(_SIDES, (0.0, np.pi)):
        a = tr.side_amp(side)
        p.leg(
            side, hip=85 + 18 * a * np.sin(ph + off), knee=95 - 15 * a * np.sin(ph + off), ankle=30
        )
        p.arm(
            side, abd=5, flex=85 + 18 * a * np.sin(ph + off + np.pi), elbow=10 + 10 * _s(ph + off)
        )
    p.trunk(flex=-10, twist=6 * tr.amp * np.sin(ph))
    p.add("head", x=-35 * np.ones_like(ph))
    p.speed[:] = 0.35 * tr.tempo * tr.amp
    p.ground = "body"


def _get_up(p: Pose, tr: Trial) -> None:
    """From lying on the back, sit up and rise through a squat (or the reverse: lie down)."""
    duration = _duration(tr.t)
    centre = duration * tr.rng.uniform(0.4, 0.6)
    width = tr.rng.uniform(0.25, 0.4) / tr.tempo
    up = _step(tr.t, centre, width)
    if tr.variant % 2 == 1:
        up = 1.0 - up
    crouch = np.exp(-(((tr.t - centre) / (3.5 * width)) ** 2))
    lying = 1.0 - up
    p.pitch += -88.0 * lying
    for side in _SIDES:
        a = tr.side_amp(side)
        p.leg(side, hip=100 * crouch * a, knee=120 * crouch * a, ankle=-20 * crouch, abd=8 * crouch)
        p.arm(side, flex=70 * crouch, abd=15 + 20 * lying, elbow=20 + 20 * crouch)
    p.trunk(flex=35 * crouch)
    p.add("head", x=15 * lying - 10 * crouch)
    p.ground = "body"


def _roll(p: Pose, tr: Trial) -> None:
    """Log roll on the floor about the body's long axis, a quarter to a full turn at a time."""
    rng = tr.rng
    duration = _duration(tr.t)
    n_rolls = max(1, int(duration / 1.5))
    direction = 1 if tr.variant % 2 == 0 else -1
    centres = (np.arange(n_rolls) + rng.uniform(0.3, 0.7, n_rolls)) * duration / n_rolls
    sizes = direction * rng.uniform(90, 360, n_rolls)
    angle = sum(s * _step(tr.t, c, 0.18 / tr.tempo) for s, c in zip(sizes, centres))
    p.pitch[:] = -88.0
    p.roll += angle
    p.sway += 0.12 * np.deg2rad(angle) * tr.amp  # rolling without slipping, radius ~12 cm
    arms_up = tr.variant % 3 == 0
    for side in _SIDES:
        p.arm(side, abd=160 if arms_up else 10, elbow=10)
        p.leg(side, hip=5, knee=8, ankle=10)
    p.ground = "body"


@dataclass(frozen=True)
class CoordinationModel:
    """Principal components of joint angles: how joints move together.

    Attributes
    ----------
    mean : ndarray, shape (69,)
        Mean XYZ angle of joints 1..23, degrees.
    components : ndarray, shape (d, 69)
        Orthonormal directions of joint-angle variation, largest first.
    scale : ndarray, shape (d,)
        Standard deviation along each, degrees.
    """

    mean: np.ndarray
    components: np.ndarray
    scale: np.ndarray

    @classmethod
    def fit(
        cls, angles: np.ndarray, n_components: int = 12, weights: np.ndarray | None = None
    ) -> CoordinationModel:
        """Fit to joint angles ``(F, 23, 3)`` or ``(F, 69)``, degrees, of any source (the
        activities by default, or your own motion, e.g. converted training clips), each
        frame weighted by ``weights`` (F,) (equal by default)."""
        x = np.asarray(angles, dtype=np.float64).reshape(len(angles), -1)
        if weights is None:  # (kept apart: the same bits as before weights existed)
            mean = x.mean(0)
            _, sv, vt = np.linalg.svd(x - mean, full_matrices=False)
            sv = sv / np.sqrt(len(x))
        else:
            w = np.asarray(weights, dtype=np.float64) / np.sum(weights)
            mean = w @ x
            _, sv, vt = np.linalg.svd(np.sqrt(w)[:, None] * (x - mean), full_matrices=False)
        d = min(n_components, len(sv))
        return cls(mean, vt[:d], sv[:d])

    def save(self, path: str | Path) -> None:
        """Write the model as an ``.npz`` of plain arrays (read back with :meth:`load`)."""
        np.savez(path, mean=self.mean, components=self.components, scale=self.scale)

    @classmethod
    def load(cls, path: str | Path) -> CoordinationModel:
        with np.load(path, allow_pickle=False) as f:
            return cls(f["mean"], f["components"], f["scale"])

    def sample(self, t: np.ndarray, rng: np.random.Generator, spacing: float, gain: float = 1.0):
        """Joint angles (T, 23, 3), degrees: each latent coordinate a cubic spline through
        Gaussian knots every ``spacing`` seconds (twice continuously differentiable)."""
        latent = smooth_random(t, rng, spacing, len(self.scale)) * self.scale * gain
        return (self.mean + latent @ self.components).reshape(len(t), 23, 3)


@lru_cache(maxsize=1)
def activity_angles() -> np.ndarray:
    """Joint angles (F, 23, 3), degrees, of four 8 s trials of each of the 13 activities at
    30 Hz (fixed seed: the same on every machine)."""
    rng = np.random.default_rng(1214)
    t = np.arange(240) / 30.0
    frames = []
    for fn in ACTIVITIES.values():
        for _ in range(4):
            trial = Trial.draw(t, rng)
            pose = Pose(len(t))
            fn(pose, trial)
            frames.append(pose.angles[:, 1:])
    out = np.concatenate(frames)
    out.setflags(write=False)
    return out


@lru_cache(maxsize=1)
def activity_coordination() -> CoordinationModel:
    """The coordination model of the 13 activities."""
    return CoordinationModel.fit(activity_angles())


#: The coordination model of the activities and the DeepMimic training clips together
#: (:func:`placement.data.deepmimic.clip_coordination_model` writes it; shipped so that
#: the ``free_clips`` activity needs no mocap download).
CLIP_COORDINATION_FILE = Path(__file__).with_name("clip_coordination.npz")


@lru_cache(maxsize=1)
def clip_coordination() -> CoordinationModel:
    """The shipped coordination model of the activities and the training clips."""
    return CoordinationModel.load(CLIP_COORDINATION_FILE)


def _free_motion(p: Pose, tr: Trial, model: CoordinationModel, gain: float) -> None:
    """Joint angles from ``model``'s latent paths, slow wandering travel and heading."""
    rng = tr.rng
    p.angles[:, 1:] += model.sample(
        tr.t, rng, spacing=float(rng.uniform(0.45, 0.9)) / tr.tempo, gain=gain
    )
    wander = smooth_random(tr.t, rng, spacing=1.5, size=2)
    p.speed[:] = 0.5 * (1.0 + np.tanh(wander[:, 0] - 0.5))  # 0 to 1 m/s, mostly slow
    p.yaw += 60 * wander[:, 1]


def _free(p: Pose, tr: Trial) -> None:
    _free_motion(p, tr, activity_coordination(), gain=1.2 * tr.amp)


#: Activities ``transitions`` blends: the upright ones.
ALL_UPRIGHT = {**ACTIVITIES, "jump": _jump, "spin": _spin}


def _transitions(p: Pose, tr: Trial) -> None:
    rng = tr.rng
    duration = _duration(tr.t)
    count = int(rng.integers(2, 4))
    names = rng.choice(list(ALL_UPRIGHT), count, replace=False)
    bounds = np.sort(rng.uniform(0.25, 0.75, count - 1)) * duration
    width = float(rng.uniform(0.12, 0.25))  # logistic time scale: a 0.5 to 1 s blend
    steps = [_step(tr.t, b, width) for b in bounds]
    weights = [np.ones_like(tr.t)] + steps
    weights = [w - (weights[i + 1] if i + 1 < len(weights) else 0.0) for i, w in enumerate(weights)]
    for name, w in zip(names, weights):
        part = Pose(len(tr.t))
        sub = Trial(
            tr.t,
            tempo=float(rng.uniform(0.8, 1.25)),
            amp=tr.amp,
            asym=tr.asym,
            phase=float(rng.uniform(0, 2 * np.pi)),
            variant=int(rng.integers(0, 6)),
            rng=rng,
        )
        ALL_UPRIGHT[name](part, sub)
        p.angles += w[:, None, None] * part.angles
        for key in ("yaw", "speed", "hop", "sway"):
            setattr(p, key, getattr(p, key) + w * getattr(part, key))


#: Extended activity name -> generator (see the module docstring).
EXTENDED_ACTIVITIES = {
    "jump": _jump,
    "spin": _spin,
    "lie": _lie,
    "crawl": _crawl,
    "get_up": _get_up,
    "roll": _roll,
    "free": _free,
    "transitions": _transitions,
}


def _free_clips(p: Pose, tr: Trial) -> None:
    _free_motion(p, tr, clip_coordination(), gain=tr.amp)
    p.ground = "body"  # the clips' floor work bends legs no stance would


def _explore(p: Pose, tr: Trial) -> None:
    rng = tr.rng
    lo, hi = JOINT_LIMITS[1:, :, 0], JOINT_LIMITS[1:, :, 1]
    spacing = float(rng.uniform(0.5, 1.0)) / tr.tempo
    z = smooth_random(tr.t, rng, spacing, 23 * 3).reshape(-1, 23, 3)
    # tanh keeps the paths mostly inside the ranges (the generator's soft limit does the rest)
    p.angles[:, 1:] = 0.5 * (lo + hi) + 0.5 * (hi - lo) * np.tanh(0.9 * z)
    root = smooth_random(tr.t, rng, spacing=1.5, size=3)
    p.yaw += 90 * root[:, 0]
    p.pitch += 45 * np.tanh(root[:, 1])
    p.roll += 35 * np.tanh(root[:, 2])
    p.ground = "body"


#: Activities outside the ``"all"`` set (module docstring): ``explore``, ``free_clips``.
EXPLORATION_ACTIVITIES = {"explore": _explore, "free_clips": _free_clips}

#: Every activity :func:`placement.data.generator.generate_motion` knows: the 13 parametric
#: ones, the extended, then the range-of-motion exploration (here, not in the generator, so
#: that listing them imports no torch).
ALL_ACTIVITIES = {**ACTIVITIES, **EXTENDED_ACTIVITIES, **EXPLORATION_ACTIVITIES}
