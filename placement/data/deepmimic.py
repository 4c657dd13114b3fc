"""Real human motion clips: the DeepMimic humanoid clips that ship with pybullet.

``pybullet_data/data/motions/humanoid3d_*.txt`` (optional extra ``imuoptimize[mocap]``) hold
15 motion-capture clips (walk, run, jump, kicks, punch, dances, cartwheel, backflip, crawl,
get-ups, roll, spins; about 34 s).  Each is JSON with ``Frames``, every frame 44 numbers:
[0] duration (s), [1:4] root position, [4:8] root orientation, [8:12] chest, [12:16] neck,
[16:20] right hip, [20] right knee angle, [21:25] right ankle, [25:29] right shoulder,
[29] right elbow angle, [30:34] left hip, [34] left knee, [35:39] left ankle, [39:43] left
shoulder, [43] left elbow.  Quaternions are stored w first.

Retargeting onto the SMPL skeleton
----------------------------------
The humanoid is y-up and faces +x with its right side towards +z, arms hanging at rest.
SMPL is y-up, faces +z, its left towards +x, arms horizontal at rest.  So

1. every DeepMimic global rotation G is mapped to SMPL's axes: ``C G C^T`` with
   ``C = [[0, 0, -1], [0, 1, 0], [1, 0, 0]]`` (SMPL x = -DeepMimic z, SMPL z = DeepMimic x);
   positions are mapped by ``C`` too;
2. each SMPL segment's global rotation is that of its DeepMimic segment times the rest-pose
   offset (the arms: a 90° rotation that lowers SMPL's T-pose arm to DeepMimic's rest);
3. local SMPL rotations follow (``G_parent^T G``).  Joint map: root → pelvis; chest →
   spine1, spine2, spine3 (a third of the chest rotation each); neck → neck; hips, knees
   (revolute about the lateral axis), ankles, shoulders, elbows (revolute) → their SMPL
   namesakes.  Collars, head, wrists, hands and feet have no counterpart: identity locally.

Clips are resampled to 60 Hz on C2 splines (:func:`~placement.body.motion.interpolate_rotations`):
five of them are recorded at 16-30 Hz, and linear interpolation would give their synthesised
accelerations a 0 / 2x zigzag at every source frame.

``imuopt show --clip walk`` draws a clip, which is how this mapping was checked.

Leave-clips-out protocol
------------------------
:data:`HELD_OUT_CLIPS` (getup_faceup, jump, punch, spinkick, walk: floor work, flight,
upper body, a spin, gait) are the fixed evaluation set: they are never trained on, never
used for early stopping, and the generator is not tuned by looking at them.
:data:`VALIDATION_CLIPS` (dance_b, kick) stop training early; the other eight
(:data:`TRAINING_CLIPS`) may be trained on, retimed, mirrored and blended
(:func:`deepmimic_dataset`).  Every clip is its own subject and its augmented copies keep
that subject, so a subject split is a clip split.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from functools import partial
from pathlib import Path

import numpy as np
from scipy.interpolate import interp1d
from scipy.spatial.transform import Rotation, Slerp

from placement.body.motion import TARGET_FPS, Motion, interpolate_positions, interpolate_rotations
from placement.body.rom import joint_angles
from placement.body.skeleton import Skeleton
from placement.core.sites import SMPL_SITES, SitePool
from placement.data.augment import blend_motions, perturb_motion
from placement.data.datasets import PoseDataset, from_motions
from placement.data.extended_activities import (
    CLIP_COORDINATION_FILE,
    CoordinationModel,
    activity_angles,
)

#: The 15 clips pybullet ships (``pybullet_data/data/motions/humanoid3d_*.txt``).
CLIPS = (
    "backflip", "cartwheel", "crawl", "dance_a", "dance_b", "getup_facedown", "getup_faceup",
    "jump", "kick", "punch", "roll", "run", "spin", "spinkick", "walk",
)  # fmt: skip
#: The fixed evaluation clips: never trained on, validated on or looked at to tune anything.
HELD_OUT_CLIPS = ("getup_faceup", "jump", "punch", "spinkick", "walk")
#: Clips for early stopping.
VALIDATION_CLIPS = ("dance_b", "kick")
#: Clips that may be trained on (and augmented).
TRAINING_CLIPS = tuple(c for c in CLIPS if c not in HELD_OUT_CLIPS + VALIDATION_CLIPS)
_PARTS = {"train": TRAINING_CLIPS, "val": VALIDATION_CLIPS, "test": HELD_OUT_CLIPS}


def clip_subject(name: str) -> str:
    """The subject label of a clip (and of its augmented copies)."""
    return f"deepmimic:{name}"


def clips_of(part: str) -> tuple[str, ...]:
    """The clips of a leave-clips-out part: ``"train"``, ``"val"``, ``"test"`` or ``"all"``."""
    if part == "all":
        return CLIPS
    if part not in _PARTS:
        raise KeyError(f"unknown part {part!r}; parts: train, val, test, all")
    return _PARTS[part]


C = np.array([[0.0, 0, -1], [0, 1, 0], [1, 0, 0]])
_Q = {
    "root": 4,
    "chest": 8,
    "neck": 12,
    "right_hip": 16,
    "right_ankle": 21,
    "right_shoulder": 25,
    "left_hip": 30,
    "left_ankle": 35,
    "left_shoulder": 39,
}
_ANGLE = {"right_knee": 20, "right_elbow": 29, "left_knee": 34, "left_elbow": 43}


def clip_dir() -> Path:
    try:
        import pybullet_data
    except ImportError:
        raise ImportError(
            "the DeepMimic clips ship with pybullet: pip install 'imuoptimize[mocap]'"
        ) from None
    return Path(pybullet_data.getDataPath()) / "data" / "motions"


def clip_names() -> list[str]:
    return sorted(p.stem.removeprefix("humanoid3d_") for p in clip_dir().glob("humanoid3d_*.txt"))


def _quat(frames: np.ndarray, i: int) -> Rotation:
    wxyz = frames[:, i : i + 4]
    return Rotation.from_quat(wxyz[:, [1, 2, 3, 0]])


def _to_smpl(r: Rotation) -> np.ndarray:
    return C @ r.as_matrix() @ C.T


def _linear_rotations(times, rotations: Rotation, new_times) -> Rotation:
    return Slerp(times, rotations)(new_times)


def _linear_values(times, values: np.ndarray, new_times) -> np.ndarray:
    return interp1d(times, values, axis=0)(new_times)


def read_clip(path: str | Path, fps: float = TARGET_FPS, interpolation: str = "spline") -> Motion:
    """One DeepMimic clip retargeted to an SMPL-topology Motion at ``fps``.

    ``interpolation="linear"`` (slerp and linear positions) is the library's earlier
    resampling, kept to measure what the splines change (``experiments/clip_spectra.py``).
    """
    if interpolation not in ("spline", "linear"):
        raise ValueError(f"interpolation must be 'spline' or 'linear'; got {interpolation!r}")
    path = Path(path)
    frames = np.asarray(json.loads(path.read_text())["Frames"], dtype=np.float64)
    if frames.ndim != 2 or frames.shape[1] != 44:
        raise ValueError(f"{path}: expected frames of 44 numbers, got {frames.shape}")
    t = np.concatenate([[0.0], np.cumsum(frames[:-1, 0])])
    t_new = np.clip(np.arange(0.0, t[-1] + 1e-9, 1.0 / fps), t[0], t[-1])
    if interpolation == "linear":
        resample_rot = partial(_linear_rotations, t, new_times=t_new)
        resample = partial(_linear_values, t, new_times=t_new)
    else:
        resample_rot = partial(interpolate_rotations, t, new_times=t_new)
        resample = partial(interpolate_positions, t, new_times=t_new)

    root = resample_rot(_quat(frames, _Q["root"]))
    local = {k: resample_rot(_quat(frames, i)) for k, i in _Q.items() if k != "root"}
    for k, i in _ANGLE.items():
        angle = resample(frames[:, i])
        local[k] = Rotation.from_rotvec(angle[:, None] * [0, 0, 1.0])
    pos = resample(frames[:, 1:4])

    g = {"root": root}
    g["chest"] = root * local["chest"]
    g["neck"] = g["chest"] * local["neck"]
    for side in ("left", "right"):
        g[f"{side}_hip"] = root * local[f"{side}_hip"]
        g[f"{side}_knee"] = g[f"{side}_hip"] * local[f"{side}_knee"]
        g[f"{side}_ankle"] = g[f"{side}_knee"] * local[f"{side}_ankle"]
        g[f"{side}_shoulder"] = g["chest"] * local[f"{side}_shoulder"]
        g[f"{side}_elbow"] = g[f"{side}_shoulder"] * local[f"{side}_elbow"]
    n = len(t_new)
    glob = np.tile(np.eye(3), (n, 24, 1, 1))
    arm_down = {
        "left": Rotation.from_euler("z", -90, degrees=True).as_matrix(),
        "right": Rotation.from_euler("z", 90, degrees=True).as_matrix(),
    }
    glob[:, 0] = _to_smpl(root)
    chest = _to_smpl(g["chest"])
    spine_local = Rotation.from_matrix(np.einsum("tji,tjk->tik", glob[:, 0], chest)).as_rotvec()
    third = Rotation.from_rotvec(spine_local / 3).as_matrix()
    glob[:, 3] = glob[:, 0] @ third
    glob[:, 6] = glob[:, 3] @ third
    glob[:, 9] = glob[:, 6] @ third
    glob[:, 12] = _to_smpl(g["neck"])
    for j in (13, 14):
        glob[:, j] = glob[:, 9]
    glob[:, 15] = glob[:, 12]
    for side, (hip, knee, ankle, foot, sh, el, wr, hand) in {
        "left": (1, 4, 7, 10, 16, 18, 20, 22),
        "right": (2, 5, 8, 11, 17, 19, 21, 23),
    }.items():
        glob[:, hip] = _to_smpl(g[f"{side}_hip"])
        glob[:, knee] = _to_smpl(g[f"{side}_knee"])
        glob[:, ankle] = _to_smpl(g[f"{side}_ankle"])
        glob[:, foot] = glob[:, ankle]
        glob[:, sh] = _to_smpl(g[f"{side}_shoulder"]) @ arm_down[side]
        glob[:, el] = _to_smpl(g[f"{side}_elbow"]) @ arm_down[side]
        glob[:, wr] = glob[:, el]
        glob[:, hand] = glob[:, el]
    from placement.core.sites import PARENTS

    local_smpl = np.empty_like(glob)
    local_smpl[:, 0] = glob[:, 0]
    for j in range(1, 24):
        local_smpl[:, j] = np.einsum("tji,tjk->tik", glob[:, PARENTS[j]], glob[:, j])
    name = path.stem.removeprefix("humanoid3d_")
    return Motion(
        local_smpl, pos @ C.T, fps, subject=clip_subject(name), activity=name, source="deepmimic"
    )


def deepmimic_motions(names: Iterable[str] | None = None, fps: float = TARGET_FPS) -> list[Motion]:
    """The clips (all 15 by default) as Motions."""
    available = clip_names()
    names = list(names) if names is not None else available
    for n in names:
        if n not in available:
            raise KeyError(f"unknown DeepMimic clip {n!r}; clips: {', '.join(available)}")
    return [read_clip(clip_dir() / f"humanoid3d_{n}.txt", fps) for n in names]


def augment_clips(
    motions: list[Motion],
    *,
    speeds: Iterable[float] = (),
    mirror: bool = False,
    blends: int = 0,
    perturb: int = 0,
    amplitude: float = 10.0,
    seed: int = 0,
) -> list[Motion]:
    """The clips plus retimed copies (one per factor in ``speeds``), then ``blends`` cross-fades
    of two clips (drawn with ``seed``; the first clip's subject), then ``perturb`` smooth
    random variations of each of those (:func:`placement.data.augment.perturb_motion`,
    ``amplitude`` degrees), then every one mirrored.

    Clips of :data:`HELD_OUT_CLIPS` are returned as they are: augmenting the evaluation set
    would only change what is measured.
    """
    if isinstance(perturb, bool) or not isinstance(perturb, (int, np.integer)) or perturb < 0:
        raise ValueError(
            f"perturb is how many variations of each clip to add: a whole number >= 0; "
            f"got {perturb!r}"
        )
    held = [m for m in motions if m.activity in HELD_OUT_CLIPS]
    out = [m for m in motions if m.activity not in HELD_OUT_CLIPS]
    originals = list(out)
    out += [m.retimed(s) for m in originals for s in speeds]
    rng = np.random.default_rng(seed)
    by_part: dict[str, list[Motion]] = {}
    for m in originals:
        by_part.setdefault(_part_of(m.activity), []).append(m)  # blend within a part
    groups = [g for g in by_part.values() if len(g) >= 2]
    for _ in range(blends if groups else 0):
        group = groups[int(rng.integers(len(groups)))]
        i, j = rng.choice(len(group), 2, replace=False)
        a, b = group[i], group[j]
        overlap = min(0.5, 0.5 * min(a.duration, b.duration))
        out.append(blend_motions(a, b, overlap))
    if perturb:
        seeds = rng.integers(0, 2**31, (len(out), perturb))
        out += [
            perturb_motion(m, amplitude, seed=int(v))
            for m, row in zip(out, seeds, strict=True)
            for v in row
        ]
    if mirror:
        out += [m.mirrored() for m in out]
    return out + held


def _part_of(clip: str) -> str:
    return next((part for part, names in _PARTS.items() if clip in names), "other")


def deepmimic_dataset(
    names: Iterable[str] | None = None,
    *,
    part: str = "all",
    skeleton: Skeleton | None = None,
    pool: SitePool = SMPL_SITES,
    smoothing: int = 1,
    speeds: Iterable[float] = (),
    mirror: bool = False,
    blends: int = 0,
    perturb: int = 0,
    amplitude: float = 10.0,
    seed: int = 0,
) -> PoseDataset:
    """The clips with IMUs synthesised on the built-in skeleton (``skeleton``, 1.70 m by
    default), each clip its own subject.

    Parameters
    ----------
    names : iterable of str, optional
        Clips to load; default those of ``part``.
    part : {"all", "train", "val", "test"}
        A part of the leave-clips-out protocol (module docstring).  The dataset's
        ``preferred_split`` is that protocol, so ``prepare("deepmimic")`` trains on the
        training clips, stops early on the validation clips and tests on the held-out ones.
    speeds, mirror, blends, perturb, amplitude, seed
        Augmentation of the non-held-out clips (:func:`augment_clips`).
    """
    names = list(names) if names is not None else list(clips_of(part))
    motions = augment_clips(
        deepmimic_motions(names),
        speeds=speeds,
        mirror=mirror,
        blends=blends,
        perturb=perturb,
        amplitude=amplitude,
        seed=seed,
    )
    ds = from_motions(motions, skeleton or Skeleton(), pool, smoothing=smoothing, name="deepmimic")
    present = set(ds.subjects)
    split = {
        k: [clip_subject(c) for c in v if clip_subject(c) in present] for k, v in _PARTS.items()
    }
    ds.preferred_split = split if split["train"] and split["val"] else None
    return ds


def clip_coordination_model(
    names: Iterable[str] = TRAINING_CLIPS, n_components: int = 16
) -> CoordinationModel:
    """The coordination model of the activities and the clips ``names`` (the training clips
    by default), mirrored, half the weight each: what the ``free_clips`` activity samples.

    The shipped model (:data:`~placement.data.extended_activities.CLIP_COORDINATION_FILE`)
    is this function's result; :func:`write_clip_coordination` rewrites it.  Held-out clips
    are refused: the generator is never fitted to the evaluation set.
    """
    names = list(names)
    held = sorted(set(names) & set(HELD_OUT_CLIPS))
    if held:
        raise ValueError(f"clips {held} are held out for evaluation; fit to training clips")
    motions = augment_clips(deepmimic_motions(names), mirror=True)
    clips = np.concatenate([joint_angles(m.rotations)[:, 1:] for m in motions])
    activities = activity_angles()
    weights = np.concatenate(
        [np.full(len(activities), 0.5 / len(activities)), np.full(len(clips), 0.5 / len(clips))]
    )
    return CoordinationModel.fit(
        np.concatenate([activities, clips]), n_components=n_components, weights=weights
    )


def write_clip_coordination(path: str | Path = CLIP_COORDINATION_FILE) -> Path:
    """Fit :func:`clip_coordination_model` to the training clips and save it (needs the
    ``mocap`` extra)."""
    clip_coordination_model().save(path)
    return Path(path)
