"""Site pools by name (``joints``, ``surface``, ``surface:N``) and wearability zones
(``wrist``, ``pocket``, ...) as constraints, on the built-in skeleton's surface sites
(:mod:`placement.body.surface`)."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from placement.body.skeleton import Skeleton
from placement.body.surface import all_surface_sites, mirror_name, surface_geometry
from placement.core.errors import InputError
from placement.core.sites import SMPL_SITES, SitePool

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


def surface_pool(n: int | None = None) -> SitePool:
    """A pool of surface sites on the built-in skeleton.

    ``n=None``: all 480.  Otherwise ``n`` of them, spread over the body and symmetric: one
    site per wearability zone first, then farthest-point sampling of the rest-pose positions
    (default 1.75 m skeleton) on the left half and the midline, each left site taken with its
    mirror.  Deterministic; in joint order.
    """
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
