"""Xsens MVNX files as a dataset: a file written here in the format's layout (namespace,
calibration frames, 23 segments, 17 sensors, z up) from a motion and its synthesised readings
reads back to the same poses, and, with ``readings = "sensors"``, to the same readings."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from placement.body.imu import synthesize
from placement.body.skeleton import Skeleton
from placement.cli import main
from placement.core.errors import InputError
from placement.core.sites import JOINT_NAMES, PRESETS, SMPL_SITES
from placement.data.generator import generate_motion
from placement.data.mvnx import SEGMENTS, SMPL_OF, mvnx_dataset

#: the body's frame (x left, y up, z forward) to MVN's global one (x forward, y left, z up)
TO_MVN = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
SENSORS = ("Pelvis", "T8", "Head", "RightShoulder", "RightUpperArm", "RightForeArm",
           "RightHand", "LeftShoulder", "LeftUpperArm", "LeftForeArm", "LeftHand",
           "RightUpperLeg", "RightLowerLeg", "RightFoot", "LeftUpperLeg", "LeftLowerLeg",
           "LeftFoot")  # fmt: skip


def _joint(segment: str) -> int:
    return JOINT_NAMES.index(SMPL_OF.get(segment, "spine2"))  # T12 moves with L3


def _wxyz(matrices: np.ndarray) -> np.ndarray:
    return Rotation.from_matrix(matrices.reshape(-1, 3, 3)).as_quat()[:, [3, 0, 1, 2]]


def write_mvnx(path, motion, *, sensors=True, tpose=True) -> None:
    """``motion`` as MVN would export it: every segment's orientation and position per
    frame (the T-pose frame's orientations arbitrary, as the suit's segment frames are), and
    the 17 sensors' orientation and free acceleration (global frame, gravity removed)."""
    body = Skeleton()
    glob, joints, _ = body.kinematics(torch.as_tensor(motion.rotations, dtype=torch.float64),
                                      torch.as_tensor(motion.translation, dtype=torch.float64),
                                      None)  # fmt: skip
    glob, joints = glob.numpy(), joints.numpy()
    rest = body.rest_joints()
    idx = [_joint(s) for s in SEGMENTS]
    rest_p = rest[idx] @ TO_MVN.T
    rest_p[SEGMENTS.index("T12")] = (rest[6] + rest[9]) @ TO_MVN.T / 2
    rest_q = Rotation.random(len(SEGMENTS), random_state=4).as_matrix()
    q = TO_MVN @ glob[:, idx] @ TO_MVN.T @ rest_q
    p = joints[:, idx] @ TO_MVN.T
    imu = synthesize(motion, body, SMPL_SITES.subset([SMPL_OF[s] for s in SENSORS]))
    order = [list(imu.sites).index(SMPL_OF[s]) for s in SENSORS]
    sq = TO_MVN @ imu.orientation[:, order].astype(np.float64)
    sa = imu.acceleration[:, order] @ TO_MVN.T

    def numbers(a) -> str:
        return " ".join(f"{v:.9g}" for v in np.ravel(a))

    frames = [f'<frame time="0" type="identity"><orientation>{numbers(np.tile([1, 0, 0, 0], 23))}'
              f"</orientation><position>{numbers(rest_p)}</position></frame>"]  # fmt: skip
    if tpose:
        frames.append(f'<frame time="0" type="tpose"><orientation>{numbers(_wxyz(rest_q))}'
                      f"</orientation><position>{numbers(rest_p)}</position></frame>")  # fmt: skip
    for t in range(len(q)):
        body_xml = (f"<orientation>{numbers(_wxyz(q[t]))}</orientation>"
                    f"<position>{numbers(p[t])}</position>")  # fmt: skip
        if sensors:
            acc, ori = numbers(sa[t]), numbers(_wxyz(sq[t]))
            body_xml += (f"<sensorFreeAcceleration>{acc}</sensorFreeAcceleration>"
                         f"<sensorOrientation>{ori}</sensorOrientation>")  # fmt: skip
        frames.append(f'<frame time="{int(t * 1000 / motion.fps)}" index="{t}" '
                      f'type="normal">{body_xml}</frame>')  # fmt: skip
    segments = "".join(f'<segment label="{s}" id="{i + 1}"/>' for i, s in enumerate(SEGMENTS))
    sensor_xml = "".join(f'<sensor label="{s}"/>' for s in SENSORS) if sensors else ""
    path.write_text(
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<mvnx version="4" xmlns="http://www.xsens.com/mvn/mvnx"><mvn version="2022.0.0"/>'
        f'<subject label="test" frameRate="{motion.fps:g}" segmentCount="23">'
        f"<segments>{segments}</segments><sensors>{sensor_xml}</sensors>"
        f'<frames segmentCount="23" sensorCount="{len(SENSORS) if sensors else 0}">'
        + "".join(frames)
        + "</frames></subject></mvnx>\n"
    )


