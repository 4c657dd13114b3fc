"""The built-in SMPL-topology skeleton: no model files needed.

The rest pose is SMPL's T-pose (y up, x to the subject's left, z forward) built from
anthropometric proportions of body height (Winter; Drillis and Contini; docs/reference.md §1).
In the rest pose every joint frame is aligned with the world, so an offset written in world axes at
rest is also the offset in the joint's own frame.

Mounting points
---------------
A sensor on site ``j`` is rigidly attached to the segment that joint ``j`` rotates, like the SMPL
vertex with the largest skinning weight for ``j`` (the IMUOptimize paper's choice).  Its offset
from the joint is ``frac * bone(j -> child) + surface``: a fraction of the way down the segment
plus a vector out to the skin, so the segment's rotation shows in the acceleration as it does
on a real body.  :data:`MOUNTS` lists them (fractions of height H):

=============  ===========  =====  ===================  ===================================
joint          along bone   frac   surface (x, y, z)/H  where on the body
=============  ===========  =====  ===================  ===================================
pelvis         --           --     (0, 0, -0.06)        sacrum / back of belt
hips           -> knee      0.5    (±0.03, 0, 0.03)     front-lateral thigh (trouser pocket)
knees          -> ankle     0.4    (0, 0, 0.03)         shin
ankles         -> foot      0.5    (0, 0.03, 0)         top of foot
feet           --           --     (0, 0.01, 0.03)      toes
spine1/2/3     --           --     (0, .., 0.06-0.08)   abdomen, lower chest, sternum
neck           --           --     (0, 0.02, -0.03)     back of neck
collars        -> shoulder  0.5    (0, 0.03, 0)         top of shoulder
head           --           --     (0, 0.05, 0.05)      forehead
shoulders      -> elbow     0.5    (0, 0.025, 0)        lateral upper arm
elbows         -> wrist     0.6    (0, 0.02, 0)         back of forearm (watch-side)
wrists         -> hand      0.5    (0, 0.015, 0)        back of hand
hands          --           --     (±0.04, 0.01, 0)     fingers
=============  ===========  =====  ===================  ===================================
"""

from __future__ import annotations

import functools
import hashlib
from dataclasses import dataclass, field

import numpy as np
import torch

from placement.body.base import BodyModel
from placement.body.kinematics import apply_cm, chain, from_component_major, to_component_major
from placement.body.surface import surface_geometry
from placement.core.sites import JOINT_NAMES, N_JOINTS, PARENTS, SitePool

# Joint centres at rest as fractions of height H: (x, height above ground, z).
_REST = np.array([
    (0.000, 0.560, 0.000),  # pelvis
    (0.052, 0.530, 0.000),  # left_hip
    (-0.052, 0.530, 0.000),  # right_hip
    (0.000, 0.620, -0.005),  # spine1
    (0.052, 0.285, 0.005),  # left_knee
    (-0.052, 0.285, 0.005),  # right_knee
    (0.000, 0.690, 0.000),  # spine2
    (0.052, 0.039, -0.010),  # left_ankle
    (-0.052, 0.039, -0.010),  # right_ankle
    (0.000, 0.740, 0.005),  # spine3
    (0.055, 0.012, 0.085),  # left_foot
    (-0.055, 0.012, 0.085),  # right_foot
    (0.000, 0.840, -0.010),  # neck
    (0.040, 0.800, -0.005),  # left_collar
    (-0.040, 0.800, -0.005),  # right_collar
    (0.000, 0.900, 0.010),  # head
    (0.1295, 0.818, -0.010),  # left_shoulder (half the biacromial width 0.259)
    (-0.1295, 0.818, -0.010),  # right_shoulder
    (0.3155, 0.818, -0.010),  # left_elbow (+ upper arm 0.186)
    (-0.3155, 0.818, -0.010),  # right_elbow
    (0.4615, 0.818, -0.010),  # left_wrist (+ forearm 0.146)
    (-0.4615, 0.818, -0.010),  # right_wrist
    (0.5215, 0.818, -0.010),  # left_hand (knuckles, about half the hand length 0.108)
    (-0.5215, 0.818, -0.010),  # right_hand
])  # fmt: skip

