"""Real sensors end to end: a held-out DeepMimic clip recorded as a vendor would (xsens-grade
errors, an arbitrary yaw per sensor, g units, xyzw quaternions, sensor-frame acceleration with
gravity, z up, any heading), calibrated from a held T-pose, predicted through ONNX; and every
common recording mistake refused with the flag that fixes it."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from placement.body.imu import synthesize
from placement.body.motion import Motion
from placement.body.sensor_errors import GRAVITY, apply_errors
from placement.body.sensor_profiles import profile
from placement.body.skeleton import Skeleton
from placement.cli import main
from placement.core.errors import InputError
from placement.deploy import load_bundle, train_bundle
from placement.deploy.calibration import Calibration, mounting_error_deg
from placement.deploy.export import export
from placement.deploy.predict import features, predict_frames, site_pool
from placement.deploy.recording import write_csv
from placement.metrics import per_window_errors
from placement.stats import paired_difference
from tests.conftest import NO_CACHE

pytestmark = pytest.mark.slow

#: in pool order (the bundle keeps its sites in the order of the dataset's pool)
SITES = ["pelvis", "left_knee", "right_knee", "head", "left_wrist", "right_wrist"]
#: the recording's global frame: z up, turned 40 degrees about it (model: y up)
EARTH = Rotation.from_euler("z", 40, degrees=True) * Rotation.from_euler("x", 90, degrees=True)
CONV = ["--quat-order", "xyzw", "--acc-units", "g", "--acc-frame", "sensor",
        "--gravity", "included", "--up", "z"]  # fmt: skip


@pytest.fixture(scope="module")
def bundle_dir(tmp_path_factory):
    run = {
        "data": {"params": {"n_subjects": 5, "trials": 1, "duration": 4.0,
                            "activities": ["walk", "jog", "waving"]}, "window": 32, "stride": 16},
        "surrogate": {"network": {"d_model": 32, "layers": 1, "heads": 2, "ff": 64}},
        "compute": NO_CACHE,
    }  # fmt: skip
    bundle = train_bundle(SITES, run, train={"epochs": 6}, progress=False)
    assert list(bundle.sites) == SITES
    return bundle.save(tmp_path_factory.mktemp("bundle"))


def yaws(n: int, seed: int = 3) -> np.ndarray:
    """Each sensor's true sensor-to-segment rotation (its strap turned any way)."""
    rng = np.random.default_rng(seed)
    return Rotation.from_euler("xyz", rng.uniform(-180, 180, (n, 3)), degrees=True).as_matrix()


def record(model_ori, model_acc, mount, fps, path, sites=SITES, start=0.0, earth=EARTH):
    """Write what real sensors mounted by ``mount`` would read, in the vendor's conventions
    (``earth``: the recording's global frame, model to global)."""
    earth = earth.as_matrix()
    r_es = np.einsum("ij,tsjk,skl->tsil", earth, model_ori, mount)
    up = earth @ np.array([0.0, 1.0, 0.0])
    force_e = np.einsum("ij,tsj->tsi", earth, model_acc) + GRAVITY * up
    f_sensor = np.einsum("tsji,tsj->tsi", r_es, force_e) / GRAVITY  # in g
    quat = Rotation.from_matrix(r_es.reshape(-1, 3, 3)).as_quat().reshape(*r_es.shape[:2], 4)
    time = start + np.arange(len(model_ori)) / fps
    return write_csv(path, sites, time, quat, f_sensor)


def imu_of(motion, bundle, errors=None, seed=0):
    imu = synthesize(motion, Skeleton(), site_pool(bundle))
    if errors is not None:
        imu = apply_errors(imu, profile(errors).model, seed)
    return imu


