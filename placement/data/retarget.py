"""Motion of another skeleton retargeted onto the built-in one's 24 SMPL joints: the part
that BVH and MVNX sources share (:mod:`placement.data.bvh`, :mod:`placement.data.mvnx`).

A source gives a :class:`Skeletal`: its joints' names and parents, their rest positions, and
per frame each joint's global rotation *relative to its rest* (the identity at rest) and the
root's position.  :func:`retarget` then

- turns the source's world frame into the body's, by the rest pose's line from the pelvis to
  the head and its line across the hips, matched to the built-in skeleton's (y up, x to the
  subject's left, facing +z);
- tells the length unit (m, cm, inch) from the rest pose's head height, unless given, and
  takes the subject's standing height from it;
- aligns every bone: an SMPL joint's global rotation is its source joint's followed by the
  rotation that takes the built-in skeleton's rest bone (joint to child) onto the source's,
  so that each bone points where the source's does in every frame whatever the rest pose
  (T-pose, A-pose); the pelvis is aligned by two lines (up the spine, across the hips), and
  a joint without a matched child keeps its parent's alignment;
- holds an SMPL joint with no source joint at its parent's rotation (a local rotation of 0).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from placement.body.filtering import Lowpass, capture_notes, captured
from placement.body.motion import TARGET_FPS, Motion
from placement.body.pools import pool_from_spec
from placement.body.skeleton import Skeleton
from placement.core.errors import InputError
from placement.core.sites import JOINT_NAMES, PARENTS, SitePool
from placement.data.datasets import PoseDataset, from_motions

#: joints a retargeting cannot do without (the rest may be held)
REQUIRED = ("pelvis", "left_hip", "right_hip", "left_knee", "right_knee", "left_shoulder",
            "right_shoulder", "left_elbow", "right_elbow")  # fmt: skip
#: the joints a rest pose's height is read at, best first: head, neck, then the spine
_TOPS = (15, 12, 9, 6, 3)
#: which child's bone aligns a joint with several children (the spine's, not the limbs')
_MAIN_CHILD = {0: 3, 9: 12}


@dataclass
class Skeletal:
    """A source skeleton's motion.

    Parameters
    ----------
    names : list of str
    parents : list of int
        Each joint's parent index (-1: the root).
    rest : ndarray, shape (J, 3)
        Rest positions, in the source's units and world frame.
    glob : ndarray, shape (T, J, 3, 3)
        Each joint's global rotation relative to its rest orientation.
    root_position : ndarray, shape (T, 3)
    fps : float
    """

    names: list[str]
    parents: list[int]
    rest: np.ndarray
    glob: np.ndarray
    root_position: np.ndarray
    fps: float


def world_frame(src: Skeletal, match: dict[int, int]) -> np.ndarray:
    """The rotation from the file's world frame to the body's: the rest pose's line from
    the pelvis to the head (or neck, or spine) onto the built-in skeleton's, and its line
    from the right hip to the left one onto the skeleton's (y up, x to the left)."""
    rest = Skeleton().rest_joints()
    top = _top(match)
    theirs = [src.rest[match[top]] - src.rest[match[0]], src.rest[match[1]] - src.rest[match[2]]]
    ours = [rest[top] - rest[0], rest[1] - rest[2]]
    return Rotation.align_vectors(ours, theirs, weights=[10.0, 1.0])[0].as_matrix()


def _top(match: dict[int, int]) -> int:
    """The highest matched joint of head, neck and spine (an SMPL index)."""
    found = [j for j in _TOPS if j in match]
    if not found:
        raise InputError("no head, neck or spine joint matches: the rest pose's up cannot be "
                         "told; map one with data.params.joint_map")  # fmt: skip
    return found[0]


def _height(src_heights: np.ndarray, match: dict[int, int]) -> float:
    """The subject's standing height, from the rest height of its highest joint (metres in,
    metres out) over that joint's share of the built-in skeleton's height."""
    ours = Skeleton()
    rest = ours.rest_joints()[:, 1]
    top = _top(match)
    share = (rest[top] - rest.min()) / ours.height
    return float((src_heights[match[top]] - src_heights.min()) / share)


def metres_per_unit(
    src: Skeletal, match: dict[int, int], world: np.ndarray, units: str | None
) -> float:
    """Metres per file unit: ``units`` (m, cm, inch), else told from the head's rest height."""
    known = {"m": 1.0, "cm": 0.01, "inch": 0.0254}
    if units is not None:
        if units not in known:
            raise InputError(f"units must be one of {', '.join(known)}; got {units!r}")
        return known[units]
    span = _height((src.rest @ world.T)[:, 1], match)
    for unit, low, high in (("m", 0.4, 3.0), ("inch", 20.0, 100.0), ("cm", 100.0, 300.0)):
        if low <= span <= high:
            return known[unit]
    raise InputError(f"cannot tell the units of a skeleton {span:.3g} units tall: give "
                     f"data.params.units (m, cm or inch)")  # fmt: skip


