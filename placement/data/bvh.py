"""Motion capture in BVH files as a dataset: each file retargeted onto the built-in
skeleton's 24 SMPL joints, then IMUs synthesised at any pool as for the built-in data.

``data.source = "bvh:PATH"`` (a file, a folder searched recursively, or a glob).  Files are
read with bvhio (a maintained BVH library), each joint with its own channel order.

Retargeting
-----------
1. **Joint names.**  A source joint is matched to an SMPL joint by name: the rigs that name
   their joints ``Hips``, ``LeftUpLeg``, ``LeftArm``, ... (CMU, Mixamo with its
   ``mixamorig:`` prefix, Ubisoft LaFAN1, Perception Neuron, Rokoko) and the Xsens MVN export
   (``Hips``, ``Chest``, ``LeftCollar``, ``LeftShoulder``, ``LeftHip``, ...), told apart by
   their names.  The spine joints between the hips and the neck, however many, become
   ``spine1`` (the first), ``spine3`` (the last) and ``spine2`` (the middle one).  A user map
   (``data.params.joint_map = {"their_name" = "smpl_joint"}``) adds to or overrides these;
   joints left unmatched (fingers, twist bones, extra neck levels) are ignored, their
   rotation carried by the matched joints above and below them.
2. **Facing and units.**  The rest pose's up (pelvis to head) and left (right to left hip)
   directions turn the file's world frame into the body's (y up, x to the left, facing
   +z).  Lengths are metres, centimetres or inches, told from the rest pose's head height
   (or ``units``); the subject's body is the built-in skeleton at that height.
3. **Rest pose.**  A BVH joint's frame is aligned with the world at rest, whatever the pose
   the offsets draw (T-pose, A-pose).  Each SMPL joint's global rotation is the matched
   source joint's, followed by the rotation that takes the built-in skeleton's bone
   (joint to child) onto the source's rest bone, so that every bone points where the
   file's does in every frame; an A-pose rig and a T-pose rig of the same motion give the
   same poses.  The pelvis is aligned by two directions (up the spine, across the hips);
   a joint without a child bone keeps its parent's alignment.
4. **Missing joints** (spine levels, collars, wrists, hands, feet) hold their parent's
   global rotation (a local rotation of zero), and the dataset says which
   (:attr:`PoseDataset.notes`).  A file without the hips, the knees, the shoulders and the
   elbows is refused, naming them and ``joint_map``.
5. Every file is resampled to 60 Hz from its own frame time.
"""

from __future__ import annotations

import glob as globbing
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from placement.body.motion import TARGET_FPS, Motion
from placement.body.pools import pool_from_spec
from placement.body.skeleton import Skeleton
from placement.core.errors import InputError
from placement.core.optional import require
from placement.core.sites import JOINT_NAMES, PARENTS, SMPL_SITES, SitePool
from placement.data.datasets import PoseDataset, from_motions

#: limb joints, by the names of the rigs that call the hips ``Hips`` and the upper arm
#: ``LeftArm`` (CMU, Mixamo, LaFAN1, Perception Neuron, Rokoko): "Left"/"Right" + name
LIMBS_ARM_NAMED = {
    "UpLeg": "hip", "Thigh": "hip", "Leg": "knee", "Shin": "knee", "Foot": "ankle",
    "ToeBase": "foot", "Toe": "foot", "Shoulder": "collar", "Arm": "shoulder",
    "ForeArm": "elbow", "Hand": "wrist", "HandIndex1": "hand", "FingerBase": "hand",
}  # fmt: skip
#: the Xsens MVN BVH export's limb names
LIMBS_XSENS = {
    "Hip": "hip", "Knee": "knee", "Ankle": "ankle", "Toe": "foot", "Collar": "collar",
    "Shoulder": "shoulder", "Elbow": "elbow", "Wrist": "wrist",
}  # fmt: skip
#: joints a retargeting cannot do without (the rest may be held)
REQUIRED = ("pelvis", "left_hip", "right_hip", "left_knee", "right_knee", "left_shoulder",
            "right_shoulder", "left_elbow", "right_elbow")  # fmt: skip
#: rest-pose head height of the built-in skeleton, as a fraction of its standing height
_HEAD_OVER_HEIGHT = 0.888
#: which child's bone aligns a joint with several children (the spine's, not the limbs')
_MAIN_CHILD = {0: 3, 9: 12}


