import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from placement.body.imu import imu_features
from placement.data.datasets import from_arrays
from placement.data.synthetic import synthetic_dataset


def test_synthetic_dataset_labels_and_determinism(tiny_dataset):
    assert len(tiny_dataset) == 5 * 4
    assert tiny_dataset.activities == sorted(["walk", "squat", "waving", "kicks"])
    again = synthetic_dataset(
        n_subjects=5,
        trials=1,
        duration=3.0,
        activities=["walk", "squat", "waving", "kicks"],
        seed=0,
    )
    np.testing.assert_array_equal(
        again.recordings[3].imu.acceleration, tiny_dataset.recordings[3].imu.acceleration
    )


def test_split_is_by_subject(tiny_dataset):
    tr, va, te = tiny_dataset.split(val=0.2, test=0.2, seed=1)
    s_tr, s_va, s_te = set(tr.subjects), set(va.subjects), set(te.subjects)
    assert s_tr and s_va and s_te
    assert not (s_tr & s_va or s_tr & s_te or s_va & s_te)
    assert s_tr | s_va | s_te == set(tiny_dataset.subjects)


def test_too_few_subjects_to_split(tiny_dataset):
    with pytest.raises(ValueError, match="subjects"):
        tiny_dataset.subset(subjects=["s00", "s01"]).split()


def test_windows_shapes_and_stride(tiny_dataset):
    w = tiny_dataset.windows(length=60, stride=30)
    per_rec = (180 - 60) // 30 + 1
    assert w.x.shape == (len(tiny_dataset) * per_rec, 60, 24, 12)
    assert w.y.shape == (len(w), 60, 24, 3, 3)
    assert w.flat.shape == (len(w), 60, 288)
    assert set(w.activities) == set(tiny_dataset.activities)
    walk = w.where(activity="walk")
    assert len(walk) == 5 * per_rec and (walk.activities == "walk").all()


def test_features_layout_and_root_relative():
    rng = np.random.default_rng(0)
    from scipy.spatial.transform import Rotation

    ori = Rotation.random(2 * 3, random_state=1).as_matrix().reshape(2, 3, 3, 3)
    acc = rng.normal(size=(2, 3, 3))
    g = imu_features(ori, acc)
    assert g.shape == (2, 3, 12)
    np.testing.assert_allclose(g[..., :9].numpy(), ori.reshape(2, 3, 9), atol=1e-6)
    np.testing.assert_allclose(g[..., 9:].numpy(), acc / 30, atol=1e-6)
    r = imu_features(ori, acc, normalization="root_relative", root=0)
    r_inv = ori[:, 0].transpose(0, 2, 1)
    np.testing.assert_allclose(r[:, 1, :9].numpy().reshape(2, 3, 3), r_inv @ ori[:, 1], atol=1e-5)
    leaf = np.einsum("bij,bj->bi", r_inv, acc[:, 2] - acc[:, 0]) / 30
    np.testing.assert_allclose(r[:, 2, 9:].numpy(), leaf, atol=1e-5)
    np.testing.assert_allclose(r[:, 0, :9].numpy(), ori[:, 0].reshape(2, 9), atol=1e-6)
    with pytest.raises(ValueError, match="pelvis"):
        imu_features(ori, acc, normalization="root_relative")
    with pytest.raises(ValueError, match="unknown normalization"):
        imu_features(ori, acc, normalization="local")


def _arrays(n=4, t=40, s=3):
    rng = np.random.default_rng(0)
    poses = np.tile(np.eye(3, dtype=np.float32), (n, t, 24, 1, 1))
    imu = rng.normal(size=(n, t, s, 12)).astype(np.float32)
    ori = Rotation.random(n * t * s, random_state=0).as_matrix().reshape(n, t, s, 9)
    imu[..., :9] = ori  # orientations must be rotations
    return poses, imu


def test_from_arrays_both_layouts():
    poses, imu = _arrays()
    a = from_arrays(poses, ["pelvis", "head", "left_wrist"], imu=imu)
    b = from_arrays(
        poses,
        ["pelvis", "head", "left_wrist"],
        orientation=imu[..., :9].reshape(4, 40, 3, 3, 3),
        acceleration=imu[..., 9:],
    )
    assert a.pool.joints == (0, 15, 20)
    np.testing.assert_array_equal(
        a.recordings[1].imu.acceleration, b.recordings[1].imu.acceleration
    )
    w = a.windows(20, 20)
    assert w.x.shape == (8, 20, 3, 12)
    torch.testing.assert_close(w.x[0, :, :, 9:], torch.from_numpy(imu[0, :20, :, 9:]) / 30)


def test_from_arrays_errors():
    poses, imu = _arrays()
    with pytest.raises(ValueError, match="2 site names were given for 3 sensors"):
        from_arrays(poses, ["pelvis", "head"], imu=imu)
    with pytest.raises(ValueError, match=r"\(N, T, S, 12\)"):
        from_arrays(poses, ["pelvis", "head", "left_wrist"], imu=imu[..., :11])
    with pytest.raises(ValueError, match="poses must be"):
        from_arrays(poses[..., :2, :], ["pelvis", "head", "left_wrist"], imu=imu)
    bad = imu.copy()
    bad[0, 3, 1, 2] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        from_arrays(poses, ["pelvis", "head", "left_wrist"], imu=bad)
    with pytest.raises(KeyError, match="unknown site"):
        from_arrays(poses, ["pelvis", "head", "left_wirst"], imu=imu)
    custom = from_arrays(poses, ["belt", "cap", "watch"], imu=imu, joints=[0, 15, 20])
    assert custom.pool.names == ("belt", "cap", "watch")
