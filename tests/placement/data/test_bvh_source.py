"""BVH motion capture as a dataset: rigs written here as other tools write them (other joint
names, an A-pose, centimetres, facing -z, any channel order per joint) are read back with
bvhio and retargeted onto the built-in skeleton, giving the motion they were made from."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from placement.body.skeleton import Skeleton
from placement.cli import main
from placement.core.errors import InputError
from placement.core.sites import JOINT_NAMES, PARENTS
from placement.data.bvh import bvh_dataset, describe_matches
from placement.data.generator import generate_motion

pytest.importorskip("bvhio", reason="needs the mocap extra")

#: The SMPL joints the rigs below name, in the order of their names (the right side follows
#: from each ``left_`` joint)
RIG_JOINTS = (
    "pelvis spine1 spine2 spine3 neck head left_collar left_shoulder left_elbow left_wrist "
    "left_hand left_hip left_knee left_ankle left_foot"
).split()


def _rig(names: str) -> dict[str, str]:
    """SMPL joint -> a rig's name, from its names in :data:`RIG_JOINTS`' order ("-": none)."""
    return {j: n for j, n in zip(RIG_JOINTS, names.split(), strict=True) if n != "-"}


#: a Mixamo/CMU-style rig
HIPS_STYLE = _rig(
    "Hips Spine Spine1 Spine2 Neck Head LeftShoulder LeftArm LeftForeArm LeftHand "
    "LeftHandIndex1 LeftUpLeg LeftLeg LeftFoot LeftToeBase"
)
#: the Xsens MVN export (no hand segment)
XSENS = _rig(
    "Hips Chest Chest2 Chest4 Neck Head LeftCollar LeftShoulder LeftElbow LeftWrist - "
    "LeftHip LeftKnee LeftAnkle LeftToe"
)
#: Blender's human metarig (a generated rig's deform bones add "DEF-"); spine.005, the upper
#: neck, is left out so that the head's parent is the neck, as in SMPL
BLENDER = _rig(
    "spine spine.001 spine.002 spine.003 spine.004 spine.006 shoulder.L upper_arm.L forearm.L "
    "hand.L f_middle.01.L thigh.L shin.L foot.L toe.L"
)
ORDERS = ("ZXY", "XYZ", "YZX", "ZYX", "XZY", "YXZ")
ARM = {16: -45.0, 18: -45.0, 20: -45.0, 22: -45.0, 17: 45.0, 19: 45.0, 21: 45.0, 23: 45.0}


def _names(table: dict[str, str], prefix: str = "") -> dict[int, str]:
    """SMPL joint index -> a rig's name, both sides of each ``left_`` entry."""
    out = {}
    for smpl, theirs in table.items():
        sides = ("left", "right") if "left" in smpl else ("",)
        for side in sides:
            name = smpl.replace("left", side) if side else smpl
            rig = theirs.replace("Left", side.title()).replace(".L", f".{side[:1].upper()}")
            rig = rig if side else theirs
            out[JOINT_NAMES.index(name)] = prefix + rig
    return out


