"""The deployment model of a placement: trained, tested, bundled, reloaded and exported."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

import placement.api as api
from placement.cli import main
from placement.core.errors import InputError
from placement.deploy import load_bundle, train_bundle
from placement.deploy.export import TOLERANCE, export, onnx_metadata
from tests.conftest import NO_CACHE

pytestmark = pytest.mark.slow

SITES = ["pelvis", "head", "left_wrist", "right_wrist"]
DATA = {"n_subjects": 5, "trials": 1, "duration": 3.0, "activities": ["walk", "waving"]}
NETS = {
    "transformer": {"d_model": 16, "layers": 1, "heads": 2, "ff": 32},
    "birnn": {"hidden": 16, "layers": 1},
}


def tiny_run(arch: str = "transformer") -> dict:
    return {
        "data": {"params": DATA, "window": 32, "stride": 16},
        "surrogate": {"architecture": arch, "network": NETS[arch]},
        "compute": NO_CACHE,
    }


@pytest.fixture(scope="module", params=["transformer", "birnn"])
def bundle_dir(request, tmp_path_factory):
    bundle = train_bundle(SITES, tiny_run(request.param), train={"epochs": 2}, progress=False)
    return bundle.save(tmp_path_factory.mktemp(request.param))


@pytest.fixture(scope="module")
def onnx_export(bundle_dir) -> dict:
    """The bundle exported to ONNX once (the export itself is checked against PyTorch below;
    the how-to reuses the file)."""
    return export(load_bundle(bundle_dir), "onnx", bundle_dir.parent / f"{bundle_dir.name}.onnx")


def test_a_bundle_records_what_running_and_trusting_the_model_need(bundle_dir):
    meta = json.loads((bundle_dir / "bundle.json").read_text())
    assert meta["format_version"] == 1 and meta["sites"] == SITES  # pool order
    assert [m["segment"] for m in meta["mounting"]] == SITES  # joint sites: their own segment
    assert meta["fps"] == 60.0 and meta["window"] == 32 and meta["normalization"] == "global"
    assert meta["train"]["epochs"] == 2 and meta["train"]["patience"] == 10
    e = meta["test"]["loc_rot_err"]
    assert e["low"] <= e["mean"] <= e["high"] and meta["test"]["windows"] > 0
    assert meta["run"]["data"]["params"] == DATA and len(meta["data_fingerprint"]) == 16
    # the run it records is the one it was trained with: its architecture is the model's
    assert meta["run"]["surrogate"]["architecture"] == meta["model"]["arch"]


def test_a_reloaded_bundle_predicts_what_was_saved(bundle_dir):
    bundle = load_bundle(bundle_dir)
    again = load_bundle(bundle_dir / "bundle.json")
    x = torch.as_tensor(bundle.check)
    assert x.shape[1:] == (32, len(SITES) * 12)
    assert torch.equal(bundle.predict(x), again.predict(x))


def test_a_bundle_of_a_newer_format_or_none_is_refused(bundle_dir, tmp_path):
    with pytest.raises(InputError, match="no bundle at"):
        load_bundle(tmp_path)
    newer = tmp_path / "newer"
    newer.mkdir()
    meta = json.loads((bundle_dir / "bundle.json").read_text())
    (newer / "bundle.json").write_text(json.dumps({**meta, "format_version": 99}))
    with pytest.raises(InputError, match="format 99, newer than the 1 this imuoptimize reads"):
        load_bundle(newer)


@pytest.mark.parametrize("fmt", ["onnx", "torchscript"])
def test_an_export_matches_pytorch_on_real_windows_and_any_length(
    bundle_dir, fmt, tmp_path, request
):
    bundle = load_bundle(bundle_dir)
    if fmt == "onnx":
        done = request.getfixturevalue("onnx_export")
    else:
        done = export(bundle, fmt, tmp_path / f"model.{fmt}")
    assert done["max_abs_diff"] <= TOLERANCE and done["windows"] == len(bundle.check)
    # other batch and time sizes than the export's example (dynamic axes)
    x = np.concatenate([bundle.check[:3, :20]] * 2, axis=1)  # (3, 40, S*12)
    with torch.no_grad():
        ref = bundle.model(torch.as_tensor(x)).numpy()
    if fmt == "onnx":
        import onnxruntime as ort

        session = ort.InferenceSession(done["path"], providers=["CPUExecutionProvider"])
        got = session.run(None, {"imu_features": x})[0]
        meta = onnx_metadata(done["path"])
        assert meta["imuoptimize.sites"] == ",".join(SITES)
        assert json.loads(meta["imuoptimize.bundle"])["fps"] == 60.0
    else:
        with torch.no_grad(), pytest.warns(DeprecationWarning):  # torch's, of TorchScript
            got = torch.jit.load(done["path"])(torch.as_tensor(x)).numpy()
    assert got.shape == (3, 40, 24, 3, 3) and np.abs(got - ref).max() <= TOLERANCE


def test_train_and_export_from_the_command_line(tmp_path, capsys):
    sel = api.select_sensors(
        3, "ablation", data=tiny_run()["data"], surrogate={"network": NETS["transformer"],
        "train": {"epochs": 1}}, compute=NO_CACHE, problem={"references": []},
    )  # fmt: skip
    path = sel.save(tmp_path / "selection.json")
    out = tmp_path / "bundle"
    argv = ["train", "--from", str(path), "--epochs", "1", "--out", str(out), "--quiet",
            "--causal"]  # fmt: skip
    assert main(argv) == 0, capsys.readouterr().err
    printed = capsys.readouterr().out
    assert "held-out test" in printed and "loc_rot_err" in printed and "causal" in printed
    bundle = load_bundle(out)
    assert bundle.sites == tuple(sel.sites) and bundle.causal
    assert main(["export", str(out), "--format", "torchscript"]) == 0
    assert (out / "model.pt").is_file() and "largest difference" in capsys.readouterr().out
    # the causal mask exports to ONNX at any length, and a frame's pose ignores later frames
    import onnxruntime as ort

    done = export(bundle, "onnx", tmp_path / "causal.onnx")
    session = ort.InferenceSession(done["path"], providers=["CPUExecutionProvider"])
    x = np.concatenate([bundle.check[:2]] * 2, axis=1)  # (2, 64, S*12)
    later = x.copy()
    later[:, 40:] = bundle.check[2:4, :24]
    got, changed = (session.run(None, {"imu_features": v})[0] for v in (x, later))
    assert np.abs(got - bundle.predict(x).numpy()).max() <= TOLERANCE
    assert np.abs(got[:, :40] - changed[:, :40]).max() <= 1e-6 < np.abs(got - changed).max()


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["train"], "name the placement: --from selection.json, or --sites"),
        (["train", "--from", "{tmp}/nowhere.json"], "--from: no run file at"),
        (["train", "--sites", "left_wrist", "--epochs", "0"], "epochs must be a positive"),
        (["export", "{tmp}"], "no bundle at"),
    ],
)
def test_deployment_commands_refuse_bad_input_in_one_line(argv, fragment, tmp_path, capsys,
                                                         count_loads):  # fmt: skip
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    out = ["--out", str(tmp_path / "b")] if argv[0] == "train" else []
    assert main(argv + out) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("imuopt: error: ") and fragment in err and "\n" not in err, err
    assert count_loads == []


def _damage(bundle_dir, tmp_path, onnx_path, case: str) -> tuple[list[str], str]:
    """A copy of the bundle damaged as ``case`` says, and the command that must refuse it."""
    import shutil

    b = tmp_path / "bundle"
    shutil.copytree(bundle_dir, b)
    meta = json.loads((b / "bundle.json").read_text())
    predict = ["predict", str(b), str(tmp_path / "rec.csv"), "--calibration",
               str(tmp_path / "cal.json"), "--out", str(tmp_path / "pred")]  # fmt: skip
    if case == "no model":
        del meta["model"]
    elif case == "fps 0":
        meta["fps"] = 0
    (b / "bundle.json").write_text(json.dumps(meta))
    if case == "truncated weights":
        data = (b / "weights.pt").read_bytes()
        (b / "weights.pt").write_bytes(data[: len(data) // 2])
    elif case == "other weights":
        torch.save({"w": torch.zeros(3)}, b / "weights.pt")
    elif case == "another bundle's export":  # the same network and sites, other weights
        state = torch.load(b / "weights.pt", weights_only=True)
        first = next(iter(state))
        state[first] = state[first] + 1e-3
        torch.save(state, b / "weights.pt")
        return [*predict, "--onnx", str(onnx_path)], "was exported from another bundle"
    elif case == "truncated check":
        data = (b / "check.npz").read_bytes()
        (b / "check.npz").write_bytes(data[: len(data) // 2])
    elif case == "not onnx":
        (tmp_path / "model.onnx").write_text("not a model")
        return [*predict, "--onnx", str(tmp_path / "model.onnx")], "is not an ONNX model"
    elif case == "missing onnx":
        return [*predict, "--onnx", str(tmp_path / "none.onnx")], "no such file"
    elif case in ("calibration NaN", "calibration shape", "another placement's calibration"):
        n = len(meta["sites"])
        cal = {"sites": meta["sites"], "global_to_model": np.eye(3).tolist(),
               "sensor_to_segment": np.tile(np.eye(3), (n, 1, 1)).tolist(),
               "acc_offset": np.zeros((n, 3)).tolist()}  # fmt: skip
        if case == "calibration NaN":
            cal["global_to_model"][1][1] = float("nan")
            fragment = "global_to_model holds NaN"
        elif case == "another placement's calibration":  # the sites alike, mounted otherwise
            cal["mounting"] = "0123456789abcdef"
            fragment = "was made for another placement"
        else:
            cal["acc_offset"] = cal["acc_offset"][:-1]
            fragment = f"acc_offset has shape ({n - 1}, 3); it must be ({n}, 3)"
        (tmp_path / "cal.json").write_text(json.dumps(cal))
        return predict, fragment
    elif case == "export over weights":
        return ["export", str(b), "--out", str(b / "weights.pt")], "one of the bundle's own"
    elif case == "export under a file":
        (tmp_path / "afile").write_text("x")
        return ["export", str(b), "--out", str(tmp_path / "afile" / "m.onnx")], "is a file"
    fragment = {
        "no model": "model is missing",
        "fps 0": "fps has an invalid value 0",
        "truncated weights": "weights.pt is missing or damaged",
        "other weights": "does not fit the network",
        "truncated check": "check.npz is damaged",
    }[case]
    return ["export", str(b), "--format", "torchscript"], fragment


@pytest.mark.parametrize(
    "case",
    ["no model", "fps 0", "truncated weights", "other weights", "truncated check", "not onnx",
     "missing onnx", "another bundle's export", "export over weights", "export under a file",
     "calibration NaN", "calibration shape", "another placement's calibration"],
)  # fmt: skip
def test_a_damaged_or_mismatched_bundle_is_refused_and_nothing_changes(
    bundle_dir, onnx_export, tmp_path, capsys, case
):
    argv, fragment = _damage(bundle_dir, tmp_path, onnx_export["path"], case)
    before = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("imuopt: error: ") and fragment in err and "\n" not in err, err
    after = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    assert after == before  # every file as it was; nothing new written


def test_the_deploy_howto_runs_an_exported_model(bundle_dir, onnx_export, tmp_path, monkeypatch):
    import shutil
    from pathlib import Path

    from placement.deploy.calibration import Calibration

    page = Path(__file__).resolve().parents[3] / "docs" / "howto" / "deploy.md"
    python = [b.split("\n", 1)[1] for b in page.read_text().split("```")[1::2]
              if b.startswith("python\n")]  # fmt: skip
    shutil.copytree(bundle_dir, tmp_path / "bundle")
    monkeypatch.chdir(tmp_path)
    shutil.copy(onnx_export["path"], "bundle/model.onnx")
    ns: dict = {}
    exec(python[0], ns)
    assert ns["sites"] == SITES and ns["rotations"].shape == (8, 32, 24, 3, 3)
    # the streaming block, on a calibration made for this bundle
    bundle = load_bundle("bundle")
    eye = np.eye(3).tolist()
    Calibration(list(bundle.sites), eye, [eye] * len(SITES), [[0.0] * 3] * len(SITES),
                mounting=bundle.mounting_key()).save("calibration.json")  # fmt: skip
    exec(python[1], ns)
    assert ns["stream"].latency == 8 and ns["stream"].flush() == []


def test_the_mounting_sheet_renders_in_a_real_browser_and_prints(bundle_dir, tmp_path):
    from placement.deploy.sheet import print_pdf, write_sheet

    page = write_sheet(bundle_dir, tmp_path / "sheet.html")
    text = page.read_text()
    assert all(f"<td>{s}</td>" in text for s in SITES) and "T-pose" in text
    try:
        shown = print_pdf(page, tmp_path / "sheet.pdf")
    except InputError as exc:  # no Chromium here: .ci/run installs it
        pytest.skip(str(exc))
    assert shown == {"console_errors": [], "images_loaded": True}
    assert (tmp_path / "sheet.pdf").read_bytes()[:5] == b"%PDF-"


def test_a_selections_sheet_names_each_sites_zone_and_device(tmp_path):
    from placement.deploy.sheet import sheet_sites, write_sheet

    four = ["left_thigh:proximal:lateral", "right_thigh:proximal:lateral",
            "left_forearm:distal:dorsal", "right_forearm:distal:dorsal"]  # fmt: skip
    sensors = "watch,left_thigh:proximal:lateral=phone_pocket"
    run = {"problem": {"pool": "surface:100"}, "data": {"sensors": sensors}}
    selection = {"sites": four, "config": {"run": run}}
    path = tmp_path / "selection.json"
    path.write_text(json.dumps(selection))
    pool, sites, _, profiles = sheet_sites(path)
    assert sites == four and profiles[four[0]] == "phone_pocket" and profiles[four[2]] == "watch"
    text = write_sheet(path, tmp_path / "sheet.html").read_text()
    assert "<td>left_wrist</td>" in text and "<td>left_pocket</td>" in text
    assert "skin: z out of it" in text
    with pytest.raises(InputError, match="neither a bundle folder nor a selection JSON"):
        write_sheet(tmp_path / "nothing", tmp_path / "x.html")


def test_a_bvh_file_reads_back_to_the_skeletons_joint_positions(tmp_path):
    """bvhio, a maintained BVH reader, finds every joint where the skeleton's forward
    kinematics puts it, frame by frame."""
    bvhio = pytest.importorskip("bvhio")
    from scipy.spatial.transform import Rotation

    from placement.body.skeleton import Skeleton
    from placement.core.sites import JOINT_NAMES
    from placement.deploy.bvh import write_bvh

    rng = np.random.default_rng(0)
    rot = Rotation.from_rotvec(rng.normal(scale=0.5, size=(4 * 24, 3))).as_matrix()
    rot = rot.reshape(4, 24, 3, 3)
    trans = rng.normal(size=(4, 3)) * 0.1 + [0, 0.9, 0]
    path = write_bvh(tmp_path / "poses.bvh", rot, 60.0, trans)
    _, joints = Skeleton().forward_kinematics(torch.from_numpy(rot), torch.from_numpy(trans))
    root, nodes = bvhio.readAsHierarchy(str(path)), {}
    stack = [root]
    while stack:
        j = stack.pop()
        nodes[j.Name] = j
        stack.extend(j.Children)
    assert set(nodes) == set(JOINT_NAMES)
    for f in range(4):
        root.loadPose(f)
        got = np.array([list(nodes[n].PositionWorld) for n in JOINT_NAMES]) / 100.0
        assert np.abs(got - joints[f].numpy()).max() < 1e-5