class _Source:
    """One BVH file as arrays: joint names, parents, rest positions (J, 3) in the file's
    units and frame, and per frame each joint's global rotation (T, J, 3, 3) and the root's
    position (T, 3)."""

    def __init__(self, path: Path):
        bvhio = require("bvhio", "mocap", "BVH files")
        try:
            container = bvhio.readAsBvh(str(path))
        except Exception as exc:  # its parser raises SyntaxError and kin
            raise InputError(f"{path} is not a BVH file bvhio can read ({exc})") from None
        joints = container.Root.layout()
        self.names = [_plain_name(j.Name) for j, _, _ in joints]
        index = {id(j): i for i, (j, _, _) in enumerate(joints)}
        self.parents = [-1] * len(joints)
        for j, i, _ in joints:
            for child in j.Children:
                self.parents[index[id(child)]] = i
        offsets = np.array([list(j.Offset) for j, _, _ in joints], dtype=np.float64)
        self.rest = np.zeros_like(offsets)
        for i, p in enumerate(self.parents):
            self.rest[i] = offsets[i] + (self.rest[p] if p >= 0 else 0.0)
        self.end = [np.array(list(j.EndSite), dtype=np.float64) if not j.Children else None
                    for j, _, _ in joints]  # fmt: skip
        frames = min(len(j.Keyframes) for j, _, _ in joints)
        if frames < 2:
            raise InputError(f"{path} holds {frames} frame(s); a recording needs two or more")
        quat = np.array([[[k.Rotation.x, k.Rotation.y, k.Rotation.z, k.Rotation.w]
                          for k in j.Keyframes[:frames]] for j, _, _ in joints])  # fmt: skip
        local = (
            Rotation.from_quat(quat.reshape(-1, 4)).as_matrix().reshape(len(joints), frames, 3, 3)
        )
        self.glob = np.empty((frames, len(joints), 3, 3))
        for i, p in enumerate(self.parents):
            self.glob[:, i] = local[i] if p < 0 else self.glob[:, p] @ local[i]
        self.root_position = np.array([list(k.Position) for k in container.Root.Keyframes[:frames]])
        self.fps = 1.0 / float(container.FrameTime) if container.FrameTime else 0.0
        if not np.isfinite(self.fps) or self.fps <= 0:
            raise InputError(f"{path}: its Frame Time {container.FrameTime} is not a duration")


def _plain_name(name: str) -> str:
    """A joint name without a rig's namespace (``mixamorig:LeftArm`` -> ``LeftArm``)."""
    return re.split(r"[:|]", name)[-1]


