"""Loaders of the formats users bring, on small files generated here in those formats."""

from __future__ import annotations

import json
import pickle

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from placement.api import select_sensors
from placement.cli import main
from placement.core.errors import InputError
from placement.data.amass import amass_dataset, read_amass_file
from placement.data.realimu import (
    DIP_POOL,
    TOTALCAPTURE_ORDER,
    dip_imu_dataset,
    fill_nans,
    totalcapture_dataset,
)
from tests.helpers import TINY_MODEL_ARGS, make_smpl_arrays


def _amass_npz(path, n, fps, key="mocap_framerate", seed=0, hands=True):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / fps
    poses = np.zeros((n, 156 if hands else 72))
    poses[:, 3 * 4] = 0.6 * (1 - np.cos(2 * np.pi * 1.0 * t))  # left knee bends
    poses[:, 3 * 16 + 2] = -0.8  # left shoulder lowers the arm
    if hands:
        poses[:, 66:69] = [0.1, 0.2, 0.3]  # SMPL-H 22: left index finger 1
        poses[:, 111:114] = [0.3, 0.2, 0.1]  # SMPL-H 37: right index finger 1
    trans = np.stack([0.5 * t, 0.1 * np.sin(t), 0.9 + 0.0 * t], -1)  # z-up: height is z
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(
        path,
        poses=poses,
        trans=trans,
        betas=rng.normal(size=16),
        gender="neutral",
        **{key: np.array(fps)},
    )


@pytest.fixture(scope="module")
def amass_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("amass")
    _amass_npz(root / "ACCAD" / "s1" / "walk_poses.npz", 240, 120.0)
    _amass_npz(root / "ACCAD" / "s2" / "kick_poses.npz", 240, 120.0, seed=1)
    _amass_npz(root / "CMU" / "02" / "02_01_poses.npz", 200, 59.94, key="mocap_frame_rate")
    _amass_npz(root / "CMU" / "03" / "short_poses.npz", 20, 120.0)  # 10 frames at 60 Hz
    np.savez(root / "CMU" / "03" / "shape.npz", betas=np.zeros(16), gender="male")
    return root


@pytest.fixture(scope="module")
def smpl_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("model") / "SMPL_NEUTRAL.npz"
    np.savez(path, **make_smpl_arrays())
    return path


def test_amass_reading_conventions(amass_root):
    motion, betas = read_amass_file(amass_root / "ACCAD" / "s1" / "walk_poses.npz")
    assert motion.fps == 120 and betas.shape == (10,)
    # z-up (height 0.9 in z) becomes y-up; forward x stays x
    assert np.allclose(motion.translation[:, 1], 0.9) and motion.translation[-1, 0] > 0.9
    assert np.allclose(motion.translation[:, 2], -0.1 * np.sin(np.arange(240) / 120.0))
    # SMPL joints 22/23 come from SMPL-H joints 22 and 37
    np.testing.assert_allclose(
        Rotation.from_matrix(motion.rotations[0, 22]).as_rotvec(), [0.1, 0.2, 0.3], atol=1e-6
    )
    np.testing.assert_allclose(
        Rotation.from_matrix(motion.rotations[0, 23]).as_rotvec(), [0.3, 0.2, 0.1], atol=1e-6
    )
    # root rotated from z-up to y-up
    np.testing.assert_allclose(
        motion.rotations[0, 0], [[1, 0, 0], [0, 0, 1], [0, -1, 0]], atol=1e-6
    )
    assert read_amass_file(amass_root / "CMU" / "03" / "shape.npz") is None


