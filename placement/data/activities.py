"""A procedural library of human activities on the SMPL-topology skeleton.

Each activity is a parametric, smooth (C-infinity: sums of sinusoids and von Mises bumps) set of
joint-angle curves in degrees, randomised per trial (tempo, amplitude, left/right asymmetry,
phase, variant) and combined with small smooth independent variation on every joint, so that no
joint is an exact function of another.  The body is kept on the ground with a smooth soft-min
over the feet, so pelvis height follows the legs (squats go down, jumps go up).

Joint-angle conventions (SMPL rest T-pose, y up, x to the subject's left, z forward; local
rotation ``R = Rx(x) Ry(y) Rz(z)`` from intrinsic XYZ angles):

- hip flexion (thigh forward) is ``-x``; knee flexion ``+x``; ankle plantarflexion ``+x``;
- trunk flexion (bend forward) is ``+x`` shared over spine1..3;
- the shoulder's ``z`` brings the arm down from the T-pose (``-90 + abduction`` on the left,
  ``90 - abduction`` on the right); shoulder flexion (arm forward) is ``-x``;
- elbow flexion is ``-y`` on the left and ``+y`` on the right.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from placement.core.sites import JOINT_NAMES, N_JOINTS

_J = {name: i for i, name in enumerate(JOINT_NAMES)}
_SIDES = ("left", "right")


def _s(x: np.ndarray) -> np.ndarray:
    """Smooth 0..1 oscillation."""
    return 0.5 * (1.0 + np.sin(x))


def _bump(phase: np.ndarray, k: float = 3.0) -> np.ndarray:
    """Smooth periodic bump (von Mises), 1 at phase 0 and near 0 half a cycle away."""
    return np.exp(k * (np.cos(phase) - 1.0))


@dataclass
class Trial:
    """Per-trial randomisation shared by all activities."""

    t: np.ndarray  # (T,) seconds
    tempo: float  # multiplies the activity's base frequency
    amp: float  # multiplies movement amplitudes
    asym: float  # right side amplitude relative to left
    phase: float  # radians
    variant: int  # activity-specific choice (e.g. which arm waves)
    rng: np.random.Generator | None = None  # for activities that draw more (extended ones)

    @classmethod
    def draw(cls, t: np.ndarray, rng: np.random.Generator) -> Trial:
        """A random trial over times ``t``: tempo x0.8-1.25, amplitude x0.8-1.15, asymmetry
        x0.85-1.15, phase, variant 0-5 (drawn in that order); ``rng`` stays with the trial for
        activities that draw more."""
        return cls(
            t=t,
            tempo=float(rng.uniform(0.8, 1.25)),
            amp=float(rng.uniform(0.8, 1.15)),
            asym=float(rng.uniform(0.85, 1.15)),
            phase=float(rng.uniform(0, 2 * np.pi)),
            variant=int(rng.integers(0, 6)),
            rng=rng,
        )

    def cycle(self, base_hz: float) -> np.ndarray:
        return 2 * np.pi * base_hz * self.tempo * self.t + self.phase

    def side_amp(self, side: str) -> float:
        return self.amp * (self.asym if side == "right" else 1.0)


class Pose:
    """Joint-angle curves being built for one trial: (T, 24, 3) degrees plus root terms."""

    def __init__(self, n: int):
        self.angles = np.zeros((n, N_JOINTS, 3))
        self.yaw = np.zeros(n)  # root heading, degrees
        self.speed = np.zeros(n)  # forward speed, m/s
        self.hop = np.zeros(n)  # extra height above the grounded pose, m
        self.sway = np.zeros(n)  # lateral root offset, m
        self.pitch = np.zeros(n)  # root pitch, degrees: +90 face down, -90 face up
        self.roll = np.zeros(n)  # root rotation about the body's long axis, degrees
        self.ground = "feet"  # what touches the floor: "feet", or "body" for floor work

    def add(self, joint: str, x=0.0, y=0.0, z=0.0) -> None:
        self.angles[:, _J[joint], 0] += x
        self.angles[:, _J[joint], 1] += y
        self.angles[:, _J[joint], 2] += z

    def arm(self, side: str, flex=0.0, abd=10.0, twist=0.0, elbow=10.0, swing=0.0) -> None:
        """Shoulder flexion/abduction/twist, horizontal ``swing`` and elbow flexion, degrees."""
        sign = 1.0 if side == "left" else -1.0
        self.add(f"{side}_shoulder", x=-flex, y=twist + sign * swing, z=sign * (abd - 90.0))
        self.add(f"{side}_elbow", y=-sign * elbow)

    def leg(self, side: str, hip=0.0, knee=0.0, ankle=0.0, abd=0.0) -> None:
        sign = 1.0 if side == "left" else -1.0
        self.add(f"{side}_hip", x=-hip, z=sign * abd)
        self.add(f"{side}_knee", x=knee)
        self.add(f"{side}_ankle", x=ankle)

    def trunk(self, flex=0.0, lateral=0.0, twist=0.0) -> None:
        for joint, w in (("spine1", 0.3), ("spine2", 0.35), ("spine3", 0.35)):
            self.add(joint, x=w * flex, y=w * twist, z=w * lateral)


def _walk(p: Pose, tr: Trial) -> None:
    ph = tr.cycle(0.9)
    for side, off in zip(_SIDES, (0.0, np.pi)):
        a = tr.side_amp(side)
        p.leg(
            side,
            hip=5 + 22 * a * np.sin(ph + off),
            knee=5 + 45 * a * _s(ph + off + 2.2) ** 2,
            ankle=8 * a * np.sin(ph + off + 1.0),
        )
        p.arm(side, flex=18 * a * np.sin(ph + off + np.pi), elbow=15 + 12 * a * _s(ph + off))
    p.trunk(flex=4, twist=-5 * tr.amp * np.sin(ph))
    p.add("pelvis", y=5 * tr.amp * np.sin(ph))
    p.speed[:] = 1.25 * tr.tempo * tr.amp
    p.yaw += 15 * np.sin(2 * np.pi * 0.07 * tr.t + tr.phase)
    p.sway += 0.02 * np.sin(ph)


def _jog(p: Pose, tr: Trial) -> None:
    ph = tr.cycle(1.35)
    for side, off in zip(_SIDES, (0.0, np.pi)):
        a = tr.side_amp(side)
        p.leg(
            side,
            hip=12 + 32 * a * np.sin(ph + off),
            knee=25 + 70 * a * _s(ph + off + 2.0) ** 2,
            ankle=12 * a * np.sin(ph + off + 1.0),
        )
        p.arm(side, flex=10 + 30 * a * np.sin(ph + off + np.pi), elbow=80 + 10 * a * _s(ph + off))
    p.trunk(flex=10, twist=-8 * tr.amp * np.sin(ph))
    p.speed[:] = 2.6 * tr.tempo * tr.amp
    p.yaw += 20 * np.sin(2 * np.pi * 0.05 * tr.t + tr.phase)
    p.hop += 0.05 * tr.amp * _s(2 * ph) ** 2


def _squat(p: Pose, tr: Trial) -> None:
    d = _s(tr.cycle(0.3) - np.pi / 2) * tr.amp
    for side in _SIDES:
        a = tr.side_amp(side) / tr.amp
        p.leg(side, hip=95 * d * a, knee=110 * d * a, ankle=-25 * d, abd=8)
        p.arm(side, flex=75 * d, elbow=10)
    p.trunk(flex=40 * d)
    p.add("head", x=-15 * d)


def _lunge(p: Pose, tr: Trial) -> None:
    ph = tr.cycle(0.25)
    for side, off in zip(_SIDES, (0.0, np.pi)):
        other = np.pi - off
        front, back = _bump(ph + off, 2.5) * tr.side_amp(side), _bump(ph + other, 2.5)
        p.leg(
            side,
            hip=75 * front - 20 * back,
            knee=85 * front + 75 * back,
            ankle=-20 * front + 20 * back,
        )
    p.trunk(flex=5 + 5 * np.sin(ph))
    for side in _SIDES:
        p.arm(side, abd=15, elbow=20)


def _jumping_jacks(p: Pose, tr: Trial) -> None:
    ph = tr.cycle(0.9)
    u = 0.5 * (1 - np.cos(ph))
    for side in _SIDES:
        a = tr.side_amp(side)
        p.arm(side, abd=10 + 150 * u * a, elbow=10 + 10 * u)
        p.leg(side, abd=3 + 18 * u * a, knee=10 + 15 * np.sin(ph) ** 2, hip=5 * np.sin(ph) ** 2)
    p.hop += 0.07 * tr.amp * np.sin(ph) ** 4


def _arm_raises(p: Pose, tr: Trial) -> None:
    d = _s(tr.cycle(0.3) - np.pi / 2)
    for side in _SIDES:
        a = tr.side_amp(side)
        if tr.variant % 2 == 0:  # front raise
            p.arm(side, flex=155 * d * a, elbow=8)
        else:  # lateral raise
            p.arm(side, abd=10 + 145 * d * a, elbow=8)
    p.trunk(flex=-5 * d)
    for side in _SIDES:
        p.leg(side, knee=5)


def _arm_circles(p: Pose, tr: Trial) -> None:
    ph = tr.cycle(0.9)
    direction = 1 if tr.variant % 2 == 0 else -1
    for side in _SIDES:
        a = tr.side_amp(side)
        p.arm(
            side,
            abd=85 + 25 * a * np.cos(direction * ph),
            swing=25 * a * np.sin(direction * ph),
            elbow=5,
        )
        p.leg(side, knee=5)


def _boxing(p: Pose, tr: Trial) -> None:
    ph = tr.cycle(0.7)
    for side, off in zip(_SIDES, (0.0, np.pi)):
        punch = _bump(ph + off, 4.0) * tr.side_amp(side)
        p.arm(side, flex=45 + 40 * punch, abd=25 - 10 * punch, elbow=115 - 100 * punch)
        p.leg(side, hip=15, knee=25 + 5 * np.sin(2 * ph), abd=8)
    p.trunk(flex=10, twist=20 * (_bump(ph) - _bump(ph + np.pi)) * tr.amp)
    p.hop += 0.02 * _s(4 * ph) ** 2


def _kicks(p: Pose, tr: Trial) -> None:
    ph = tr.cycle(0.35)
    for side, off in zip(_SIDES, (0.0, np.pi)):
        kick = _bump(ph + off, 3.0) * tr.side_amp(side)
        chamber = _bump(ph + off + 0.5, 3.0)
        p.leg(side, hip=85 * kick, knee=15 + 70 * chamber - 20 * kick, ankle=25 * kick)
        p.arm(side, flex=40, abd=25, elbow=100)
    p.trunk(flex=-10 * (_bump(ph) + _bump(ph + np.pi)))


def _waving(p: Pose, tr: Trial) -> None:
    ph = tr.cycle(1.8)
    wave = "right" if tr.variant % 2 == 0 else "left"
    for side in _SIDES:
        if side == wave:
            p.arm(side, abd=125, twist=25 * tr.amp * np.sin(ph), elbow=70 + 20 * np.sin(ph + 1))
            p.add(f"{side}_wrist", z=15 * np.sin(ph + 0.5))
        else:
            p.arm(side, abd=12, elbow=15)
    p.trunk(lateral=(5 if wave == "left" else -5) * np.ones_like(ph))
    p.add("head", y=10 * np.sin(0.5 * ph))


def _sit_to_stand(p: Pose, tr: Trial) -> None:
    ph = tr.cycle(0.15)
    d = _s(ph - np.pi / 2) * tr.amp
    lean = np.sin(ph) ** 2
    for side in _SIDES:
        p.leg(side, hip=90 * d + 15 * lean, knee=95 * d * tr.side_amp(side) / tr.amp, ankle=-10 * d)
        p.arm(side, flex=30 * lean, elbow=20 + 40 * d)
    p.trunk(flex=15 * d + 30 * lean)


def _bend_and_reach(p: Pose, tr: Trial) -> None:
    d = _s(tr.cycle(0.25) - np.pi / 2) * tr.amp
    lateral = 25 * d * (1 if tr.variant % 3 == 1 else -1 if tr.variant % 3 == 2 else 0)
    p.trunk(flex=70 * d, lateral=lateral)
    for side in _SIDES:
        p.leg(side, hip=45 * d, knee=10 + 10 * d)
        p.arm(side, flex=60 * d * tr.side_amp(side) / tr.amp, elbow=10)
    p.add("head", x=-20 * d)


def _turning(p: Pose, tr: Trial) -> None:
    ph = tr.cycle(0.9)
    direction = 1 if tr.variant % 2 == 0 else -1
    p.yaw += direction * 80 * tr.amp * tr.t
    for side, off in zip(_SIDES, (0.0, np.pi)):
        step = _bump(ph + off, 3.0) * tr.side_amp(side)
        p.leg(side, hip=25 * step, knee=45 * step, abd=5)
        p.arm(side, abd=15, elbow=25)
    p.add("head", y=direction * 15 * np.ones_like(ph))
    p.speed[:] = 0.1


#: Activity name -> generator.  Each writes joint-angle curves into a Pose.
ACTIVITIES: dict[str, Callable[[Pose, Trial], None]] = {
    "walk": _walk,
    "jog": _jog,
    "squat": _squat,
    "lunge": _lunge,
    "jumping_jacks": _jumping_jacks,
    "arm_raises": _arm_raises,
    "arm_circles": _arm_circles,
    "boxing": _boxing,
    "kicks": _kicks,
    "waving": _waving,
    "sit_to_stand": _sit_to_stand,
    "bend_and_reach": _bend_and_reach,
    "turning": _turning,
}