#: Which body part each joint's bone belongs to, for per-subject proportion variation.
_PART = (
    "torso", "width", "width", "torso", "leg", "leg", "torso", "leg", "leg", "torso",
    "foot", "foot", "torso", "width", "width", "torso", "width", "width", "arm", "arm",
    "arm", "arm", "arm", "arm",
)  # fmt: skip

# joint -> (child joint or -1, fraction along the bone, surface vector / H)
MOUNTS: dict[str, tuple[int, float, tuple[float, float, float]]] = {
    "pelvis": (-1, 0.0, (0.0, 0.0, -0.06)),
    "left_hip": (4, 0.5, (0.03, 0.0, 0.03)),
    "right_hip": (5, 0.5, (-0.03, 0.0, 0.03)),
    "spine1": (-1, 0.0, (0.0, 0.01, 0.06)),
    "left_knee": (7, 0.4, (0.0, 0.0, 0.03)),
    "right_knee": (8, 0.4, (0.0, 0.0, 0.03)),
    "spine2": (-1, 0.0, (0.0, 0.01, 0.07)),
    "left_ankle": (10, 0.5, (0.0, 0.03, 0.0)),
    "right_ankle": (11, 0.5, (0.0, 0.03, 0.0)),
    "spine3": (-1, 0.0, (0.0, 0.02, 0.08)),
    "left_foot": (-1, 0.0, (0.0, 0.01, 0.03)),
    "right_foot": (-1, 0.0, (0.0, 0.01, 0.03)),
    "neck": (-1, 0.0, (0.0, 0.02, -0.03)),
    "left_collar": (16, 0.5, (0.0, 0.03, 0.0)),
    "right_collar": (17, 0.5, (0.0, 0.03, 0.0)),
    "head": (-1, 0.0, (0.0, 0.05, 0.05)),
    "left_shoulder": (18, 0.5, (0.0, 0.025, 0.0)),
    "right_shoulder": (19, 0.5, (0.0, 0.025, 0.0)),
    "left_elbow": (20, 0.6, (0.0, 0.02, 0.0)),
    "right_elbow": (21, 0.6, (0.0, 0.02, 0.0)),
    "left_wrist": (22, 0.5, (0.0, 0.015, 0.0)),
    "right_wrist": (23, 0.5, (0.0, 0.015, 0.0)),
    "left_hand": (-1, 0.0, (0.04, 0.01, 0.0)),
    "right_hand": (-1, 0.0, (-0.04, 0.01, 0.0)),
}