def write_rig(path, motion, names: dict[int, str], *, apose=True, units="cm", facing=180.0,
              skip=(), body=None):  # fmt: skip
    """``motion`` as a BVH file of a rig: ``names`` (SMPL joint -> name; joints not named,
    or in ``skip``, are left out and their rotation folded into their child), arms in an
    A-pose, lengths in ``units`` (m, cm, inch), the world turned ``facing`` degrees about
    y, a channel order per joint (all six in turn), the bones of ``body`` (default: the
    built-in skeleton)."""
    body = body or Skeleton()
    rest = body.rest_joints()
    align = {j: Rotation.from_euler("z", a, degrees=True).as_matrix() for j, a in ARM.items()}
    rest_a = rest.copy()
    if apose:  # each arm turned down about its shoulder
        for side in ((16, 18, 20, 22), (17, 19, 21, 23)):
            pivot = rest[side[0]]
            rest_a[list(side)] = (rest[list(side)] - pivot) @ align[side[0]].T + pivot
    world = Rotation.from_euler("y", facing, degrees=True).as_matrix()
    scale = {"m": 1.0, "cm": 100.0, "inch": 1 / 0.0254}[units]
    kept = [j for j in range(24) if j in names and j not in skip]
    parent = {}
    for j in kept:
        p = PARENTS[j]
        while p >= 0 and p not in kept:
            p = PARENTS[p]
        parent[j] = p
    glob = np.empty_like(motion.rotations, dtype=np.float64)
    for j in range(24):
        glob[:, j] = (
            motion.rotations[:, j] if j == 0 else glob[:, PARENTS[j]] @ motion.rotations[:, j]
        )
    c = {j: (align[j] if (apose and j in align) else np.eye(3)) for j in range(24)}
    src_glob = {j: world @ glob[:, j] @ c[j].T @ world.T for j in kept}
    children = {j: [k for k in kept if parent[k] == j] for j in kept}
    order_of = {j: ORDERS[i % len(ORDERS)] for i, j in enumerate(kept)}
    lines, layout = ["HIERARCHY"], []

    def emit(j: int, depth: int) -> None:
        pad = "  " * depth
        off = (rest_a[j] - (rest_a[parent[j]] if parent[j] >= 0 else rest_a[j])) @ world.T * scale
        rot = " ".join(f"{a}rotation" for a in order_of[j])
        chans = f"CHANNELS 6 Xposition Yposition Zposition {rot}" if j == 0 else f"CHANNELS 3 {rot}"
        lines.extend(
            [
                f"{pad}{'ROOT' if j == 0 else 'JOINT'} {names[j]}",
                f"{pad}{{",
                f"{pad}  OFFSET {off[0]:.6f} {off[1]:.6f} {off[2]:.6f}",
                f"{pad}  {chans}",
            ]
        )
        layout.append(j)
        for k in children[j]:
            emit(k, depth + 1)
        if not children[j]:
            lines.extend([f"{pad}  End Site", f"{pad}  {{", f"{pad}    OFFSET 0 5 0", f"{pad}  }}"])
        lines.append(f"{pad}}}")

    emit(0, 0)
    t = len(motion.rotations)
    rows = [world @ motion.translation[i] * scale for i in range(t)]
    cols = []
    for j in layout:
        local = src_glob[j] if j == 0 else np.swapaxes(src_glob[parent[j]], -1, -2) @ src_glob[j]
        cols.append(Rotation.from_matrix(local).as_euler(order_of[j], degrees=True))
    motion_rows = [" ".join(f"{v:.8f}" for v in (*rows[i], *np.concatenate([c_[i] for c_ in cols])))
                   for i in range(t)]  # fmt: skip
    lines += ["MOTION", f"Frames: {t}", f"Frame Time: {1.0 / motion.fps:.8f}", *motion_rows]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture(scope="module")
def walk():
    return generate_motion("walk", Skeleton(), np.random.default_rng(0), duration=2.0)


def _angles(a, b) -> np.ndarray:
    rel = np.swapaxes(np.asarray(a, np.float64), -1, -2) @ np.asarray(b, np.float64)
    return np.degrees(Rotation.from_matrix(rel.reshape(-1, 3, 3)).magnitude())


RIGS = [(HIPS_STYLE, "mixamorig:", "inch"), (XSENS, "", "cm"), (BLENDER, "", "m"),
        (BLENDER, "DEF-", "m")]  # fmt: skip


@pytest.mark.parametrize("rig, prefix, units", RIGS, ids=["mixamo", "xsens", "blender", "rigify"])
def test_an_a_pose_rig_facing_away_gives_the_motion_and_its_imus_back(walk, tmp_path, rig,
                                                                      prefix, units):  # fmt: skip
    """The issue's round trip: the built-in motion written as a re-rigged BVH (renamed joints,
    an A-pose rest, inches or centimetres, a channel order per joint, all six among them)
    reads back to the same local rotations within 1e-4 rad and the same synthesised IMU:
    orientations within 1e-4 rad, accelerations within 1e-4 of their largest magnitude (the
    eight decimals and float32 synthesis leave about 4e-5 of it)."""
    from placement.body.imu import synthesize

    path = write_rig(tmp_path / "walk.bvh", walk, _names(rig, prefix), units=units)
    ds = bvh_dataset(path)
    (rec,) = ds.recordings
    assert rec.activity == "walk" and rec.source == "bvh" and rec.imu.fps == 60.0
    held = [JOINT_NAMES[j] for j in range(24) if j not in _names(rig)]
    err = _angles(
        rec.pose[:, [j for j in range(24) if JOINT_NAMES[j] not in held]],
        walk.rotations[:, [j for j in range(24) if JOINT_NAMES[j] not in held]],
    )
    assert np.deg2rad(err.max()) < 1e-4, err.max()
    assert bool(held) == bool(ds.notes)
    assert describe_matches(path)["held"] == held
    if not held:  # every joint carried: the readings are the original motion's
        truth = synthesize(walk, Skeleton(), ds.pool)
        assert np.deg2rad(_angles(rec.imu.orientation, truth.orientation).max()) < 1e-4
        scale = np.abs(truth.acceleration).max()
        assert np.abs(rec.imu.acceleration - truth.acceleration).max() < 1e-4 * scale