def test_amass_dataset_on_smpl_bodies(amass_root, smpl_file, tmp_path):
    ds = amass_dataset(amass_root, body=smpl_file, cache_dir=tmp_path)
    names = sorted(r.activity for r in ds.recordings)
    assert names == ["02_01_poses", "kick_poses", "walk_poses"]  # the 10-frame one dropped
    assert {r.source for r in ds.recordings} == {"ACCAD", "CMU"}
    assert set(ds.subjects) == {"ACCAD/s1", "ACCAD/s2", "CMU/02"}
    walk = next(r for r in ds.recordings if r.activity == "walk_poses")
    assert walk.imu.fps == 60 and walk.n_frames == 120  # 120 Hz decimated
    cmu = next(r for r in ds.recordings if r.source == "CMU")
    assert cmu.n_frames == int((200 - 1) / 59.94 * 60) + 1  # 59.94 Hz interpolated
    # the knee bends, so the shin sensor accelerates; the standing right shin barely does
    acc = np.linalg.norm(walk.imu.acceleration, axis=-1)
    assert acc[:, 4].max() > 1.0 and acc[:, 5].max() < acc[:, 4].max()
    cached = sorted(p for p in (tmp_path / "amass").iterdir() if p.is_dir())
    assert len(cached) == 3
    again = amass_dataset(amass_root, body=smpl_file, cache_dir=tmp_path)
    for a, b in zip(ds.recordings, again.recordings):
        np.testing.assert_array_equal(a.imu.acceleration, b.imu.acceleration)
    only = amass_dataset(amass_root, body=smpl_file, datasets=["CMU"], cache_dir="")
    assert {r.source for r in only.recordings} == {"CMU"}


def test_amass_on_the_builtin_skeleton_and_errors(amass_root, tmp_path):
    ds = amass_dataset(amass_root, cache_dir="")
    assert len(ds) == 3
    with pytest.raises(FileNotFoundError, match="does not exist"):
        amass_dataset(tmp_path / "missing")
    with pytest.raises(FileNotFoundError, match="no AMASS"):
        amass_dataset(tmp_path)
    with pytest.raises(FileNotFoundError, match="registration"):
        amass_dataset(amass_root, body=tmp_path / "no-smpl")


def test_select_on_amass_with_smpl_from_the_cli(amass_root, smpl_file, tmp_path, capsys):
    rc = main(
        [
            "select",
            "--k",
            "2",
            "--dataset",
            f"amass:{amass_root}",
            "--body",
            f"smpl:{smpl_file}",
            "--set",
            "data.params=" + '{"progress": false}',
            *TINY_MODEL_ARGS,
            "--out",
            str(tmp_path),
            "--cache-dir",
            str(tmp_path / "c"),
        ]
    )
    assert rc == 0, capsys.readouterr().err
    saved = json.loads(next(tmp_path.glob("selection-*.json")).read_text())
    assert saved["config"]["run"]["data"]["body"].startswith("smpl:")
    assert len(saved["sites"]) == 2


def _dip_file(path, n, seed, nan_frames=(), dead_sensor=False):
    rng = np.random.default_rng(seed)
    ori = Rotation.random(n * 17, random_state=seed).as_matrix().reshape(n, 17, 3, 3)
    acc = rng.normal(size=(n, 17, 3))
    gt = rng.normal(0, 0.3, size=(n, 72))
    for f in nan_frames:
        ori[f, 3] = np.nan
        acc[f, 5] = np.nan
    if dead_sensor:
        acc[:, 7] = np.nan
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as fh:
        pickle.dump({"imu_ori": ori, "imu_acc": acc, "gt": gt}, fh, protocol=2)
    return ori, acc, gt


@pytest.fixture(scope="module")
def dip_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("dip")
    for i in range(1, 11):
        _dip_file(root / f"s_{i:02d}" / "01.pkl", 60, i, nan_frames=(20, 21) if i == 1 else ())
    _dip_file(root / "s_01" / "02.pkl", 60, 99, dead_sensor=True)
    return root