@pytest.fixture(scope="module")
def walk():
    return generate_motion("walk", Skeleton(), np.random.default_rng(0), duration=2.0)


def _angles(a, b) -> np.ndarray:
    rel = np.swapaxes(np.asarray(a, np.float64), -1, -2) @ np.asarray(b, np.float64)
    return Rotation.from_matrix(rel.reshape(-1, 3, 3)).magnitude()


def test_an_mvnx_file_reads_back_to_its_poses_and_its_sensors_readings(walk, tmp_path):
    path = tmp_path / "walk.mvnx"
    write_mvnx(path, walk)
    matched = sorted({JOINT_NAMES.index(j) for j in SMPL_OF.values()})
    ds = mvnx_dataset(path, pool="joints")
    (rec,) = ds.recordings
    assert rec.activity == "walk" and rec.source == "mvnx"
    assert _angles(rec.pose[:, matched], walk.rotations[:, matched]).max() < 1e-4
    assert "left_hand" in ds.notes[0] and "walk.mvnx" in ds.notes[0]
    real = mvnx_dataset(path, readings="sensors")
    assert sorted(real.pool.names) == sorted(SMPL_OF[s] for s in SENSORS)
    truth = synthesize(walk, Skeleton(), real.pool)
    (got,) = real.recordings
    assert np.abs(got.imu.orientation - truth.orientation).max() < 1e-5
    assert np.abs(got.imu.acceleration - truth.acceleration).max() < 1e-4
    assert _angles(got.pose[:, matched], walk.rotations[:, matched]).max() < 1e-4


def test_a_folder_of_mvnx_files_runs_on_the_suits_own_readings(tmp_path, capsys):
    rng = np.random.default_rng(3)
    for subject in ("ann", "bob", "cat", "dan"):
        (tmp_path / "suit" / subject).mkdir(parents=True)
        for activity in ("walk", "squat"):
            m = generate_motion(activity, Skeleton(), rng, duration=2.0)
            write_mvnx(tmp_path / "suit" / subject / f"{activity}.mvnx", m)
    argv = ["select", "--dataset", f"mvnx:{tmp_path / 'suit'}", "--k", "6", "--quiet",
            "--set", 'data.params.readings="sensors"', "--set", "surrogate.train.epochs=1",
            "--set", "data.window=32", "--set", "data.stride=32", "--cache-dir", "",
            "--out", str(tmp_path / "out")]  # fmt: skip
    assert main(argv) == 0, capsys.readouterr().err
    out = capsys.readouterr().out
    chosen = out.split("chosen sites: ")[1].splitlines()[0].split(", ")
    assert len(chosen) == 6 and set(chosen) <= {SMPL_OF[s] for s in SENSORS}


def test_bad_mvnx_files_are_refused_naming_the_file_and_the_fix(walk, tmp_path):
    write_mvnx(tmp_path / "no-tpose.mvnx", walk, tpose=False)
    with pytest.raises(InputError, match="no-tpose.mvnx: no frame of type 'tpose'"):
        mvnx_dataset(tmp_path / "no-tpose.mvnx")
    write_mvnx(tmp_path / "no-sensors.mvnx", walk, sensors=False)
    assert len(mvnx_dataset(tmp_path / "no-sensors.mvnx").recordings) == 1
    with pytest.raises(InputError, match="has no sensors"):
        mvnx_dataset(tmp_path / "no-sensors.mvnx", readings="sensors")
    (tmp_path / "broken.mvnx").write_text("<mvnx><subject")
    with pytest.raises(InputError, match="is not an MVNX file"):
        mvnx_dataset(tmp_path / "broken.mvnx")
    with pytest.raises(InputError, match="readings must be one of"):
        mvnx_dataset(tmp_path / "no-tpose.mvnx", readings="real")