def test_t_pose_and_a_pose_rigs_of_one_motion_give_the_same_imus(walk, tmp_path):
    a = bvh_dataset(write_rig(tmp_path / "a.bvh", walk, _names(HIPS_STYLE), apose=True))
    t = bvh_dataset(write_rig(tmp_path / "t.bvh", walk, _names(HIPS_STYLE), apose=False,
                              units="m", facing=0.0))  # fmt: skip
    ra, rt = a.recordings[0], t.recordings[0]
    assert _angles(ra.imu.orientation, rt.imu.orientation).max() < 0.05
    assert np.abs(ra.imu.acceleration - rt.imu.acceleration).max() < 0.05


def test_the_rigs_proportions_become_the_subjects_skeleton(walk, tmp_path):
    """A subject with long thighs and short upper arms: the retargeted skeleton takes the
    rig's bone lengths, so the synthesised acceleration is the subject's, not an average
    body's."""
    from placement.body.imu import synthesize
    from placement.core.sites import SMPL_SITES

    scale = {"left_knee": 1.12, "right_knee": 1.12, "left_elbow": 0.88, "right_elbow": 0.9,
             "left_wrist": 1.05, "right_wrist": 1.05}  # fmt: skip
    body = Skeleton(1.80, scale)
    path = write_rig(tmp_path / "long.bvh", walk, _names(HIPS_STYLE), units="inch", body=body)
    ds = bvh_dataset(path)
    found = ds.recordings[0]
    sites = ["left_hip", "right_hip", "left_shoulder", "right_shoulder", "left_elbow"]
    idx = [ds.pool.names.index(s) for s in sites]
    truth = synthesize(walk, body, SMPL_SITES.subset(sites)).acceleration
    plain = synthesize(walk, Skeleton(1.80), SMPL_SITES.subset(sites)).acceleration
    err = np.abs(found.imu.acceleration[:, idx] - truth).max()
    assert err < 0.05 and np.abs(plain - truth).max() > 10 * err, (err, np.abs(plain - truth).max())


def test_missing_spine_and_hand_joints_are_held_and_said(walk, tmp_path):
    names = _names(HIPS_STYLE)
    path = write_rig(tmp_path / "lean.bvh", walk, names,
                     skip=(6, 22, 23, 10, 11))  # spine2, the hands, the feet  # fmt: skip
    ds = bvh_dataset(path)
    assert ds.notes and "left_hand" in ds.notes[0] and "lean.bvh" in ds.notes[0]
    pose = ds.recordings[0].pose
    assert np.isfinite(pose).all()
    hand = JOINT_NAMES.index("left_hand")
    assert _angles(pose[:, hand], np.tile(np.eye(3), (len(pose), 1, 1))).max() < 1e-3


def test_a_user_joint_map_names_a_rig_of_its_own(walk, tmp_path):
    names = {j: f"bone_{j:02d}" for j in range(24)}
    path = write_rig(tmp_path / "own.bvh", walk, names)
    with pytest.raises(InputError, match="joint_map"):
        bvh_dataset(path)
    ds = bvh_dataset(path, joint_map={f"bone_{j:02d}": JOINT_NAMES[j] for j in range(24)})
    assert _angles(ds.recordings[0].pose, walk.rotations).max() < 0.05
    with pytest.raises(InputError, match="not a joint of the file"):
        bvh_dataset(path, joint_map={"nosuch": "pelvis"})
    headless = write_rig(tmp_path / "headless.bvh", walk, _names(HIPS_STYLE),
                         skip=(3, 6, 9, 12, 15))  # no spine, neck or head  # fmt: skip
    with pytest.raises(InputError, match="no head, neck or spine joint matches"):
        bvh_dataset(headless)


def test_a_folder_of_bvh_files_is_a_source_of_the_command_line(walk, tmp_path, capsys):
    rng = np.random.default_rng(1)
    for subject in ("ann", "bob", "cat", "dan"):
        (tmp_path / "caps" / subject).mkdir(parents=True)
        for activity in ("walk", "squat"):
            m = generate_motion(activity, Skeleton(), rng, duration=2.0)
            if (subject, activity) == ("bob", "squat"):  # a capture whose jitter is noise
                from placement.data.augment import jittered

                m = jittered(m, 0.15, 0.5, seed=4)
            write_rig(tmp_path / "caps" / subject / f"{activity}.bvh", m, _names(HIPS_STYLE))
    argv = ["select", "--dataset", f"bvh:{tmp_path / 'caps'}", "--k", "2", "--quiet",
            "--set", "surrogate.train.epochs=1", "--set", "data.window=32",
            "--set", "data.stride=32", "--cache-dir", "", "--out", str(tmp_path / "out"),
            "--pool", "pelvis", "left_wrist", "right_wrist", "head", "left_knee"]  # fmt: skip
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "chosen sites" in out and "data: low-passed at 10 Hz: squat\n" in out
    assert main(["select", "--dataset", f"bvh:{tmp_path / 'none'}", "--k", "2"]) == 2
    assert "does not exist" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="no BVH files at"):
        bvh_dataset(tmp_path / "empty")