def joint_matches(
    names: Sequence[str], parents: Sequence[int], joint_map: Mapping[str, str] | None = None
) -> dict[int, int]:
    """SMPL joint index -> source joint index, from the names (see the module's text)."""
    have = {n: i for i, n in enumerate(names)}
    xsens = "LeftCollar" in have or "Chest" in have
    limbs = LIMBS_XSENS if xsens else LIMBS_ARM_NAMED
    out: dict[int, int] = {}
    if "Hips" in have:
        out[0] = have["Hips"]
    for side, smpl_side in (("Left", "left"), ("Right", "right")):
        for part, smpl in limbs.items():
            if f"{side}{part}" in have:
                out.setdefault(JOINT_NAMES.index(f"{smpl_side}_{smpl}"), have[f"{side}{part}"])
    for name in ("Neck", "Head"):
        if name in have:
            out[JOINT_NAMES.index(name.lower())] = have[name]
    if 0 in out and 12 in out:  # the spine: the joints between the hips and the neck
        chain, j = [], parents[out[12]]
        while j >= 0 and j != out[0]:
            chain.append(j)
            j = parents[j]
        chain.reverse()
        if chain:
            out[3] = chain[0]
            if len(chain) > 1:
                out[9] = chain[-1]
            if len(chain) > 2:
                out[6] = chain[len(chain) // 2]
    for theirs, smpl in (joint_map or {}).items():
        if theirs not in have:
            raise InputError(f"joint_map names {theirs!r}, which is not a joint of the file "
                             f"({', '.join(names)})")  # fmt: skip
        if smpl not in JOINT_NAMES:
            raise InputError(f"joint_map maps {theirs!r} to {smpl!r}, not an SMPL joint "
                             f"({', '.join(JOINT_NAMES)})")  # fmt: skip
        out[JOINT_NAMES.index(smpl)] = have[theirs]
    return out


def _frame(src: _Source, match: dict[int, int]) -> np.ndarray:
    """The rotation from the file's world frame to the body's: the rest pose's line from
    the pelvis to the head (or neck, or spine) onto the built-in skeleton's, and its line
    from the right hip to the left one onto the skeleton's (y up, x to the left)."""
    rest = Skeleton().rest_joints()
    top = next(j for j in (15, 12, 9, 6, 3) if j in match)
    theirs = [src.rest[match[top]] - src.rest[match[0]], src.rest[match[1]] - src.rest[match[2]]]
    ours = [rest[top] - rest[0], rest[1] - rest[2]]
    return Rotation.align_vectors(ours, theirs, weights=[10.0, 1.0])[0].as_matrix()


def _scale(src: _Source, match: dict[int, int], world: np.ndarray, units: str | None) -> float:
    """Metres per file unit: ``units`` (m, cm, inch), else told from the head's rest height."""
    known = {"m": 1.0, "cm": 0.01, "inch": 0.0254}
    if units is not None:
        if units not in known:
            raise InputError(f"units must be one of {', '.join(known)}; got {units!r}")
        return known[units]
    heights = (src.rest @ world.T)[:, 1]
    top = next(match[j] for j in (15, 12) if j in match)
    span = float(heights[top] - heights.min())
    for unit, low, high in (("m", 0.4, 3.0), ("inch", 20.0, 100.0), ("cm", 100.0, 300.0)):
        if low <= span <= high:
            return known[unit]
    raise InputError(f"cannot tell the units of a skeleton {span:.3g} units from head to "
                     f"feet: give data.params.units (m, cm or inch)")  # fmt: skip


def _alignments(src: _Source, match: dict[int, int], world: np.ndarray,
                body: Skeleton) -> np.ndarray:  # fmt: skip
    """Per SMPL joint, the rotation ``C`` taking the built-in skeleton's rest bone onto the
    file's (in the body's frame), (24, 3, 3)."""
    rest = body.rest_joints()
    src_rest = src.rest @ world.T
    out = np.tile(np.eye(3), (24, 1, 1))
    children = {j: [k for k in range(24) if PARENTS[k] == j] for j in range(24)}
    for j in range(24):  # parents first: a leaf inherits its parent's alignment
        if j not in match:
            out[j] = out[PARENTS[j]] if j else np.eye(3)
            continue
        kids = [k for k in children[j] if k in match]
        if j == 0 and {1, 2, 3} <= set(match):
            ours = [rest[3] - rest[0], rest[1] - rest[2]]
            theirs = [src_rest[match[3]] - src_rest[match[0]],
                      src_rest[match[1]] - src_rest[match[2]]]  # fmt: skip
            out[0] = Rotation.align_vectors(theirs, ours, weights=[10.0, 1.0])[0].as_matrix()
            continue
        child = _MAIN_CHILD.get(j) if _MAIN_CHILD.get(j) in kids else (kids[0] if kids else None)
        if child is None:
            out[j] = out[PARENTS[j]]
            continue
        ours = rest[child] - rest[j]
        theirs = src_rest[match[child]] - src_rest[match[j]]
        out[j] = Rotation.align_vectors([theirs], [ours])[0].as_matrix()
    return out


def retarget(src: _Source, match: dict[int, int], units: str | None = None) -> tuple[
    np.ndarray, np.ndarray, float]:  # fmt: skip
    """Local SMPL joint rotations (T, 24, 3, 3), root translation (T, 3) in metres and the
    subject's standing height (m) of a BVH source on the built-in skeleton."""
    world = _frame(src, match)
    scale = _scale(src, match, world, units)
    heights = (src.rest @ world.T)[:, 1] * scale
    top = next(match[j] for j in (15, 12) if j in match)
    height = float(np.clip((heights[top] - heights.min()) / _HEAD_OVER_HEIGHT, 0.6, 2.4))
    body = Skeleton(height=height)
    align = _alignments(src, match, world, body)
    t = len(src.glob)
    glob = np.empty((t, 24, 3, 3))
    for j in range(24):
        if j in match:  # the source's rotation in the body's frame, then the rest alignment
            glob[:, j] = world @ src.glob[:, match[j]] @ world.T @ align[j]
        else:
            glob[:, j] = glob[:, PARENTS[j]] if j else np.eye(3)
    local = glob.copy()
    for j in range(1, 24):
        local[:, j] = np.swapaxes(glob[:, PARENTS[j]], -1, -2) @ glob[:, j]
    translation = src.root_position @ world.T * scale
    return local, translation, height


def bvh_files(path: str | Path) -> list[Path]:
    """The ``.bvh`` files a path names: the file, the folder's (recursively), or a glob's."""
    text = str(Path(path).expanduser())
    if any(c in text for c in "*?["):
        found = sorted(Path(p) for p in globbing.glob(text, recursive=True))
    elif Path(text).is_dir():
        found = sorted(Path(text).rglob("*.bvh")) + sorted(Path(text).rglob("*.BVH"))
    else:
        found = [Path(text)] if Path(text).is_file() else []
    found = [p for p in found if p.suffix.lower() == ".bvh"]
    if not found:
        raise InputError(f"no BVH files at {text!r}: give a .bvh file, a folder holding some, "
                         f"or a glob (bvh:captures/**/*.bvh)")  # fmt: skip
    return found


def _subjects(files: list[Path], root: Path, subjects: Mapping[str, str] | None) -> list[str]:
    """Each file's subject: from ``subjects`` (file stem or name -> subject), else its folder
    below the root when the files lie in three or more folders, else the file itself."""
    folders = {f.parent for f in files}
    out = []
    for f in files:
        given = (subjects or {}).get(f.name) or (subjects or {}).get(f.stem)
        if given is not None:
            out.append(str(given))
        elif len(folders) >= 3:
            out.append(str(f.parent.relative_to(root)) if root in f.parents else f.parent.name)
        else:
            out.append(f.stem)
    return out


def bvh_dataset(
    path: str | Path,
    *,
    joint_map: Mapping[str, str] | None = None,
    units: str | None = None,
    subjects: Mapping[str, str] | None = None,
    pool: SitePool | str = SMPL_SITES,
    smoothing: int = 1,
    progress: bool = False,
) -> PoseDataset:
    """BVH motion capture retargeted onto the built-in skeleton, with IMUs synthesised.

    Parameters
    ----------
    path : path
        A ``.bvh`` file, a folder (searched recursively) or a glob.
    joint_map : mapping, optional
        Source joint name -> SMPL joint name, added to (and overriding) the names the
        module recognises.
    units : {"m", "cm", "inch"}, optional
        The files' length unit (default: told from the rest pose's size).
    subjects : mapping, optional
        File name or stem -> subject (default: the folder when the files lie in three or
        more folders, else each file is its own subject).
    pool : SitePool or str
        Sites to synthesise (``"joints"``, ``"surface:N"``, ...).
    smoothing : int
        Finite-difference half-width for acceleration.
    progress : bool

    Returns
    -------
    PoseDataset
        One recording per file (activity: the file's stem), at 60 Hz; ``notes`` says which
        SMPL joints were held in which files.
    """
    files = bvh_files(path)
    root = Path(str(path)).expanduser()
    root = root if root.is_dir() else files[0].parent
    names = _subjects(files, root, subjects)
    motions, bodies, held = [], {}, {}
    for f, subject in zip(files, names):
        src = _Source(f)
        match = joint_matches(src.names, src.parents, joint_map)
        missing = [JOINT_NAMES[j] for j in range(24) if j not in match]
        lacking = [j for j in REQUIRED if j in missing]
        if lacking:
            raise InputError(
                f"{f}: no joint matches {', '.join(lacking)} (its joints: "
                f"{', '.join(src.names)}); map them with data.params.joint_map = "
                f'{{ "their_name" = "smpl_joint" }}'
            )
        local, translation, height = retarget(src, match, units)
        if missing:
            held.setdefault(", ".join(missing), []).append(f.name)
        motion = Motion(local.astype(np.float32), translation.astype(np.float32), src.fps,
                        subject=subject, activity=f.stem, source="bvh")  # fmt: skip
        motions.append(motion.resample(TARGET_FPS))
        bodies.setdefault(subject, Skeleton(height=height))
    dataset = from_motions(motions, bodies, pool_from_spec(pool), smoothing=smoothing,
                           name="bvh", progress=progress)  # fmt: skip
    dataset.notes = [f"held (no matching joint): {joints} in {', '.join(where)}"
                     for joints, where in held.items()]  # fmt: skip
    return dataset


def describe_matches(
    path: str | Path, joint_map: Mapping[str, str] | None = None
) -> dict[str, Any]:
    """Which source joint each SMPL joint takes in the first file at ``path``, and which
    SMPL joints are held: to check a rig before a run."""
    src = _Source(bvh_files(path)[0])
    match = joint_matches(src.names, src.parents, joint_map)
    return {"matched": {JOINT_NAMES[j]: src.names[i] for j, i in sorted(match.items())},
            "held": [JOINT_NAMES[j] for j in range(24) if j not in match]}  # fmt: skip
