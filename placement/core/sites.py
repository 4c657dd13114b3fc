"""Sensor sites: the 24 SMPL joints and the named placement presets.

A :class:`Site` is a place a sensor can go: a name, the SMPL joint whose global rotation the
sensor reads, and optionally a mesh vertex (SMPL bodies) that fixes its mounting point.  A
:class:`SitePool` is the ordered set of candidate sites a search chooses from; the order fixes
the layout of feature tensors (site ``i`` owns features ``12*i : 12*i+12``).
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass

from placement.core.errors import InputError

JOINT_NAMES: tuple[str, ...] = (
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee",
    "spine2", "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot",
    "neck", "left_collar", "right_collar", "head", "left_shoulder", "right_shoulder",
    "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hand", "right_hand",
)  # fmt: skip

#: Parent of each SMPL joint (-1 for the root).
PARENTS: tuple[int, ...] = (
    -1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21,
)  # fmt: skip

N_JOINTS = 24


@dataclass(frozen=True)
class Site:
    """A candidate sensor location.

    Parameters
    ----------
    name : str
        Unique name, e.g. ``"left_wrist"``.
    joint : int
        SMPL joint index (0..23) whose global rotation is the sensor's orientation.
    vertex : int or None
        SMPL mesh vertex of the mounting point; ``None`` lets the body model choose.
    surface : (along, nx, ny, nz) or None
        A point on the segment's surface (the built-in skeleton's capsules,
        :mod:`placement.body.surface`): a fraction along the bone and a direction around it in
        the segment's rest frame.  The sensor then sits tangent to the skin there, and its
        orientation is the segment's times that mounting rotation.
    """

    name: str
    joint: int
    vertex: int | None = None
    surface: tuple[float, float, float, float] | None = None

    def __post_init__(self) -> None:
        if not 0 <= self.joint < N_JOINTS:
            raise ValueError(f"site {self.name!r}: joint index {self.joint} is not in 0..23")


class SitePool(Sequence[Site]):
    """An ordered, immutable collection of uniquely named sites.

    Parameters
    ----------
    sites : iterable of Site
        The candidate sites, in feature order.
    presets : mapping of str to sequence of str, optional
        Named placements of this pool (e.g. DIP-IMU's six among its 17 real sensors); the
        global :data:`PRESETS` apply where all their sites are in the pool.
    """

    def __init__(self, sites: Iterable[Site], presets: dict[str, Sequence[str]] | None = None):
        self._sites = tuple(sites)
        self.presets = {k: tuple(v) for k, v in (presets or {}).items()}
        self._index = {s.name: i for i, s in enumerate(self._sites)}
        if len(self._index) != len(self._sites):
            seen: set[str] = set()
            dupes = sorted({s.name for s in self._sites if s.name in seen or seen.add(s.name)})
            raise InputError(f"site names in a pool must be unique; repeated: {dupes}")
        if not self._sites:
            raise ValueError("a site pool needs at least one site")

    def __getitem__(self, i):  # type: ignore[override]
        return self._sites[i]

    def __len__(self) -> int:
        return len(self._sites)

    def __iter__(self) -> Iterator[Site]:
        return iter(self._sites)

    def __contains__(self, site: object) -> bool:
        """``"pelvis" in pool`` and ``Site(...) in pool`` both work."""
        if isinstance(site, Site):
            return site in self._sites
        return isinstance(site, str) and site in self._index

    def __eq__(self, other: object) -> bool:
        return isinstance(other, SitePool) and self._sites == other._sites

    def __hash__(self) -> int:
        return hash(self._sites)

    def __repr__(self) -> str:
        return f"SitePool({list(self.names)})"

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self._sites)

    @property
    def joints(self) -> tuple[int, ...]:
        return tuple(s.joint for s in self._sites)

    def index(self, site: str | int | Site) -> int:  # type: ignore[override]
        """Position of a site in the pool, by name, by :class:`Site` or by position.

        Raises
        ------
        KeyError
            For an unknown name, listing the close matches and the valid names.
        """
        if isinstance(site, int) and not isinstance(site, bool):
            if not 0 <= site < len(self):
                raise KeyError(f"site index {site} is out of range 0..{len(self) - 1}")
            return site
        if isinstance(site, Site):
            if site not in self._sites:
                raise KeyError(f"site {site} is not in this pool")
            return self._sites.index(site)
        try:
            return self._index[site]
        except KeyError:
            close = difflib.get_close_matches(str(site), self.names, n=3)
            hint = f" Did you mean {', '.join(close)}?" if close else ""
            raise KeyError(
                f"unknown site {site!r}.{hint} Valid sites: {', '.join(self.names)}"
            ) from None

    def resolve(self, sites: str | Iterable[str | int]) -> tuple[str, ...]:
        """Turn a preset name or an iterable of names/indices into pool site names.

        Duplicates raise, since a placement cannot hold a site twice.
        """
        if isinstance(sites, str):
            named = self.named_presets()
            sites = named[sites] if sites in named else [sites]
        names = tuple(self.names[self.index(s)] for s in sites)
        if len(set(names)) != len(names):
            dupes = sorted({n for n in names if names.count(n) > 1})
            raise InputError(f"duplicate sites {dupes} in {list(names)}: name each site once")
        return names

    def named_presets(self) -> dict[str, tuple[str, ...]]:
        """Presets usable with this pool: its own, then the global ones it fully contains."""
        out = {k: v for k, v in PRESETS.items() if set(v) <= set(self.names)}
        out.update(self.presets)
        return out

    def subset(self, names: Iterable[str]) -> SitePool:
        """A new pool holding only ``names``, in this pool's order."""
        keep = {self.names[self.index(n)] for n in names}
        presets = {k: v for k, v in self.presets.items() if set(v) <= keep}
        return SitePool((s for s in self._sites if s.name in keep), presets)


#: The default pool: one site per SMPL joint, named as the joint.
SMPL_SITES = SitePool(Site(name, j) for j, name in enumerate(JOINT_NAMES))

#: Named placements.  ``dip6`` is DIP-IMU/TransPose's six (the forearm sensors read the elbow
#: joint, the lower-leg sensors the knee joint); ``imuposer`` is IMUPoser's devices (watches on
#: the wrists, phones in the thigh pockets, earbuds); the two ``paper_*6`` sets are the
#: IMUOptimize paper's ablation choices on TotalCapture (docs/reference.md §5).
PRESETS: dict[str, tuple[str, ...]] = {
    "dip6": ("pelvis", "head", "left_elbow", "right_elbow", "left_knee", "right_knee"),
    "imuposer": ("left_wrist", "right_wrist", "left_hip", "right_hip", "head"),
    "paper_birnn6": (
        "pelvis",
        "left_shoulder",
        "left_wrist",
        "right_knee",
        "spine3",
        "left_knee",
    ),
    "paper_transformer6": (
        "pelvis",
        "spine3",
        "spine2",
        "left_foot",
        "right_hip",
        "left_knee",
    ),
    "all24": JOINT_NAMES,
}


def preset(name: str) -> tuple[str, ...]:
    """Site names of a named placement preset."""
    try:
        return PRESETS[name]
    except KeyError:
        raise KeyError(f"unknown preset {name!r}; presets: {', '.join(PRESETS)}") from None


def joint_index(name_or_index: str | int) -> int:
    """SMPL joint index from a joint name or index, with a clear error for unknown names."""
    return SMPL_SITES.index(name_or_index)


def site_list(sites: Sequence[str], pool: Sequence[str] | None = None, most: int = 12) -> str:
    """Sites as a printed line: the whole of ``pool`` said as such (``all24``'s 24 names, or
    a surface pool's hundred, say nothing the label does not), a longer list than ``most``
    cut short with the count of the rest."""
    sites = list(sites)
    if pool is not None and len(sites) > most and set(sites) == set(pool):
        return f"(all {len(sites)} sites of the pool)"
    if len(sites) > most:
        return ", ".join(sites[:most]) + f", ... ({len(sites) - most} more)"
    return ", ".join(sites)
