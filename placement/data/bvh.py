"""Motion capture in BVH files as a dataset: each file retargeted onto the built-in
skeleton's 24 SMPL joints, then IMUs synthesised at any pool as for the built-in data.

``data.source = "bvh:PATH"`` (a file, a folder searched recursively, or a glob).  Files are
read with bvhio (a maintained BVH library), each joint with its own channel order.

Joint names
-----------
A source joint is matched to an SMPL joint by name: the rigs that name their joints ``Hips``,
``LeftUpLeg``, ``LeftArm``, ... (CMU, Mixamo with its ``mixamorig:`` prefix, Ubisoft LaFAN1,
Perception Neuron, Rokoko) and the Xsens MVN export (``Hips``, ``Chest``, ``LeftCollar``,
``LeftShoulder``, ``LeftHip``, ...), and Blender's human metarig (Rigify: ``spine`` at the
pelvis, ``spine.004`` the neck, ``spine.006`` the head, ``upper_arm.L``, ``thigh.L``, ...,
with or without the ``DEF-`` prefix of a generated rig's deform bones), told apart by their
names.  The spine joints between the hips and the neck, however many, become ``spine1`` (the
first), ``spine3`` (the last) and ``spine2`` (the middle one).  A user map
(``data.params.joint_map = {"their_name" = "smpl_joint"}``) adds to or overrides these;
joints left unmatched (fingers, twist bones, extra neck levels) are ignored, their rotation
carried by the matched joints above and below.

A BVH joint's frame is aligned with the world at rest, whatever pose the offsets draw, so
the global rotations read from the channels are already relative to the rest;
:mod:`placement.data.retarget` does the rest (facing, units, bone alignment, held joints).
Every file is resampled to 60 Hz from its own frame time.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from placement.body.filtering import Lowpass, check_lowpass
from placement.core.errors import InputError
from placement.core.optional import require
from placement.core.sites import JOINT_NAMES, SMPL_SITES, SitePool
from placement.data.datasets import PoseDataset
from placement.data.retarget import (
    Skeletal,
    check_matches,
    motion_of,
    source_files,
    subjects_of,
    synthesised,
)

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
#: Blender's human metarig (Rigify), whose sides are suffixes: name + ".L" / ".R"
LIMBS_BLENDER = {
    "thigh": "hip", "shin": "knee", "foot": "ankle", "toe": "foot", "shoulder": "collar",
    "upper_arm": "shoulder", "forearm": "elbow", "hand": "wrist", "f_middle.01": "hand",
}  # fmt: skip
#: the pelvis, neck and head of each rig family: (pelvis, neck, head) names, first found
#: wins; Rigify's metarig calls its pelvis ``spine`` (then ``spine.001`` ...), the older basic
#: metarig ``hips`` (with a ``spine`` above it)
TRUNK_RIGIFY = (("spine",), ("spine.004", "neck"), ("spine.006", "head"))
TRUNK_BASIC = (("hips",), ("neck",), ("head",))
TRUNK_NAMED = (("Hips",), ("Neck",), ("Head",))


def read_skeletal(path: Path) -> Skeletal:
    """One BVH file as a :class:`~placement.data.retarget.Skeletal` (read with bvhio)."""
    bvhio = require("bvhio", "mocap", "BVH files")
    try:
        container = bvhio.readAsBvh(str(path))
    except Exception as exc:  # its parser raises SyntaxError and kin
        raise InputError(f"{path} is not a BVH file bvhio can read ({exc})") from None
    joints = [j for j, _, _ in container.Root.layout()]
    index = {id(j): i for i, j in enumerate(joints)}
    parents = [-1] * len(joints)
    for i, j in enumerate(joints):
        for child in j.Children:
            parents[index[id(child)]] = i
    offsets = np.array([list(j.Offset) for j in joints], dtype=np.float64)
    rest = np.zeros_like(offsets)
    for i, p in enumerate(parents):
        rest[i] = offsets[i] + (rest[p] if p >= 0 else 0.0)
    frames = min(len(j.Keyframes) for j in joints)
    if frames < 2:
        raise InputError(f"{path} holds {frames} frame(s); a recording needs two or more")
    if not container.FrameTime or not np.isfinite(container.FrameTime) or container.FrameTime <= 0:
        raise InputError(f"{path}: its Frame Time {container.FrameTime} is not a duration")
    quat = np.array([[[k.Rotation.x, k.Rotation.y, k.Rotation.z, k.Rotation.w]
                      for k in j.Keyframes[:frames]] for j in joints])  # fmt: skip
    if not np.isfinite(quat).all():
        raise InputError(f"{path}: a rotation channel holds NaN or an infinite value")
    local = Rotation.from_quat(quat.reshape(-1, 4)).as_matrix()
    local = local.reshape(len(joints), frames, 3, 3)
    glob = np.empty((frames, len(joints), 3, 3))
    for i, p in enumerate(parents):
        glob[:, i] = local[i] if p < 0 else glob[:, p] @ local[i]
    position = np.array([list(k.Position) for k in container.Root.Keyframes[:frames]])
    return Skeletal([_plain_name(j.Name) for j in joints], parents, rest, glob, position,
                    1.0 / float(container.FrameTime))  # fmt: skip


def _plain_name(name: str) -> str:
    """A joint name without a rig's namespace (``mixamorig:LeftArm`` -> ``LeftArm``)."""
    return re.split(r"[:|]", name)[-1]