def _alignments(src: Skeletal, match: dict[int, int], world: np.ndarray,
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


def retarget(src: Skeletal, match: dict[int, int], units: str | None = None) -> tuple[
    np.ndarray, np.ndarray, Skeleton]:  # fmt: skip
    """Local SMPL joint rotations (T, 24, 3, 3) and root translation (T, 3) in metres of a
    source on the built-in skeleton, and that skeleton: the subject's standing height and the
    rig's proportions (:func:`proportions`)."""
    world = world_frame(src, match)
    scale = metres_per_unit(src, match, world, units)
    rest = src.rest @ world.T * scale  # metres, in the body's frame
    height = float(np.clip(_height(rest[:, 1], match), 0.6, 2.4))
    body = Skeleton(height, proportions(rest, match, height))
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
    return local, translation, body


#: the bones measured one by one (a joint and its parent: thighs, shins, upper arms, forearms)
_LIMBS = (4, 5, 7, 8, 18, 19, 20, 21)
#: the other body parts, and the joint pairs whose rest distance measures each
_PARTS = {"torso": ((0, 12),), "width": ((1, 2), (16, 17)), "foot": ((7, 10), (8, 11))}
#: proportions further than this from the built-in skeleton's are clipped to it
PROPORTION_RANGE = (0.7, 1.3)


def proportions(rest: np.ndarray, match: dict[int, int], height: float) -> dict[str, float]:
    """The rig's proportions as the built-in skeleton's ``scale``: each limb bone's rest length
    over the built-in skeleton's at ``height`` (keyed by its joint: ``"left_knee"`` is the left
    thigh), and for the torso (pelvis to neck), the width (the hips' and the shoulders' spans)
    and the feet (ankle to toe) one factor each.  What the rig lacks is left out (1.0); ratios
    are clipped to :data:`PROPORTION_RANGE` and rounded to 1e-3.

    Parameters
    ----------
    rest : ndarray, shape (J, 3)
        The rig's rest positions in the body's frame, metres.
    match : dict
        SMPL joint -> rig joint.
    height : float
        The subject's standing height, metres.
    """
    ours = Skeleton(height=height).rest_joints()
    groups = {JOINT_NAMES[j]: ((PARENTS[j], j),) for j in _LIMBS} | _PARTS
    out = {}
    for name, pairs in groups.items():
        pairs = [(a, b) for a, b in pairs if a in match and b in match]
        if not pairs:
            continue
        theirs = sum(np.linalg.norm(rest[match[a]] - rest[match[b]]) for a, b in pairs)
        built_in = sum(np.linalg.norm(ours[a] - ours[b]) for a, b in pairs)
        out[name] = round(float(np.clip(theirs / built_in, *PROPORTION_RANGE)), 3)
    return out


def source_files(path: str | Path, suffix: str, what: str) -> list[Path]:
    """The files a path names: the file, the folder's (recursively), or a glob's, those
    ending in ``suffix`` (any case)."""
    import glob as globbing

    text = str(Path(path).expanduser())
    if any(c in text for c in "*?["):
        found = sorted(Path(p) for p in globbing.glob(text, recursive=True))
    elif Path(text).is_dir():
        found = sorted(p for p in Path(text).rglob("*") if p.is_file())
    else:
        found = [Path(text)] if Path(text).is_file() else []
    found = [p for p in found if p.suffix.lower() == suffix]
    if not found:
        raise InputError(
            f"no {what} files at {text!r}: give a {suffix} file, a folder holding some, or "
            f"a glob ({what.lower()}:captures/**/*{suffix})"
        )
    return found


def check_matches(
    match: dict[int, int],
    names: Sequence[str],
    where: str | Path,
    held: dict[str, list[str]] | None = None,
) -> list[str]:
    """The SMPL joints ``match`` lacks (to be held), refusing a match without the
    :data:`REQUIRED` ones, naming the source's joints and ``joint_map``.  With ``held``, the
    file ``where`` is noted there under the joints it lacks (what a dataset's notes say)."""
    missing = [JOINT_NAMES[j] for j in range(24) if j not in match]
    lacking = [j for j in REQUIRED if j in missing]
    if lacking:
        raise InputError(
            f"{where}: no joint matches {', '.join(lacking)} (its joints: {', '.join(names)}); "
            f'map them with data.params.joint_map = {{ "their_name" = "smpl_joint" }}'
        )
    if missing and held is not None:
        held.setdefault(", ".join(missing), []).append(Path(where).name)
    return missing


def subjects_of(path: str | Path, files: list[Path],
                subjects: Mapping[str, str] | None) -> list[str]:  # fmt: skip
    """Each file's subject: from ``subjects`` (file name or stem -> subject), else its folder
    below ``path`` when the files lie in three or more folders, else the file itself."""
    root = Path(str(path)).expanduser()
    root = root if root.is_dir() else files[0].parent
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


def motion_of(src: Skeletal, match: dict[int, int], units: str | None, subject: str,
              activity: str, source: str,
              lowpass_hz: Lowpass = "auto") -> tuple[Motion, Skeleton]:  # fmt: skip
    """The retargeted motion at 60 Hz, low-passed at the file's own rate as ``lowpass_hz``
    says (:func:`placement.body.filtering.captured`), and the subject's skeleton."""
    local, translation, body = retarget(src, match, units)
    motion = Motion(local.astype(np.float32), translation.astype(np.float32), src.fps,
                    subject=subject, activity=activity, source=source)  # fmt: skip
    ready = captured(motion, lowpass_hz, body, label=activity)
    return ready.resample(TARGET_FPS), body


def synthesised(motions: list[Motion], bodies: dict[str, Skeleton], pool: SitePool | str,
                smoothing: int, name: str, held: dict[str, list[str]]) -> PoseDataset:  # fmt: skip
    """IMUs synthesised for retargeted motions, each subject on its skeleton (``bodies``:
    subject -> the built-in skeleton at the subject's height and proportions); ``held``
    (joints -> files) and what the low-pass did become the dataset's notes."""
    dataset = from_motions(motions, bodies, pool_from_spec(pool), smoothing=smoothing, name=name)
    dataset.notes = [f"held (no matching joint): {joints} in {', '.join(where)}"
                     for joints, where in held.items()]  # fmt: skip
    dataset.notes += capture_notes(motions)
    return dataset