@pytest.fixture(scope="module")
def session(bundle_dir, tmp_path_factory):
    """A T-pose, a reference held along the body, and the five held-out clips, recorded;
    calibrated from the T-pose and predicted through ONNX by the commands."""
    pytest.importorskip("pybullet_data", reason="needs the mocap extra")
    from placement.data.deepmimic import HELD_OUT_CLIPS, deepmimic_motions

    tmp = tmp_path_factory.mktemp("session")
    bundle = load_bundle(bundle_dir)
    mount = yaws(len(SITES))
    tpose = Motion(np.tile(np.eye(3), (120, 24, 1, 1)), np.zeros((120, 3)) + [0, 0.9, 0], 60.0)
    ideal_t = imu_of(tpose, bundle)
    record(ideal_t.orientation, ideal_t.acceleration, mount, 60.0, tmp / "tpose.csv")
    ref = np.tile(np.eye(3), (120, 1, 1, 1))
    record(ref, np.zeros((120, 1, 3)), np.eye(3)[None], 60.0, tmp / "ref.csv", ["reference"])
    clips = deepmimic_motions(HELD_OUT_CLIPS)  # never trained on, never tuned on
    real = {m.activity: imu_of(m, bundle, errors="xsens", seed=1) for m in clips}
    export(bundle, "onnx", tmp / "model.onnx")
    argv = ["calibrate", str(bundle_dir), str(tmp / "tpose.csv"), "--reference",
            str(tmp / "ref.csv"), "--out", str(tmp / "calibration.json"), *CONV]  # fmt: skip
    assert main(argv) == 0
    for name, imu in real.items():
        record(imu.orientation, imu.acceleration, mount, 60.0, tmp / f"{name}.csv")
        argv = ["predict", str(bundle_dir), str(tmp / f"{name}.csv"), "--calibration",
                str(tmp / "calibration.json"), "--onnx", str(tmp / "model.onnx"),
                "--out", str(tmp / name), *CONV]  # fmt: skip
        assert main(argv + (["--animation", "--bvh"] if name == "walk" else [])) == 0
    return {"tmp": tmp, "bundle": bundle, "dir": bundle_dir, "mount": mount, "clips": clips,
            "real": real}  # fmt: skip


def test_calibration_recovers_each_sensors_mounting_within_a_degree(session):
    cal = Calibration.load(session["tmp"] / "calibration.json")
    # R_S maps a sensor's frame to its site's model frame: the inverse of the strap's turn
    truth = np.transpose(session["mount"], (0, 2, 1))
    err = mounting_error_deg(np.asarray(cal.sensor_to_segment), truth)
    assert err.max() < 1.0, err