def test_dip_imu_loading_and_nan_handling(dip_root):
    ds = dip_imu_dataset(dip_root)
    assert ds.pool == DIP_POOL and len(ds.pool) == 17
    assert ds.dropped == ["02.pkl"]  # a sensor NaN throughout cannot be filled
    rec = next(r for r in ds.recordings if r.subject == "s_01")
    assert rec.n_frames == 60 - 2 * 6
    assert np.isfinite(rec.imu.orientation).all() and np.isfinite(rec.imu.acceleration).all()
    ori, acc, gt = _dip_file(dip_root / "tmp" / "x.pkl", 60, 1, nan_frames=(20, 21))
    filled = fill_nans(acc)
    np.testing.assert_allclose(filled[20, 5], acc[19, 5] + (acc[22, 5] - acc[19, 5]) / 3)
    np.testing.assert_allclose(rec.imu.acceleration, filled[6:-6].astype(np.float32), rtol=1e-6)
    assert ds.preferred_split["test"] == ["s_09", "s_10"]
    assert DIP_POOL.named_presets()["dip6"] == (
        "left_lower_arm",
        "right_lower_arm",
        "left_lower_leg",
        "right_lower_leg",
        "head",
        "pelvis",
    )


def test_placement_among_the_17_real_sensors(dip_root, tmp_path):
    sel = select_sensors(
        3,
        "ablation",
        data={"source": f"dip:{dip_root}", "window": 16, "stride": 8},
        surrogate={"network": {"d_model": 16, "layers": 1, "heads": 2, "ff": 32},
                   "train": {"epochs": 1}},
        compute={"cache_dir": tmp_path, "progress": False},
    )  # fmt: skip
    assert set(sel.sites) <= set(DIP_POOL.names) and len(sel.sites) == 3
    assert "dip6" in sel.references and "all17" in sel.references
    split = sel.config["resolved"]["data"]["split_subjects"]
    assert split["test"] == ["s_09", "s_10"] and split["val"] == ["s_08"]


def test_totalcapture_reorders_and_removes_bias(tmp_path):
    rng = np.random.default_rng(0)
    n = 50
    ori = Rotation.random(n * 6, random_state=0).as_matrix().reshape(n, 6, 3, 3)
    acc = rng.normal(size=(n, 6, 3)) + np.arange(6)[None, :, None]  # sensor i biased by i
    gt = rng.normal(0, 0.2, size=(n, 72))
    with open(tmp_path / "s3_acting2.pkl", "wb") as fh:
        pickle.dump({"ori": ori, "acc": acc, "gt": gt}, fh, protocol=2)
    ds = totalcapture_dataset(tmp_path)
    rec = ds.recordings[0]
    assert rec.subject == "s3" and rec.activity == "s3_acting2"
    head = ds.pool.names.index("head")
    np.testing.assert_allclose(
        rec.imu.orientation[:, head], ori[6:-6, TOTALCAPTURE_ORDER.index("head")], atol=1e-6
    )
    np.testing.assert_allclose(rec.imu.acceleration.mean(0), 0, atol=1e-5)
    raw = totalcapture_dataset(tmp_path, remove_bias=False).recordings[0]
    pelvis = ds.pool.names.index("pelvis")
    assert raw.imu.acceleration[:, pelvis].mean() > 4  # pelvis is raw sensor 5


def test_real_files_are_read_safely(tmp_path):
    (tmp_path / "s_01").mkdir()

    class Evil:
        def __reduce__(self):
            import os

            return (os.system, ("true",))

    with open(tmp_path / "s_01" / "01.pkl", "wb") as fh:
        pickle.dump({"imu_ori": Evil()}, fh)
    with pytest.raises(pickle.UnpicklingError):
        dip_imu_dataset(tmp_path)


