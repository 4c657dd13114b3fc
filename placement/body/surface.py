"""Surface sites on the built-in skeleton: segments as capsules, their sites and geometry.

Each of the 24 SMPL joints rotates one body segment.  Here a segment is a capsule around its
bone: the axis from the joint to its child at rest (for the end segments, a fixed direction and
length), a radius from anthropometric girths (fractions of height, times the subject's girth
scale).  A *surface site* sits on that capsule at a fraction ``along`` of the way down the bone
and in a direction ``normal`` around it; its sensor frame is tangent to the skin: z out of the
skin, x along the bone, y = z × x.  Its orientation is the segment's rotation times that
mounting rotation, and its acceleration is that of its own point (the body computes both,
:meth:`placement.body.skeleton.Skeleton.kinematics`).

Names read ``segment:level:side``, e.g. ``left_forearm:distal:dorsal``.  Levels run proximal,
proximal_mid, mid, distal_mid, distal (0.15 to 0.85 of the bone); sides are four directions
around it, named for the segment (anterior/posterior/lateral/medial on legs and trunk,
dorsal/ventral/anterior/posterior on the arms in SMPL's palms-down T-pose).

The radii are rounded estimates of each segment's half-thickness as a fraction of stature
(e.g. a forearm of 1.7 % of stature, 3 cm on a 1.75 m person), chosen to look like an adult
body, not fitted to a survey; docs/surface.md lists them.  Pools of these sites and the
wearability zones are in :mod:`placement.body.pools`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from placement.core.errors import InputError
from placement.core.sites import JOINT_NAMES, N_JOINTS, Site

LEVELS: dict[str, float] = {
    "proximal": 0.15,
    "proximal_mid": 0.325,
    "mid": 0.5,
    "distal_mid": 0.675,
    "distal": 0.85,
}


@dataclass(frozen=True)
class Segment:
    """The capsule a joint rotates: name, child joint (or a fixed axis), radius / height."""

    name: str
    joint: int
    child: int  # -1: use ``axis`` (a unit direction) of ``length`` x height
    radius: float
    family: str  # "trunk", "leg", "arm", "foot": how its sides are named
    axis: tuple[float, float, float] = (0.0, 1.0, 0.0)
    length: float = 0.0


def _j(name: str) -> int:
    return JOINT_NAMES.index(name)


def _segments() -> tuple[Segment, ...]:
    out = [
        Segment("pelvis", 0, _j("spine1"), 0.090, "trunk"),
        Segment("abdomen", _j("spine1"), _j("spine2"), 0.085, "trunk"),
        Segment("lower_chest", _j("spine2"), _j("spine3"), 0.088, "trunk"),
        Segment("upper_chest", _j("spine3"), _j("neck"), 0.090, "trunk"),
        Segment("neck", _j("neck"), _j("head"), 0.032, "trunk"),
        Segment("head", _j("head"), -1, 0.055, "trunk", (0.0, 1.0, 0.0), 0.12),
    ]
    for side, sign in (("left", 1.0), ("right", -1.0)):
        out += [
            Segment(f"{side}_thigh", _j(f"{side}_hip"), _j(f"{side}_knee"), 0.034, "leg"),
            Segment(f"{side}_shank", _j(f"{side}_knee"), _j(f"{side}_ankle"), 0.023, "leg"),
            Segment(f"{side}_foot", _j(f"{side}_ankle"), _j(f"{side}_foot"), 0.020, "foot"),
            Segment(f"{side}_toes", _j(f"{side}_foot"), -1, 0.014, "foot", (0, 0, 1.0), 0.04),
            Segment(f"{side}_collar", _j(f"{side}_collar"), _j(f"{side}_shoulder"), 0.030, "arm"),
            Segment(f"{side}_upper_arm", _j(f"{side}_shoulder"), _j(f"{side}_elbow"), 0.021, "arm"),
            Segment(f"{side}_forearm", _j(f"{side}_elbow"), _j(f"{side}_wrist"), 0.017, "arm"),
            Segment(f"{side}_hand", _j(f"{side}_wrist"), _j(f"{side}_hand"), 0.013, "arm"),
            Segment(f"{side}_fingers", _j(f"{side}_hand"), -1, 0.008, "arm", (sign, 0, 0), 0.05),
        ]
    return tuple(sorted(out, key=lambda s: s.joint))


#: one segment per SMPL joint, in joint order
SEGMENTS: tuple[Segment, ...] = _segments()
SEGMENT_OF_JOINT: dict[int, Segment] = {s.joint: s for s in SEGMENTS}
assert len(SEGMENT_OF_JOINT) == N_JOINTS


def sides(segment: Segment) -> dict[str, tuple[float, float, float]]:
    """The four named directions around a segment, in its rest frame (= world at rest)."""
    lateral = 1.0 if segment.name.startswith("left") else -1.0
    if segment.family == "arm":
        return {"dorsal": (0, 1, 0), "ventral": (0, -1, 0), "anterior": (0, 0, 1),
                "posterior": (0, 0, -1)}  # fmt: skip
    if segment.family == "foot":
        return {"dorsal": (0, 1, 0), "plantar": (0, -1, 0), "lateral": (lateral, 0, 0),
                "medial": (-lateral, 0, 0)}  # fmt: skip
    if segment.family == "leg":
        return {"anterior": (0, 0, 1), "posterior": (0, 0, -1), "lateral": (lateral, 0, 0),
                "medial": (-lateral, 0, 0)}  # fmt: skip
    return {"anterior": (0, 0, 1), "posterior": (0, 0, -1), "left": (1, 0, 0),
            "right": (-1, 0, 0)}  # fmt: skip


def surface_site(segment: str, level: str, side: str) -> Site:
    """The site ``segment:level:side`` (see the module docstring)."""
    seg = next((s for s in SEGMENTS if s.name == segment), None)
    if seg is None:
        raise InputError(f"unknown segment {segment!r}; segments: {[s.name for s in SEGMENTS]}")
    if level not in LEVELS:
        raise InputError(f"unknown level {level!r}; levels: {list(LEVELS)}")
    named = sides(seg)
    if side not in named:
        raise InputError(f"segment {segment!r} has sides {list(named)}; got {side!r}")
    return Site(f"{segment}:{level}:{side}", seg.joint, surface=(LEVELS[level], *named[side]))


def all_surface_sites() -> list[Site]:
    """Every segment x level x side: 24 x 5 x 4 = 480 sites, in joint order."""
    return [
        surface_site(seg.name, level, side)
        for seg in SEGMENTS
        for level in LEVELS
        for side in sides(seg)
    ]


def surface_geometry(
    bones: np.ndarray, height: float, girth: float, sites: Sequence[Site]
) -> tuple[np.ndarray, np.ndarray]:
    """Offsets from their joint (metres) and mounting rotations of surface sites.

    Parameters
    ----------
    bones : ndarray, shape (24, 3)
        Each joint's offset from its parent at rest, metres (the skeleton's).
    height, girth : float
        Stature (m) and the subject's girth scale.
    sites : sequence of Site with ``surface`` set

    Returns
    -------
    offsets : ndarray, shape (S, 3)
        In the segment frame, metres.
    rotations : ndarray, shape (S, 3, 3)
        Sensor-to-segment rotations (columns: along the bone, y = z x x, out of the skin).
    """
    offsets, rotations = np.zeros((len(sites), 3)), np.zeros((len(sites), 3, 3))
    for i, site in enumerate(sites):
        seg = SEGMENT_OF_JOINT[site.joint]
        along, normal = site.surface[0], np.asarray(site.surface[1:], dtype=float)
        bone = bones[seg.child] if seg.child >= 0 else np.asarray(seg.axis) * seg.length * height
        axis = bone / np.linalg.norm(bone)
        out = normal - (normal @ axis) * axis
        if np.linalg.norm(out) < 1e-9:
            raise InputError(f"site {site.name!r}: its direction runs along the bone")
        out /= np.linalg.norm(out)
        offsets[i] = along * bone + seg.radius * height * girth * out
        rotations[i] = np.column_stack([axis, np.cross(out, axis), out])
    return offsets, rotations


def farthest_point_indices(points: np.ndarray, n: int) -> list[int]:
    """``n`` indices of ``points`` (N, 3) by farthest-point sampling: the first the point
    farthest from the centroid, each next the one farthest from those chosen (deterministic)."""
    first = int(np.argmax(np.linalg.norm(points - points.mean(0), axis=1)))
    chosen = [first]
    dist = np.linalg.norm(points - points[first], axis=1)
    while len(chosen) < n:
        nxt = int(np.argmax(dist))
        chosen.append(nxt)
        dist = np.minimum(dist, np.linalg.norm(points - points[nxt], axis=1))
    return sorted(chosen)


def mirror_name(name: str) -> str:
    """The site on the other side of the body (``left_`` <-> ``right_``; on the trunk the
    ``left``/``right`` sides swap); a site on the midline is its own mirror."""
    segment, level, side = name.split(":")
    if segment.startswith("left_"):
        segment = "right_" + segment[5:]
    elif segment.startswith("right_"):
        segment = "left_" + segment[6:]
    else:
        side = {"left": "right", "right": "left"}.get(side, side)
    return f"{segment}:{level}:{side}"