def test_the_sim_to_real_benchmark_tests_on_a_suits_own_readings(tmp_path):
    """An MVNX folder as a benchmark entry's real test set: the entry's 24 joints narrow to
    the suit's 17 sensor sites, every validated placement is tested on the suit's readings,
    and the report's sim-to-real section compares them with the synthetic test errors."""
    from benchmarks.config import load_config
    from benchmarks.harness import run_benchmark
    from benchmarks.report import write_results
    from benchmarks.store import ResultStore

    rng = np.random.default_rng(5)
    for subject in ("suit-a", "suit-b", "suit-c"):
        (tmp_path / "suit" / subject).mkdir(parents=True)
        for activity in ("walk", "jump"):
            m = generate_motion(activity, Skeleton(), rng, duration=2.0)
            write_mvnx(tmp_path / "suit" / subject / f"{activity}.mvnx", m)
    grid, folder = tmp_path / "grid.toml", tmp_path / "suit"
    grid.write_text(f"""
name = "suit"
architectures = ["transformer"]
strategies = [{{ name = "random", params = {{ n_candidates = 2 }} }}]
k = [3]
references = ["dip6"]
validation_seeds = [0]
retrain = {{ epochs = 1, batch_size = 16 }}
surrogate_params = {{ transformer = {{ d_model = 16, layers = 1, heads = 2, ff = 32 }} }}

[base]
data = {{ window = 32, stride = 32 }}
surrogate = {{ train = {{ epochs = 1, batch_size = 16 }} }}

[[datasets]]
name = "synthetic"
source = "synthetic"
params = {{ n_subjects = 4, trials = 1, duration = 2.0, activities = ["walk", "jump"] }}
real_test = {{ source = "mvnx:{folder}", params = {{ readings = "sensors" }} }}
""")
    logs: list[str] = []
    run_benchmark(load_config(grid), tmp_path / "out", progress=False, log=logs.append)
    assert any("readings at 17 of the 24 sites" in line for line in logs), logs
    suit = {SMPL_OF[s] for s in SENSORS}
    records = list(ResultStore(tmp_path / "out").records("validate"))
    assert records and {"real", "all"} <= set(records[0]["metrics"])
    for r in records:
        assert set(r["sites"]) <= suit
        assert {q.split("/")[0] for q in r["errors"]["real"]["sequence"]} == {
            "suit-a", "suit-b", "suit-c"}  # fmt: skip
    assert any(set(r["sites"]) == set(PRESETS["dip6"]) for r in records)
    write_results(tmp_path / "out")
    section = (tmp_path / "out" / "results.md").read_text().split("## Sim-to-real")[1]
    assert "gap ratio" in section and "dip6" in section


def test_one_subjects_suit_file_is_split_in_time(tmp_path, capsys):
    """One file of one subject cannot be split by subject: the error says how to split it in
    time, and ``data.split_by = "time"`` runs, each recording's frames cut into train,
    validation and test spans that cover it once, and the run says what the errors mean."""
    m = generate_motion("walk", Skeleton(), np.random.default_rng(6), duration=12.0)
    write_mvnx(tmp_path / "session.mvnx", m)
    ds = mvnx_dataset(tmp_path / "session.mvnx", readings="sensors")
    train, val, test = ds.split_in_time(0.25, 0.25)
    (rec,) = ds.recordings
    spans = [p.recordings[0].imu.acceleration for p in (train, val, test)]
    assert [len(a) for a in spans] == [360, 180, 180]  # 12 s at 60 Hz
    assert np.array_equal(np.concatenate(spans), rec.imu.acceleration)
    argv = ["select", "--dataset", f"mvnx:{tmp_path / 'session.mvnx'}", "--k", "6", "--quiet",
            "--set", 'data.params.readings="sensors"', "--set", "surrogate.train.epochs=1",
            "--set", "data.window=32", "--set", "data.stride=32", "--cache-dir", "",
            "--out", str(tmp_path / "out")]  # fmt: skip
    assert main(argv) == 2
    assert "data.split_by" in capsys.readouterr().err
    assert main([*argv, "--set", "data.split=[0,0.2]", "--set", "data.split_by=time"]) == 2
    assert "no validation windows" in capsys.readouterr().err
    assert main([*argv, "--set", "data.split_by=time"]) == 0, capsys.readouterr().err
    out = capsys.readouterr().out
    assert "data: split in time: each recording's first 60% trains" in out
    assert len(out.split("chosen sites: ")[1].splitlines()[0].split(", ")) == 6