def test_surrogate_trained_on_synthetic_evaluates_on_real_imus(dip_root):
    """Synthesise the built-in activities at DIP's 17 sensor sites, train, and evaluate on the
    (here generated) real recordings: the same pool, so the same surrogate reads both."""
    from placement.api import evaluate, prepare
    from placement.data.synthetic import synthetic_dataset

    synth = synthetic_dataset(n_subjects=3, trials=1, duration=2.0, activities=["walk"],
                              pool=DIP_POOL)  # fmt: skip
    assert synth.pool == DIP_POOL
    wb = prepare({"source": synth, "window": 16, "stride": 16},
                 {"network": {"d_model": 16, "layers": 1, "heads": 2, "ff": 32},
                  "train": {"epochs": 1}},
                 compute={"cache_dir": "", "progress": False})  # fmt: skip
    real = dip_imu_dataset(dip_root).windows(16, 16)
    errors = evaluate(wb.surrogate, real)
    assert set(errors) >= {"loc_rot_err", "ang_err", "pos_err"}
    assert all(np.isfinite(v) for v in errors.values())


def test_memory_mapped_and_parallel_synthesis_equal_in_memory(amass_root, smpl_file, tmp_path):
    plain = amass_dataset(amass_root, body=smpl_file, cache_dir="")
    par = amass_dataset(amass_root, body=smpl_file, cache_dir=tmp_path, n_jobs=2)
    mapped = amass_dataset(amass_root, body=smpl_file, cache_dir=tmp_path)
    loaded = amass_dataset(amass_root, body=smpl_file, cache_dir=tmp_path, mmap=False)
    assert isinstance(mapped.recordings[0].imu.acceleration, np.memmap)
    assert not isinstance(loaded.recordings[0].imu.acceleration, np.memmap)
    for a, b, c, d in zip(plain.recordings, par.recordings, mapped.recordings, loaded.recordings):
        assert a.activity == b.activity == c.activity and a.subject == c.subject
        # worker processes run other thread counts: equal to float32 rounding
        np.testing.assert_allclose(a.imu.acceleration, b.imu.acceleration, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(a.imu.orientation, b.imu.orientation, rtol=1e-5, atol=1e-6)
        np.testing.assert_array_equal(a.pose, b.pose)
        for name in ("acceleration", "orientation"):  # mapped and read: the same bytes
            np.testing.assert_array_equal(getattr(c.imu, name), getattr(d.imu, name))
    wc, wd = mapped.windows(32, 16), loaded.windows(32, 16)
    assert torch.equal(wc.x, wd.x) and torch.equal(wc.y, wd.y)
    with pytest.raises(InputError, match="n_jobs"):
        amass_dataset(amass_root, n_jobs=0, cache_dir="")


def test_a_damaged_cache_entry_is_rebuilt(amass_root, smpl_file, tmp_path):
    first = amass_dataset(amass_root, body=smpl_file, cache_dir=tmp_path, mmap=False)
    entry = next(p for p in (tmp_path / "amass").iterdir() if p.is_dir())
    # damaged in place (a map of this file would fault; the library itself only ever writes
    # new files and renames them, so maps it handed out stay valid)
    (entry / "acc.npy").write_bytes(b"not an array")
    with pytest.warns(UserWarning, match="corrupt"):
        again = amass_dataset(amass_root, body=smpl_file, cache_dir=tmp_path)
    for a, b in zip(first.recordings, again.recordings):
        np.testing.assert_array_equal(a.imu.acceleration, b.imu.acceleration)


def test_amass_takes_named_pools_vertices_and_surface(amass_root, smpl_file):
    ds = amass_dataset(amass_root, body=smpl_file, pool="vertices:30", cache_dir="")
    assert len(ds.pool) == 30 and all(":v" in n for n in ds.pool.names)
    walk = next(r for r in ds.recordings if r.activity == "walk_poses")
    assert walk.imu.acceleration.shape[1] == 30 and np.isfinite(walk.imu.acceleration).all()
    skel = amass_dataset(amass_root, pool="surface:40", cache_dir="")
    assert len(skel.pool) == 40 and all(n.count(":") == 2 for n in skel.pool.names)
    with pytest.raises(InputError, match="SMPL model"):
        amass_dataset(amass_root, pool="vertices:30", cache_dir="")
    with pytest.raises(InputError, match="surface sites"):  # the mesh has no capsules
        amass_dataset(amass_root, body=smpl_file, pool="surface:40", cache_dir="")