@dataclass(frozen=True)
class Skeleton(BodyModel):
    """SMPL-topology stick skeleton scaled to a subject.

    Parameters
    ----------
    height : float
        Standing height in metres.
    scale : dict
        Multipliers of bone length per body part (``"leg"``, ``"arm"``, ``"torso"``,
        ``"width"``, ``"foot"``) and of soft-tissue depth (``"girth"``); 1.0 when absent.  A
        joint's name as a key scales that one bone, the joint's offset from its parent, in
        place of its part's factor (``"left_knee"``: the left thigh).
    """

    height: float = 1.70
    scale: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not 0.5 < self.height < 2.5:
            raise ValueError(f"Skeleton height must be in metres (0.5..2.5); got {self.height}")

    @classmethod
    def random(cls, rng: np.random.Generator, spread: float = 0.05) -> Skeleton:
        """A random adult body: height ~ N(1.72, 0.09) m, each proportion ~ N(1, spread)."""
        height = float(np.clip(rng.normal(1.72, 0.09), 1.50, 2.00))
        parts = ("leg", "arm", "torso", "width", "foot", "girth")
        scale = {p: float(np.clip(rng.normal(1.0, spread), 0.85, 1.15)) for p in parts}
        return cls(height, scale)

    @property
    def fingerprint(self) -> str:
        text = f"{self.height:.6f}" + "".join(f"{k}{v:.6f}" for k, v in sorted(self.scale.items()))
        return "skel-" + hashlib.sha1(text.encode()).hexdigest()[:10]

    def rest_joints(self) -> np.ndarray:
        """Joint centres in the rest pose, pelvis at the origin, shape (24, 3), metres."""
        offsets = self.bone_offsets()
        joints = np.zeros((N_JOINTS, 3))
        for j in range(1, N_JOINTS):
            joints[j] = joints[PARENTS[j]] + offsets[j]
        return joints

    def bone_offsets(self) -> np.ndarray:
        """Offset of each joint from its parent at rest, shape (24, 3), metres."""
        rest = _REST * self.height
        off = np.zeros_like(rest)
        for j in range(1, N_JOINTS):
            factor = self.scale.get(JOINT_NAMES[j], self.scale.get(_PART[j], 1.0))
            off[j] = (rest[j] - rest[PARENTS[j]]) * factor
        return off

    def pelvis_height(self) -> float:
        """Height of the pelvis joint above the ground in the rest pose, metres."""
        return float(-self.rest_joints()[[7, 8], 1].mean() + self.height * _REST[7, 1])

    def mount_offsets(self) -> np.ndarray:
        """Each joint's mounting-point offset in its own frame, shape (24, 3), metres."""
        bones = self.bone_offsets()
        girth = self.scale.get("girth", 1.0)
        out = np.zeros((N_JOINTS, 3))
        for j, name in enumerate(JOINT_NAMES):
            child, frac, surface = MOUNTS[name]
            along = bones[child] * frac if child >= 0 else 0.0
            out[j] = along + np.asarray(surface) * self.height * girth
        return out

    def site_offsets(self, sites: SitePool) -> np.ndarray:
        """Each site's mounting point from its joint in the joint's frame, shape (S, 3), m:
        :meth:`mount_offsets` for joint sites, the capsule surface for surface sites."""
        out = self.mount_offsets()[list(sites.joints)]
        surf, offsets, _ = self._surface(sites)
        out[surf] = offsets
        return out

    def mount_rotations(self, sites: SitePool) -> torch.Tensor:
        rots = np.broadcast_to(np.eye(3), (len(sites), 3, 3)).copy()
        surf, _, r = self._surface(sites)
        rots[surf] = r
        return torch.from_numpy(rots)

    def _surface(self, sites: SitePool) -> tuple[list[int], np.ndarray, np.ndarray]:
        """Positions of the surface sites in ``sites``, their offsets and mounting rotations
        (:func:`placement.body.surface.surface_geometry`), computed once per body and pool:
        synthesis asks for both for every motion of a subject."""
        return _surface_geometry(self.height, tuple(sorted(self.scale.items())), sites)

    def forward_kinematics_cm(self, local, root):
        offsets = torch.as_tensor(self.bone_offsets(), dtype=local.dtype, device=local.device)
        return chain(local, offsets, PARENTS, root)

    def kinematics(self, rotations, translation, sites: SitePool | None):
        rotations = torch.as_tensor(rotations)
        lead = rotations.shape[:-3]
        rot = rotations.reshape(-1, N_JOINTS, 3, 3)
        dt, dev = rot.dtype, rot.device
        trans = torch.as_tensor(translation, dtype=dt, device=dev).reshape(-1, 3)
        glob, joints = self.forward_kinematics_cm(to_component_major(rot), trans.T)
        mounts = None
        if sites is not None:
            idx = list(sites.joints)
            off = torch.as_tensor(self.site_offsets(sites), dtype=dt, device=dev)
            mounts = joints[idx] + apply_cm(glob[idx], off[..., None])
            mounts = from_component_major(mounts).reshape(*lead, len(idx), 3)
        glob = from_component_major(glob).reshape(*lead, N_JOINTS, 3, 3)
        return glob, from_component_major(joints).reshape(*lead, N_JOINTS, 3), mounts


@functools.lru_cache(maxsize=64)
def _surface_geometry(height: float, scale: tuple, sites: SitePool):
    surf = [i for i, s in enumerate(sites) if s.surface is not None]
    if not surf:
        return surf, np.zeros((0, 3)), np.zeros((0, 3, 3))
    body = Skeleton(height, dict(scale))
    offsets, rotations = surface_geometry(
        body.bone_offsets(), height, body.scale.get("girth", 1.0), [sites[i] for i in surf]
    )
    return surf, offsets, rotations


def skeleton_body(path: str | None = None) -> None:
    """The ``skeleton`` body plug-in: the built-in skeleton, which datasets take as
    ``body=None`` (each subject's proportions are the dataset's own)."""
    if path:
        raise ValueError(f"the built-in skeleton takes no path; got {path!r}")
    return None