def test_arrays_in_a_file_run_from_the_command_line_with_or_without_imus(walk, tmp_path,
                                                                         capsys):  # fmt: skip
    """``arrays:FILE.npz``: poses with IMU readings are read as given; poses alone have their
    readings synthesised; a bad file is named."""
    from placement.body.imu import synthesize

    rng = np.random.default_rng(2)
    motions = [generate_motion(a, Skeleton(), rng, duration=2.0) for a in ("walk", "squat")] * 3
    poses = np.stack([m.rotations for m in motions])
    subjects = np.array([f"s{i}" for i in range(len(motions))])
    np.savez(tmp_path / "motion.npz", poses=poses, subjects=subjects,
             activities=np.array([m.activity for m in motions]))  # fmt: skip
    sites = ["pelvis", "left_wrist", "right_wrist", "head"]
    from placement.core.sites import SMPL_SITES

    imus = [synthesize(m, Skeleton(), SMPL_SITES.subset(sites)) for m in motions]
    np.savez(tmp_path / "imu.npz", poses=poses, subjects=subjects, sites=np.array(sites),
             orientation=np.stack([i.orientation for i in imus]),
             acceleration=np.stack([i.acceleration for i in imus]))  # fmt: skip
    from placement.data.arrays_file import arrays_dataset

    given = arrays_dataset(tmp_path / "imu.npz")
    made = arrays_dataset(tmp_path / "motion.npz", pool="joints")
    assert given.pool.names == tuple(sites) and len(made.pool) == 24
    assert np.allclose(
        made.subset(["s0"]).recordings[0].imu.orientation[:, 0],
        given.subset(["s0"]).recordings[0].imu.orientation[:, 0],
        atol=1e-5,
    )
    for name in ("imu", "motion"):
        argv = ["select", "--dataset", f"arrays:{tmp_path / name}.npz", "--k", "2", "--quiet",
                "--set", "surrogate.train.epochs=1", "--set", "data.window=32", "--set",
                "data.stride=32", "--cache-dir", "", "--out", str(tmp_path / name)]  # fmt: skip
        if name == "motion":
            argv += ["--pool", *sites]
        assert main(argv) == 0, capsys.readouterr().err
        assert "chosen sites" in capsys.readouterr().out
    np.savez(tmp_path / "bad.npz", poses=poses[:, :, :23])
    assert main(["select", "--dataset", f"arrays:{tmp_path / 'bad.npz'}", "--k", "2"]) == 2
    err = capsys.readouterr().err
    assert "bad.npz: poses must be (N, T, 24, 3, 3)" in err, err


def test_a_damaged_bvh_file_is_refused_naming_the_file_and_the_fault(walk, tmp_path):
    good = write_rig(tmp_path / "good.bvh", walk, _names(HIPS_STYLE)).read_text()
    head, motion = good.split("MOTION\n")
    rows = motion.splitlines()[2:]
    cases = {
        "zero frame time": (head + f"MOTION\nFrames: {len(rows)}\nFrame Time: 0\n"
                            + "\n".join(rows) + "\n", "Frame Time"),
        "a NaN channel": (head + "MOTION\n" + "\n".join(motion.splitlines()[:2])
                          + "\n" + rows[0].replace(rows[0].split()[4], "nan", 1) + "\n"
                          + "\n".join(rows[1:]) + "\n", "NaN"),
        "one frame": (head + "MOTION\nFrames: 1\n" + motion.splitlines()[1] + "\n" + rows[0]
                      + "\n", "frame"),
        "not BVH": ("HIERARCHY\nROOT Hips\n{ this is not a skeleton\n", "not a BVH file"),
    }  # fmt: skip
    for name, (text, fault) in cases.items():
        path = tmp_path / f"{name.replace(' ', '_')}.bvh"
        path.write_text(text)
        with pytest.raises(InputError, match=fault) as err:
            bvh_dataset(path)
        assert str(path) in str(err.value), name


def test_blenders_older_basic_metarig_takes_its_hips_for_the_pelvis():
    """The basic metarig calls its pelvis ``hips`` and has a ``spine`` above it (Rigify's
    ``spine`` is the pelvis itself): each is matched as its own rig."""
    from placement.data.bvh import joint_matches

    names = ["hips", "spine", "chest", "neck", "head", "thigh.L", "shin.L", "upper_arm.L"]
    parents = [-1, 0, 1, 2, 3, 0, 5, 2]
    found = {JOINT_NAMES[k]: names[v] for k, v in joint_matches(names, parents).items()}
    assert found["pelvis"] == "hips" and found["spine1"] == "spine" and found["spine3"] == "chest"
    assert found["left_hip"] == "thigh.L" and found["left_shoulder"] == "upper_arm.L"