def joint_matches(
    names: Sequence[str], parents: Sequence[int], joint_map: Mapping[str, str] | None = None
) -> dict[int, int]:
    """SMPL joint index -> source joint index, from the names (see the module's text)."""
    have = {n: i for i, n in enumerate(names)}
    if any(n.endswith((".L", ".R")) for n in names):  # Blender: a generated rig's DEF- bones
        for n, i in list(have.items()):
            if n.startswith("DEF-"):
                have.setdefault(n[4:], i)
        limbs = {f"{part}.{s[0].upper()}": f"{s}_{smpl}"
                 for s in ("left", "right") for part, smpl in LIMBS_BLENDER.items()}  # fmt: skip
        trunk = TRUNK_RIGIFY if "spine.001" in have else TRUNK_BASIC
    else:
        table = LIMBS_XSENS if ("LeftCollar" in have or "Chest" in have) else LIMBS_ARM_NAMED
        limbs = {f"{s.title()}{part}": f"{s}_{smpl}"
                 for s in ("left", "right") for part, smpl in table.items()}  # fmt: skip
        trunk = TRUNK_NAMED
    out: dict[int, int] = {}
    for theirs, smpl in limbs.items():
        if theirs in have:
            out.setdefault(JOINT_NAMES.index(smpl), have[theirs])
    for smpl, candidates in zip((0, 12, 15), trunk):
        found = next((have[c] for c in candidates if c in have), None)
        if found is not None:
            out[smpl] = found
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


def bvh_files(path: str | Path) -> list[Path]:
    """The ``.bvh`` files a path names: the file, the folder's (recursively), or a glob's."""
    return source_files(path, ".bvh", "BVH")


def bvh_dataset(
    path: str | Path,
    *,
    joint_map: Mapping[str, str] | None = None,
    units: str | None = None,
    subjects: Mapping[str, str] | None = None,
    pool: SitePool | str = SMPL_SITES,
    smoothing: int = 1,
    lowpass_hz: Lowpass = "auto",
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
    lowpass_hz : "auto", float, "none" or None
        Zero-phase low-pass of the motion at the file's own rate before synthesis:
        ``"auto"`` (default) filters at 10 Hz only a file whose motion is noise for its frame
        rate, a number always filters at that cutoff, ``"none"`` or ``None`` never
        (docs/howto/bvh.md).

    Returns
    -------
    PoseDataset
        One recording per file (activity: the file's stem), at 60 Hz; ``notes`` says which
        SMPL joints were held in which files and which files were low-passed.
    """
    check_lowpass(lowpass_hz)
    files = bvh_files(path)
    motions, bodies, held = [], {}, {}
    for f, subject in zip(files, subjects_of(path, files, subjects)):
        src = read_skeletal(f)
        match = joint_matches(src.names, src.parents, joint_map)
        check_matches(match, src.names, f, held)
        motion, body = motion_of(src, match, units, subject, f.stem, "bvh", lowpass_hz)
        motions.append(motion)
        bodies.setdefault(subject, body)
    return synthesised(motions, bodies, pool, smoothing, "bvh", held)


def describe_matches(
    path: str | Path, joint_map: Mapping[str, str] | None = None
) -> dict[str, Any]:
    """Which source joint each SMPL joint takes in the first file at ``path``, and which
    SMPL joints are held: to check a rig before a run."""
    src = read_skeletal(bvh_files(path)[0])
    match = joint_matches(src.names, src.parents, joint_map)
    return {"matched": {JOINT_NAMES[j]: src.names[i] for j, i in sorted(match.items())},
            "held": [JOINT_NAMES[j] for j in range(24) if j not in match]}  # fmt: skip