def _window_errors(bundle, pred: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """loc_rot_err of each whole window of the bundle's length, degrees."""
    import torch

    w = bundle.window
    cut = (min(len(pred), len(truth)) // w) * w
    p = torch.as_tensor(np.asarray(pred[:cut], dtype=np.float32).reshape(-1, w, 24, 3, 3))
    y = torch.as_tensor(np.asarray(truth[:cut], dtype=np.float32).reshape(-1, w, 24, 3, 3))
    return per_window_errors(p, y)["loc_rot_err"].numpy()


def test_poses_through_calibration_and_onnx_are_as_good_as_the_model_on_ideal_inputs(session):
    """On the five held-out clips: the poses predicted from the vendor-style recordings
    through calibration and ONNX, against the PyTorch model given the same sensors' errors
    directly (calibration and export add nothing) and given ideal inputs (the difference is
    the error model's own effect)."""
    bundle = session["bundle"]
    errors = {"pipeline": [], "same_errors": [], "ideal": []}
    sequences = []
    for m in session["clips"]:
        with np.load(session["tmp"] / m.activity / "poses.npz", allow_pickle=False) as f:
            poses = f["poses"]
            assert float(f["mocap_framerate"]) == 60.0 and poses.shape[1] == 72
        got = Rotation.from_rotvec(poses.reshape(-1, 3)).as_matrix().reshape(-1, 24, 3, 3)
        truth = m.resample(60.0).rotations
        real, ideal = session["real"][m.activity], imu_of(m, bundle)
        runs = {
            "pipeline": got,
            "same_errors": predict_frames(bundle, features(bundle, real.orientation,
                                                           real.acceleration)),
            "ideal": predict_frames(bundle, features(bundle, ideal.orientation,
                                                     ideal.acceleration)),
        }  # fmt: skip
        for key, pred in runs.items():
            errors[key].append(_window_errors(bundle, pred, truth))
        sequences += [m.activity] * len(errors["pipeline"][-1])
    e = {k: np.concatenate(v)[None] for k, v in errors.items()}
    # calibration and ONNX add nothing of their own: a hundredth of a degree at most, in
    # every window
    assert np.abs(e["pipeline"] - e["same_errors"]).max() < 0.01
    # five clips are too few sequences for a 95 % sign-flip interval (it needs six): the
    # windows are the unit here, an optimistic one, which only makes the check stricter
    effect = paired_difference(e["same_errors"], e["ideal"])
    total = paired_difference(e["pipeline"], e["ideal"])
    assert paired_difference(e["pipeline"], e["ideal"], sequences=sequences).bounded is False
    # the pipeline's cost over ideal inputs is the error model's, within its interval
    assert effect.bounded and effect.low - 0.01 <= total.mean <= effect.high + 0.01, (total, effect)


def _refused(argv, out, fragment, capsys) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("imuopt: error: ") and fragment in err and "\n" not in err, err
    assert not out.exists()  # nothing written


@pytest.mark.parametrize(
    "change, fragment",
    [
        (["--acc-units", "m/s2"], "in g, not m/s^2: pass --acc-units g"),
        (["--quat-order", "wxyz"], "pass --quat-order xyzw"),
        (["--gravity", "removed"], "gravity is included (pass --gravity included)"),
        (["--acc-frame", "global"], "pass --acc-frame sensor"),
    ],
)
def test_a_misdeclared_recording_is_refused_with_its_fix(session, change, fragment, capsys):
    conv = list(CONV)
    conv[conv.index(change[0]) + 1] = change[1]
    out = session["tmp"] / "refused.json"
    argv = ["calibrate", str(session["dir"]), str(session["tmp"] / "tpose.csv"), "--out",
            str(out), *conv]  # fmt: skip
    _refused(argv, out, fragment, capsys)


def _edit(rows: list[list[str]], mistake: str) -> list[list[str]]:
    if mistake == "clock":
        rows[40][0] = rows[10][0]  # a sample stamped back in time
    elif mistake == "gap":
        rows = [r for r in rows if not (r[1] == "head" and 1.0 < float(r[0]) < 1.5)]
    elif mistake == "quaternion":
        rows[30][2] = str(float(rows[30][2]) * 1.2)
    elif mistake == "sensors":
        rows = [r for r in rows if r[1] != "right_knee"]
    elif mistake == "nan":
        rows[30][2] = "nan"
    elif mistake == "one sample":
        rows = [r for i, r in enumerate(rows) if r[1] != "head" or i < len(SITES)]
    return rows


@pytest.mark.parametrize(
    "mistake, fragment",
    [
        ("clock", "clock does not increase"),
        ("gap", "has a 0.5"),
        ("quaternion", "quaternions are not unit length"),
        ("sensors", "do not match the bundle's sites: missing ['right_knee']"),
        ("nan", "quaternion at sample 5 (t = 0.083 s) is NaN or infinite"),
        ("one sample", "sensor head has 1 sample(s)"),
    ],
)
def test_a_damaged_recording_is_refused_naming_what_is_wrong(session, mistake, fragment,
                                                            tmp_path, capsys):  # fmt: skip
    import csv

    with open(session["tmp"] / "tpose.csv") as f:
        head, *rows = list(csv.reader(f))
    path = tmp_path / "bad.csv"
    with open(path, "w", newline="") as f:
        csv.writer(f).writerows([head, *_edit(rows, mistake)])
    out = tmp_path / "refused.json"
    _refused(["calibrate", str(session["dir"]), str(path), "--out", str(out), *CONV], out,
             fragment, capsys)  # fmt: skip


def test_a_z_down_frame_is_declared_with_a_signed_axis_and_named_when_not(session, tmp_path,
                                                                          capsys):  # fmt: skip
    """A vendor frame with z pointing down (NED): calibrated with --up=-z, its mountings
    come out as with z up; declared z up, it is refused with the flag that fixes it."""
    bundle = session["bundle"]
    tpose = Motion(np.tile(np.eye(3), (120, 24, 1, 1)), np.zeros((120, 3)) + [0, 0.9, 0], 60.0)
    ideal = imu_of(tpose, bundle)
    # z down, turned 70 degrees about the vertical; the reference sensor gives the heading
    ned = Rotation.from_euler("z", 70, degrees=True) * Rotation.from_euler("x", -90, degrees=True)
    path = record(ideal.orientation, ideal.acceleration, session["mount"], 60.0,
                  tmp_path / "tpose-ned.csv", earth=ned)  # fmt: skip
    ref = record(np.tile(np.eye(3), (120, 1, 1, 1)), np.zeros((120, 1, 3)), np.eye(3)[None],
                 60.0, tmp_path / "ref-ned.csv", ["reference"], earth=ned)  # fmt: skip
    out = tmp_path / "cal.json"
    conv = [*CONV[:-2], "--up=-z"]
    assert main(["calibrate", str(session["dir"]), str(path), "--reference", str(ref),
                 "--out", str(out), *conv]) == 0  # fmt: skip
    capsys.readouterr()
    cal = Calibration.load(out)
    truth = np.transpose(session["mount"], (0, 2, 1))
    assert mounting_error_deg(np.asarray(cal.sensor_to_segment), truth).max() < 1.0
    refused = tmp_path / "refused.json"
    _refused(["calibrate", str(session["dir"]), str(path), "--out", str(refused), *CONV],
             refused, "pass --up=-z", capsys)  # fmt: skip


MALFORMED = ("nan", "inf", "shuffle", "repeat", "drop", "unknown sensor", "rate", "short")


def _malformed(samples, kind: str, where: float, seed: int, path):
    """The T-pose's samples damaged as ``kind`` says, written to ``path`` (.npz)."""
    rng = np.random.default_rng(seed)
    t = samples["pelvis"]["time"].copy()
    quat = np.stack([samples[n]["quat"] for n in SITES], 1)
    acc = np.stack([samples[n]["acc"] for n in SITES], 1)
    names, i = list(SITES), int(where * (len(t) - 1))
    if kind in ("nan", "inf"):
        target = quat if rng.random() < 0.5 else acc
        target[i, rng.integers(len(SITES)), rng.integers(target.shape[-1])] = (
            np.nan if kind == "nan" else np.inf
        )
    elif kind == "shuffle":
        t = rng.permutation(t)
    elif kind == "repeat":
        t[i] = t[max(i - 1, 0)]
    elif kind == "drop":
        keep = np.ones(len(t), bool)
        keep[i : i + rng.integers(1, 40)] = False
        t, quat, acc = t[keep], quat[keep], acc[keep]
    elif kind == "unknown sensor":
        names[rng.integers(len(names))] = "left_ear"
    elif kind == "rate":
        t = t[0] + (t - t[0]) * float(rng.choice([0.01, 0.3, 3.0, 40.0]))
    elif kind == "short":
        t, quat, acc = t[: i % 4 + 1], quat[: i % 4 + 1], acc[: i % 4 + 1]
    np.savez(path, time=t, sensors=np.array(names), quat=quat, acc=acc)
    return path


@settings(
    max_examples=30, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)
@given(kind=st.sampled_from(MALFORMED), where=st.floats(0.0, 1.0), seed=st.integers(0, 9))
def test_a_malformed_recording_is_calibrated_and_predicted_or_refused_never_a_traceback(
    session, tmp_path_factory, kind, where, seed
):
    """Property: `imuopt calibrate` and `imuopt predict` of a recording damaged any of these
    ways end with exit 0 and finite results, or exit 2 and one line naming the file; nothing
    else escapes, and a refused command writes nothing."""
    import contextlib
    import io

    tmp = tmp_path_factory.mktemp("malformed")
    path = _malformed(_samples(session["tmp"] / "tpose.csv"), kind, where, seed, tmp / "rec.npz")
    cal = tmp / "cal.json"
    commands = {
        "calibrate": ["--reference", str(session["tmp"] / "ref.csv"), "--out", str(cal)],
        "predict": ["--calibration", str(session["tmp"] / "calibration.json"), "--out",
                    str(tmp / "pred")],
    }  # fmt: skip
    for command, options in commands.items():
        err = io.StringIO()
        argv = [command, str(session["dir"]), str(path), *options, *CONV]
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            code = main(argv)
        line = err.getvalue().strip()
        if code == 2:
            assert line.startswith(f"imuopt: error: {path}") and "\n" not in line, line
            assert not cal.exists() and not (tmp / "pred").exists()
            continue
        assert code == 0, line
        if command == "calibrate":
            assert np.isfinite(np.asarray(Calibration.load(cal).sensor_to_segment)).all()
        else:
            with np.load(tmp / "pred" / "poses.npz") as f:
                assert np.isfinite(f["poses"]).all() and len(f["poses"]) >= 2


def test_a_calibration_in_which_the_subject_moved_is_refused(session, tmp_path, capsys):
    bundle = session["bundle"]
    moving = imu_of(session["clips"][0], bundle)  # getting up: nothing like a held pose
    path = record(moving.orientation[:120], moving.acceleration[:120], session["mount"], 60.0,
                  tmp_path / "moving.csv")  # fmt: skip
    out = tmp_path / "refused.json"
    _refused(["calibrate", str(session["dir"]), str(path), "--out", str(out), *CONV], out,
             "moved during the T-pose", capsys)  # fmt: skip


@pytest.mark.parametrize("rate", [25.0, 10_000.0])
def test_a_recording_reads_the_same_at_any_rate(session, rate, tmp_path):
    """The checks measure rest, gaps and windows in seconds: a motion recorded at 25 Hz or at
    10 kHz (the same motion, resampled) passes them as it does at 60 Hz."""
    from scipy.spatial.transform import Slerp

    from placement.deploy.recording import Conventions, read_recording

    samples = _samples(session["tmp"] / "punch.csv")
    t0 = samples["pelvis"]["time"]
    grid = np.arange(t0[0], t0[-1], 1.0 / rate)
    quat, acc = [], []
    for name in SITES:
        s = samples[name]
        quat.append(Slerp(s["time"], Rotation.from_quat(s["quat"]))(grid).as_quat())
        acc.append(np.stack([np.interp(grid, s["time"], s["acc"][:, k]) for k in range(3)], -1))
    path = tmp_path / "resampled.npz"
    np.savez(path, time=grid, sensors=np.array(SITES), quat=np.stack(quat, 1),
             acc=np.stack(acc, 1))  # fmt: skip
    conv = Conventions("xyzw", "g", "sensor", "included", "z")
    rec = read_recording(path, tuple(SITES), 60.0, conv)
    ref = read_recording(session["tmp"] / "punch.csv", tuple(SITES), 60.0, conv)
    n = min(len(rec.orientation), len(ref.orientation)) - 2
    turned = Rotation.from_matrix(
        rec.orientation[1:n].reshape(-1, 3, 3)
    ).inv() * Rotation.from_matrix(ref.orientation[1:n].reshape(-1, 3, 3))
    degrees = np.degrees(turned.magnitude())
    if rate > 60:  # the same motion, finer: the same rotations
        assert degrees.max() < 0.5
    else:  # a punch at 25 Hz loses its fastest detail, not its shape
        assert np.median(degrees) < 1.5
    assert any("resampled to 60 Hz" in note for note in rec.notes)


def _samples(path):
    from placement.deploy.recording import read_samples

    return read_samples(path)


def test_a_stream_poses_each_frame_once_its_latency_has_arrived(session):
    """Pushed sample by sample, the stream gives the pose of frame t when frame t + L has
    come, from the window ending there: the offline model's on the same window."""
    from placement.deploy.predict import torch_runner
    from placement.deploy.recording import Conventions, read_recording
    from placement.deploy.stream import PoseStream

    bundle, tmp = session["bundle"], session["tmp"]
    conv = Conventions("xyzw", "g", "sensor", "included", "z")
    cal = Calibration.load(tmp / "calibration.json")
    stream = PoseStream(bundle, cal, latency=4, conventions=conv)
    assert stream.latency_s == pytest.approx(4 / 60)
    samples = _samples(tmp / "punch.csv")
    times = samples["pelvis"]["time"]
    poses = []
    for i, t in enumerate(times):
        readings = {n: (s["quat"][i], s["acc"][i]) for n, s in samples.items()}
        poses += stream.push(float(t), readings)
    assert len(poses) == len(times) - 4
    x = features(bundle, *cal.apply(read_recording(tmp / "punch.csv", bundle.sites, 60.0, conv)))
    run, w = torch_runner(bundle), bundle.window
    for k in (0, 10, len(poses) - 1):
        t_pose, rot = poses[k]
        assert t_pose == pytest.approx(times[k], abs=1e-5)
        end = k + 4 + 1
        ref = run(x[max(0, end - w) : end][None])[0][-1 - 4]
        assert np.abs(rot - ref).max() < 1e-4


def test_a_stream_on_jittered_clocks_gives_the_offline_poses_and_flushes_its_tail(session):
    """Each sensor on its own clock at its own rate (60 to 120 Hz), every interval jittered
    by up to 20 % (the samples pushed in time order, one sensor at a time): the stream
    interpolates every sensor at each tick from its samples around it, so its poses are the
    offline model's on the same ticks, and flush() poses the last frames, which wait for
    their latency."""
    from scipy.spatial.transform import Slerp

    from placement.deploy.predict import torch_runner
    from placement.deploy.recording import Conventions, Recording
    from placement.deploy.stream import PoseStream

    bundle, tmp = session["bundle"], session["tmp"]
    conv = Conventions("xyzw", "g", "sensor", "included", "z")
    cal = Calibration.load(tmp / "calibration.json")
    samples = _samples(tmp / "punch.csv")
    t_common = samples["pelvis"]["time"]
    rng = np.random.default_rng(0)
    clocks, events = {}, []
    rates = dict(zip(SITES, (60.0, 100.0, 75.0, 60.0, 120.0, 90.0)))  # mixed sensors
    for name in SITES:  # its own clock and rate, every interval jittered by up to 20 %
        steps = (1 + rng.uniform(-0.2, 0.2, 3 * len(t_common))) / rates[name]
        t = t_common[0] + np.concatenate([[0.0], np.cumsum(steps)])
        t = t[t <= t_common[-1]]
        s = samples[name]
        quat = Slerp(t_common, Rotation.from_quat(s["quat"]))(t).as_quat()
        acc = np.stack([np.interp(t, t_common, s["acc"][:, k]) for k in range(3)], -1)
        clocks[name] = (t, quat, acc)
        events += [(float(ti), name, i) for i, ti in enumerate(t)]
    latency = 4
    stream = PoseStream(bundle, cal, latency=latency, conventions=conv)
    poses = []
    for t, name, i in sorted(events):
        poses += stream.push(t, {name: (clocks[name][1][i], clocks[name][2][i])})
    tail = stream.flush()
    assert len(tail) == latency and stream.flush() == []
    poses += tail
    # offline: each sensor read at the stream's ticks from its own samples
    ticks = t_common[0] + np.arange(stream.frames_made) / 60.0
    ori, acc = [], []
    for name in SITES:
        t, quat, a = clocks[name]
        rot = Slerp(t, quat_rotations_xyzw(quat))(np.clip(ticks, t[0], t[-1]))
        a_model = rot.apply(np.stack([np.interp(ticks, t, a[:, k]) for k in range(3)], -1))
        ori.append(rot.as_matrix())
        acc.append(a_model * GRAVITY - GRAVITY * conv.up_vector)
    rec = Recording(tuple(SITES), 60.0, np.stack(ori, 1), np.stack(acc, 1), [])
    x = features(bundle, *cal.apply(rec))
    run, w = torch_runner(bundle), bundle.window
    assert len(poses) == stream.frames_made
    for k in range(len(poses)):  # every frame, the flushed tail included
        t_pose, rot = poses[k]
        assert t_pose == pytest.approx(ticks[k], abs=1e-6)
        end = min(k + latency + 1, len(x))
        ref = run(x[max(0, end - w) : end][None])[0][k - end]
        assert np.abs(rot - ref).max() < 1e-4, k


def quat_rotations_xyzw(quat: np.ndarray) -> Rotation:
    return Rotation.from_quat(quat / np.linalg.norm(quat, axis=-1, keepdims=True))


def test_a_stream_with_a_hop_poses_hop_frames_per_run_each_from_its_window(session):
    """hop 3, latency 2: the model runs every third frame and poses the three frames whose
    latency has passed, each from the window ending at that run's newest frame."""
    from placement.deploy.predict import torch_runner
    from placement.deploy.recording import Conventions, read_recording
    from placement.deploy.stream import PoseStream

    bundle, tmp = session["bundle"], session["tmp"]
    conv = Conventions("xyzw", "g", "sensor", "included", "z")
    cal = Calibration.load(tmp / "calibration.json")
    calls = []
    run = torch_runner(bundle)
    stream = PoseStream(bundle, cal, latency=2, hop=3, conventions=conv,
                        runner=lambda x: calls.append(len(x[0])) or run(x))  # fmt: skip
    assert stream.latency_s == pytest.approx(4 / 60)  # the longest wait: 2 + 3 - 1 frames
    samples = _samples(tmp / "walk.csv")
    times = samples["pelvis"]["time"]
    poses = []
    for i, t in enumerate(times):
        poses += stream.push(float(t), {n: (s["quat"][i], s["acc"][i]) for n, s in samples.items()})
    n = len(times)
    assert len(poses) == (n - 2) // 3 * 3 and len(calls) == (n - 2) // 3
    assert [p[0] for p in poses] == pytest.approx(list(times[: len(poses)]), abs=1e-5)
    x = features(bundle, *cal.apply(read_recording(tmp / "walk.csv", bundle.sites, 60.0, conv)))
    w = bundle.window
    for k in (0, 1, 2, 30, len(poses) - 1):
        end = (k // 3) * 3 + 3 + 2  # frames seen at the run that posed frame k
        ref = run(x[max(0, end - w) : end][None])[0][k - end]
        assert np.abs(poses[k][1] - ref).max() < 1e-4
    with pytest.raises(InputError, match="do not fit the 32-frame window"):
        PoseStream(bundle, cal, latency=30, hop=3)


def test_a_heading_reset_undoes_a_drift_about_the_vertical(session, tmp_path, capsys):
    """The sensors' global frame drifts 25 degrees about the vertical; standing still facing
    forward, `imuopt calibrate --reset-heading` turns the heading back, keeping the
    mountings, and the stream's reset does the same from its latest readings."""
    from placement.deploy.recording import Conventions, read_recording
    from placement.deploy.stream import PoseStream

    bundle, tmp, mount = session["bundle"], session["tmp"], session["mount"]
    drifted = Rotation.from_euler("z", 25, degrees=True) * EARTH  # about the recording's up
    still = imu_of(Motion(np.tile(np.eye(3), (60, 24, 1, 1)), np.zeros((60, 3)), 60.0), bundle)
    record(still.orientation, still.acceleration, mount, 60.0, tmp_path / "stand.csv",
           earth=drifted)  # fmt: skip
    walk = session["real"]["walk"]
    record(walk.orientation, walk.acceleration, mount, 60.0, tmp_path / "walk.csv", earth=drifted)
    out = tmp_path / "reset.json"
    argv = ["calibrate", str(session["dir"]), str(tmp_path / "stand.csv"), "--reset-heading",
            str(tmp / "calibration.json"), "--out", str(out), *CONV]  # fmt: skip
    assert main(argv) == 0
    assert "turned by +25.0°" in capsys.readouterr().out
    old, new = Calibration.load(tmp / "calibration.json"), Calibration.load(out)
    assert np.allclose(old.sensor_to_segment, new.sensor_to_segment)
    conv = Conventions("xyzw", "g", "sensor", "included", "z")
    model = {}
    for name, cal, path in (
        ("truth", old, tmp / "walk.csv"),
        ("drifted", old, tmp_path / "walk.csv"),
        ("reset", new, tmp_path / "walk.csv"),
    ):
        model[name] = cal.apply(read_recording(path, bundle.sites, 60.0, conv))[0]
    every = {k: v.reshape(-1, 3, 3) for k, v in model.items()}  # every frame and sensor
    assert mounting_error_deg(every["drifted"], every["truth"]).min() > 20.0
    assert mounting_error_deg(every["reset"], every["truth"]).max() < 0.01
    stream = PoseStream(bundle, old, conventions=conv)
    stand = _samples(tmp_path / "stand.csv")
    stream.push(0.0, {n: (s["quat"][0], s["acc"][0]) for n, s in stand.items()})
    assert stream.reset_heading() == pytest.approx(25.0, abs=0.01)
    assert np.allclose(stream.calibration.global_to_model, new.global_to_model, atol=1e-6)


def test_a_stream_resamples_irregular_pushes_and_reads_a_silent_sensor_as_absent(session):
    from placement.deploy.recording import Conventions
    from placement.deploy.stream import PoseStream

    bundle, tmp = session["bundle"], session["tmp"]
    conv = Conventions("xyzw", "g", "sensor", "included", "z")
    stream = PoseStream(bundle, Calibration.load(tmp / "calibration.json"), latency=0,
                        conventions=conv)  # fmt: skip
    samples = _samples(tmp / "getup_faceup.csv")
    rng = np.random.default_rng(0)
    poses, clock = [], 0.0
    for i in range(len(samples["pelvis"]["time"])):
        clock += rng.uniform(0.5, 1.5) / 60  # a jittery sender
        names = [n for n in samples if not (n == "head" and clock > 1.0)]  # the head goes quiet
        poses += stream.push(clock, {n: (samples[n]["quat"][i], samples[n]["acc"][i])
                                     for n in names})  # fmt: skip
    assert len(poses) == pytest.approx(clock * 60, abs=2)  # one pose per model frame
    head = bundle.sites.index("head")
    last = np.asarray(stream._frames[-1]).reshape(len(bundle.sites), 12)
    assert not last[head].any() and last[0].any()  # absent reads zeros
    with pytest.raises(InputError, match="not after its previous one"):
        stream.push(clock - 1.0, {"pelvis": (samples["pelvis"]["quat"][0], [0, 0, 1.0])})


def test_the_live_replay_example_streams_a_recording(session, capsys):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[3] / "examples" / "live_replay.py"
    spec = importlib.util.spec_from_file_location("live_replay", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    tmp = session["tmp"]
    argv = [str(session["dir"]), str(tmp / "walk.csv"), "--calibration",
            str(tmp / "calibration.json"), "--onnx", str(tmp / "model.onnx"), "--speed", "0",
            "--latency", "8", *CONV]  # fmt: skip
    assert module.main(argv) == 0
    out = capsys.readouterr().out
    assert "poses/s" in out and "stated latency 133 ms" in out


def test_a_prediction_can_be_looked_at_as_an_animation(session):
    from PIL import Image

    bvh = (session["tmp"] / "walk" / "poses.bvh").read_text()
    assert bvh.startswith("HIERARCHY\nROOT pelvis") and "Frames: 76" in bvh

    with Image.open(session["tmp"] / "walk" / "poses.gif") as gif:
        assert gif.n_frames == -(-76 // 4) and gif.size[0] > 100  # every 4th of 76 frames


def test_an_n_pose_calibrates_as_well_as_a_t_pose_when_named(session, tmp_path):
    from placement.deploy.calibration import pose_rotations

    bundle, mount = session["bundle"], session["mount"]
    npose = Motion(np.tile(pose_rotations("npose"), (120, 1, 1, 1)),
                   np.zeros((120, 3)) + [0, 0.9, 0], 60.0)  # fmt: skip
    held = imu_of(npose, bundle)
    path = record(held.orientation, held.acceleration, mount, 60.0, tmp_path / "npose.csv")
    truth = np.transpose(mount, (0, 2, 1))
    found = {}
    for pose in ("npose", "tpose"):
        out = tmp_path / f"{pose}.json"
        ref = str(session["tmp"] / "ref.csv")
        argv = ["calibrate", str(session["dir"]), str(path), "--reference", ref, "--pose",
                pose, "--out", str(out), *CONV]  # fmt: skip
        assert main(argv) == 0
        r_s = np.asarray(Calibration.load(out).sensor_to_segment)
        found[pose] = mounting_error_deg(r_s, truth)
    assert found["npose"].max() < 1.0, found
    wrists = [bundle.sites.index(s) for s in ("left_wrist", "right_wrist")]
    assert found["tpose"][wrists].min() > 45.0  # the wrong pose named: the arms' sensors off


def _along_the_bones(bundle, seed: int = 5) -> np.ndarray:
    """Straps as a mounting sheet asks: each arm sensor turned any way about its bone (its x),
    the others any way at all."""
    from placement.deploy.calibration import ARM_JOINTS

    rng = np.random.default_rng(seed)
    mount = yaws(len(SITES), seed)
    for j, m in enumerate(bundle.mounting):
        if m["joint"] in ARM_JOINTS:
            mount[j] = Rotation.from_euler("x", rng.uniform(-180, 180), degrees=True).as_matrix()
    return mount


def test_calibration_without_a_reference_checks_its_heading_on_the_arm_sensors(
    session, tmp_path, capsys
):
    """The recording frame is turned 40 degrees from where the subject faced: without a
    reference that turn would go into every mounting.  The arm sensors, strapped along their
    bones, measure it: the calibration is refused naming the turn, `--heading arms` takes it
    out (mountings within a degree), and a subject who faced the assumed way passes checked."""
    bundle = session["bundle"]
    tpose = Motion(np.tile(np.eye(3), (120, 24, 1, 1)), np.zeros((120, 3)) + [0, 0.9, 0], 60.0)
    ideal = imu_of(tpose, bundle)
    mount = _along_the_bones(bundle)
    truth = np.transpose(mount, (0, 2, 1))
    turned = record(ideal.orientation, ideal.acceleration, mount, 60.0, tmp_path / "turned.csv")
    out = tmp_path / "cal.json"
    base = ["calibrate", str(session["dir"]), str(turned), "--out", str(out), *CONV]
    _refused(base, out, "Pass --heading arms", capsys)
    assert main([*base, "--heading", "arms"]) == 0
    assert "heading: from 2 arm sensors" in capsys.readouterr().out
    assert mounting_error_deg(np.asarray(Calibration.load(out).sensor_to_segment), truth).max() < 1
    facing = Rotation.from_euler("x", 90, degrees=True)  # z up, no turn: the subject faced -y
    path = record(ideal.orientation, ideal.acceleration, mount, 60.0, tmp_path / "faced.csv",
                  earth=facing)  # fmt: skip
    assert main(["calibrate", str(session["dir"]), str(path), "--out", str(out), *CONV]) == 0
    said = capsys.readouterr().out
    assert "faced the recording's -y (checked: 2 arm sensors" in said, said
    cal = Calibration.load(out)
    assert mounting_error_deg(np.asarray(cal.sensor_to_segment), truth).max() < 1
    assert cal.mounting == bundle.mounting_key() and "checked" in cal.heading
    # straps turned any way: nothing to check by, and the calibration says so
    assert main([*base[:2], str(session["tmp"] / "tpose.csv"), *base[3:]]) == 0
    assert "assumed, not checked" in capsys.readouterr().out


def test_a_sensor_on_another_clock_is_refused_until_its_offset_is_declared(
    session, tmp_path, capsys
):
    """One sensor's clock counts from another moment (1000 s later): refused, naming the
    offset to declare; declared, the poses are those of the recording on one clock."""
    import shutil

    samples = _samples(session["tmp"] / "punch.csv")
    time = {n: samples[n]["time"] + (1000.0 if n == "left_wrist" else 0.0) for n in SITES}
    rows = ["time,sensor,q0,q1,q2,q3,ax,ay,az"]
    for n in SITES:
        for t, q, a in zip(time[n], samples[n]["quat"], samples[n]["acc"]):
            rows.append(",".join([f"{t:.6f}", n, *(f"{v:.9g}" for v in (*q, *a))]))
    path = tmp_path / "clocks.csv"
    path.write_text("\n".join(rows) + "\n")
    out = tmp_path / "pred"
    argv = ["predict", str(session["dir"]), str(path), "--calibration",
            str(session["tmp"] / "calibration.json"), "--out", str(out), *CONV]  # fmt: skip
    _refused(argv, out, "--clock-offset left_wrist=-1000.000", capsys)
    assert main([*argv, "--clock-offset", "left_wrist=-1000"]) == 0
    shutil.move(out / "poses.npz", tmp_path / "declared.npz")
    argv[2] = str(session["tmp"] / "punch.csv")
    assert main(argv) == 0
    with np.load(tmp_path / "declared.npz") as a, np.load(out / "poses.npz") as b:
        assert np.abs(a["poses"] - b["poses"]).max() < 1e-4
