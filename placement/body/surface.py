"""Surface site pools on the built-in skeleton, and wearability zones.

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
body, not fitted to a survey; docs/surface.md lists them.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from placement.core.errors import InputError
from placement.core.sites import JOINT_NAMES, N_JOINTS, Site, SitePool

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


#: sites every sampled pool starts from, one per wearability zone (left side; mirrored)
_ANCHORS = (
    "left_forearm:distal:dorsal",
    "left_thigh:proximal:lateral",
    "head:mid:anterior",
    "left_foot:mid:dorsal",
    "left_shank:mid:anterior",
    "left_upper_arm:mid:posterior",
    "upper_chest:mid:anterior",
    "pelvis:mid:posterior",
)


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


def surface_pool(n: int | None = None) -> SitePool:
    """A pool of surface sites on the built-in skeleton.

    ``n=None``: all 480.  Otherwise ``n`` of them, spread over the body and symmetric: one
    site per wearability zone first, then farthest-point sampling of the rest-pose positions
    (default 1.75 m skeleton) on the left half and the midline, each left site taken with its
    mirror.  Deterministic; in joint order.
    """
    from placement.body.skeleton import Skeleton

    every = all_surface_sites()
    if n is None or n >= len(every):
        return SitePool(every)
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise InputError(f"a surface pool needs a positive number of sites; got {n!r}")
    body = Skeleton()
    offsets, _ = surface_geometry(body.bone_offsets(), body.height, 1.0, every)
    rest = body.rest_joints()
    where = {s.name: rest[s.joint] + o for s, o in zip(every, offsets)}
    # the left half and the midline: right_ segments and the trunk's right side are mirrors
    half = [
        s.name for s in every if not s.name.startswith("right_") and not s.name.endswith(":right")
    ]
    points = np.array([where[h] for h in half])
    chosen: list[str] = []
    count = 0

    def take(name: str) -> bool:
        nonlocal count
        cost = 1 if mirror_name(name) == name else 2
        if name in chosen or count + cost > n:
            return False
        chosen.append(name)
        count += cost
        return True

    for name in _ANCHORS:
        take(name)
    dist = np.min(
        [np.linalg.norm(points - where[c], axis=1) for c in chosen] or [np.full(len(half), 1e9)],
        axis=0,
    )
    while count < n:
        order = np.argsort(-dist)
        for i in order:  # the farthest site that still fits (a pair may not, a single may)
            if take(half[i]):
                dist = np.minimum(dist, np.linalg.norm(points - points[i], axis=1))
                break
        else:
            break
    names = set(chosen) | {mirror_name(c) for c in chosen}
    return SitePool(s for s in every if s.name in names)


def pool_from_spec(spec) -> SitePool:
    """A pool from its name: ``"joints"`` (the 24 SMPL joints), ``"surface"`` (all 480
    surface sites) or ``"surface:N"`` (N of them, :func:`surface_pool`); a SitePool as is."""
    from placement.core.sites import SMPL_SITES

    if isinstance(spec, SitePool):
        return spec
    if not isinstance(spec, str):
        raise InputError(
            f"a pool is a SitePool or a name (joints, surface, surface:N); got {spec!r}"
        )
    name, _, count = spec.partition(":")
    if name == "joints" and not count:
        return SMPL_SITES
    if name == "surface":
        if not count:
            return surface_pool()
        if count.isdigit() and int(count) > 0:
            n_all = len(all_surface_sites())
            if int(count) > n_all:
                raise InputError(
                    f"pool {spec!r} asks for more surface sites than the body has: choose "
                    f"'surface:N' with N <= {n_all}, or 'surface' for all of them"
                )
            return surface_pool(int(count))
    raise InputError(
        f"unknown pool {spec!r}: use 'joints', 'surface' (480 sites) or 'surface:N' (N spread "
        f"over the body)"
    )


def known_sites(names) -> SitePool | None:
    """The built-in :class:`Site` objects behind these names (SMPL joints and surface sites),
    or ``None`` if any is not one of them (another dataset's sensors)."""
    from placement.core.sites import SMPL_SITES

    known = {s.name: s for s in (*SMPL_SITES, *all_surface_sites())}
    names = list(names)
    if not names or not all(n in known for n in names):
        return None
    return SitePool(known[n] for n in names)


# -- wearability zones ----------------------------------------------------------------------------

#: zone -> (segments, levels or None for all, sides or None for all); "{s}" is left/right
_ZONE_RULES: dict[str, tuple[tuple[str, ...], tuple[str, ...] | None, tuple[str, ...] | None]] = {
    "wrist": (("{s}_forearm",), ("distal",), None),
    "upper_arm": (("{s}_upper_arm",), ("mid", "distal_mid"), None),
    "chest": (("upper_chest", "lower_chest"), None, None),
    "belt": (("pelvis",), None, None),
    "pocket": (("{s}_thigh",), ("proximal", "proximal_mid"), ("anterior", "lateral")),
    "shin": (("{s}_shank",), None, ("anterior",)),
    "shoe": (("{s}_foot", "{s}_toes"), None, None),
    "head": (("head",), None, None),
}
#: joint sites that belong to each zone in the 24-joint pool
_ZONE_JOINTS: dict[str, tuple[str, ...]] = {
    "wrist": ("{s}_wrist",),
    "upper_arm": ("{s}_shoulder",),
    "chest": ("spine3", "spine2"),
    "belt": ("pelvis",),
    "pocket": ("{s}_hip",),
    "shin": ("{s}_knee",),
    "shoe": ("{s}_ankle", "{s}_foot"),
    "head": ("head",),
}
ZONES: tuple[str, ...] = tuple(_ZONE_RULES)
_SIDED = {z for z, (segs, _, _) in _ZONE_RULES.items() if any("{s}" in s for s in segs)}


def known_zone(zone: str) -> bool:
    """Whether ``zone`` names a wearability zone (``wrist``) or one side of one
    (``left_wrist``)."""
    return zone in ZONES or any(zone == f"{s}_{k}" for s in ("left", "right") for k in _SIDED)


def zone_members(pool: SitePool) -> dict[str, list[str]]:
    """Each wearable zone (``left_wrist``, ``right_wrist``, ``chest``, ...) -> the pool's sites
    in it; surface sites by their segment, level and side, joint sites by joint."""
    out: dict[str, list[str]] = {}
    names = set(pool.names)
    for zone, (segs, levels, side_names) in _ZONE_RULES.items():
        for s in ("left", "right") if zone in _SIDED else ("",):
            label = f"{s}_{zone}" if s else zone
            segments = {g.replace("{s}", s) for g in segs}
            joints = {j.replace("{s}", s) for j in _ZONE_JOINTS[zone]}
            members = [
                site.name
                for site in pool
                if (site.surface is not None and _in_zone(site.name, segments, levels, side_names))
                or (site.surface is None and site.name in joints & names)
            ]
            if members:
                out[label] = members
    return out


def _in_zone(name: str, segments, levels, side_names) -> bool:
    segment, level, side = name.split(":")
    return (
        segment in segments
        and (levels is None or level in levels)
        and (side_names is None or side in side_names)
    )


def zone_constraints(pool: SitePool, zones: Iterable[str] | None, *, one_per_zone: bool = True):
    """Constraint fields for "only these zones" and "at most one sensor per zone".

    Parameters
    ----------
    pool : SitePool
    zones : iterable of str or None
        Zone names (``wrist``, or sided ``left_wrist``); ``None``: every zone allowed.
    one_per_zone : bool
        At most one sensor in each (sided) zone.

    Returns
    -------
    dict
        ``{"forbidden": [...], "groups": [...]}`` for :meth:`Constraints.from_dict`.
    """
    members = zone_members(pool)
    wanted = None
    if zones is not None:
        wanted = set()
        for z in zones:
            z = z.strip()
            hits = [label for label in members if label == z or label.endswith(f"_{z}")]
            if not known_zone(z):
                raise InputError(f"unknown zone {z!r}; zones: {', '.join(ZONES)} (or left_/right_)")
            if not hits:
                raise InputError(f"zone {z!r} has no site in this pool")
            wanted.update(hits)
    allowed = set().union(*(members[z] for z in wanted)) if wanted is not None else None
    forbidden = sorted(set(pool.names) - allowed) if allowed is not None else []
    groups = []
    if one_per_zone:
        for label, sites in members.items():
            if wanted is None or label in wanted:
                groups.append({"name": label, "sites": sites, "max": 1})
    return {"forbidden": forbidden, "groups": groups}
