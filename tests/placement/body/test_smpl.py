"""SMPL bodies: safe loading (chumpy and plain pickles, npz), subset skinning against smplx."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from placement.body.smpl import VERTEX_SETS, SMPLBody, load_smpl_model, smplx_model
from placement.cli import main
from placement.core.errors import InputError
from placement.core.safe_pickle import safe_load, safe_loads
from placement.core.sites import SMPL_SITES, Site, SitePool
from tests.helpers import make_smpl_arrays, write_chumpy_pickle


@pytest.fixture(scope="module")
def smpl_files(tmp_path_factory):
    root = tmp_path_factory.mktemp("smpl")
    arrays = make_smpl_arrays()
    write_chumpy_pickle(arrays, root / "SMPL_NEUTRAL.pkl")
    with open(root / "plain.pkl", "wb") as f:
        pickle.dump(arrays, f, protocol=4)
    np.savez(root / "model.npz", **arrays)
    return root, arrays


def test_malicious_pickle_is_refused_and_runs_nothing(tmp_path):
    marker = tmp_path / "pwned"

    class Evil:
        def __reduce__(self):
            import os

            return (os.system, (f"touch {marker}",))

    payload = pickle.dumps({"v_template": Evil()})
    with pytest.raises(pickle.UnpicklingError, match="refusing to load global"):
        safe_loads(payload)
    assert not marker.exists()
    (tmp_path / "SMPL_NEUTRAL.pkl").write_bytes(payload)
    with pytest.raises(pickle.UnpicklingError):
        load_smpl_model(tmp_path)
    assert not marker.exists()


def test_other_foreign_globals_are_refused():
    import collections

    with pytest.raises(pickle.UnpicklingError, match="collections.OrderedDict"):
        safe_loads(pickle.dumps(collections.OrderedDict(a=1)))


@pytest.mark.parametrize("name", ["SMPL_NEUTRAL.pkl", "plain.pkl", "model.npz"])
def test_every_model_format_loads_the_same_arrays(name, smpl_files):
    root, arrays = smpl_files
    loaded = load_smpl_model(root / name)
    for key, value in arrays.items():
        np.testing.assert_allclose(loaded[key], value, rtol=1e-6)
    assert isinstance(loaded["J_regressor"], np.ndarray)  # sparse became dense


def test_chumpy_pickle_holds_chumpy_objects(smpl_files):
    root, _ = smpl_files
    raw = (root / "SMPL_NEUTRAL.pkl").read_bytes()
    assert b"chumpy.ch" in raw and b"csc_matrix" in raw
    assert isinstance(safe_load(root / "SMPL_NEUTRAL.pkl")["shapedirs"], np.ndarray)


def test_convert_smpl_writes_a_plain_npz(smpl_files, tmp_path, capsys):
    root, arrays = smpl_files
    out = tmp_path / "SMPL_NEUTRAL.npz"
    assert main(["convert-smpl", str(root / "SMPL_NEUTRAL.pkl"), str(out)]) == 0
    with np.load(out, allow_pickle=False) as z:
        np.testing.assert_allclose(z["weights"], arrays["weights"])
    assert "wrote" in capsys.readouterr().out


def test_missing_model_says_where_to_get_it(tmp_path):
    with pytest.raises(FileNotFoundError) as err:
        load_smpl_model(tmp_path / "nowhere")
    msg = str(err.value)
    assert "smpl.is.tue.mpg.de" in msg and "registration" in msg and str(tmp_path) in msg


def test_bad_model_file_is_named(tmp_path):
    np.savez(tmp_path / "SMPL_NEUTRAL.npz", v_template=np.zeros((10, 3)))
    with pytest.raises(ValueError, match="missing"):
        load_smpl_model(tmp_path)


@pytest.mark.parametrize("vertices", ["max_weight", "transpose", "dip", "imuposer"])
def test_subset_skinning_equals_the_full_smplx_mesh(vertices, smpl_files):
    _, arrays = smpl_files
    rng = np.random.default_rng(3)
    betas = rng.normal(size=10)
    body = SMPLBody(arrays, betas, vertices=vertices)
    t = 6
    rot = torch.tensor(Rotation.random(t * 24, random_state=4).as_matrix().reshape(t, 24, 3, 3))
    trans = torch.tensor(rng.normal(size=(t, 3)))
    full = smplx_model(arrays)(
        betas=torch.tensor(betas)[None].expand(t, 10),
        global_orient=rot[:, :1],
        body_pose=rot[:, 1:],
        transl=trans,
        pose2rot=False,
    )
    idx = [body.mount_vertex(s) for s in SMPL_SITES]
    torch.testing.assert_close(body.mount_points(rot, trans, SMPL_SITES), full.vertices[:, idx])
    glob, joints = body.forward_kinematics(rot, trans)
    torch.testing.assert_close(joints, full.joints[:, :24])
    if vertices != "max_weight":
        for joint, vertex in VERTEX_SETS[vertices].items():
            assert idx[joint] == vertex


def test_paper_mounting_vertex_is_the_largest_skinning_weight(smpl_files):
    _, arrays = smpl_files
    body = SMPLBody(arrays)
    for s in SMPL_SITES:
        assert body.mount_vertex(s) == int(np.argmax(arrays["weights"][:, s.joint]))
    own = SitePool([Site("watch", 20, vertex=123)])
    assert body.mount_vertex(own[0]) == 123


def test_betas_change_the_body(smpl_files):
    _, arrays = smpl_files
    rot = torch.eye(3, dtype=torch.float64).expand(1, 24, 3, 3)
    zero = torch.zeros(1, 3, dtype=torch.float64)
    a = SMPLBody(arrays).mount_points(rot, zero, SMPL_SITES)
    b = SMPLBody(arrays, np.full(10, 2.0)).mount_points(rot, zero, SMPL_SITES)
    assert (a - b).abs().max() > 1e-3
    assert SMPLBody(arrays).fingerprint != SMPLBody(arrays, np.full(10, 2.0)).fingerprint


def test_unknown_vertex_set_and_bad_ids(smpl_files):
    _, arrays = smpl_files
    with pytest.raises(KeyError, match="transpose"):
        SMPLBody(arrays, vertices="xsens")
    with pytest.raises(ValueError, match="outside"):
        SMPLBody(arrays, vertices={4: 99999})


def test_vertex_pools_spread_over_the_mesh_and_skin_like_smplx(smpl_files):
    _, arrays = smpl_files
    body = SMPLBody(arrays)
    pool = body.surface_pool(60)
    assert len(pool) == 60 and len({s.vertex for s in pool}) == 60
    weights = arrays["weights"]
    for s in pool:  # grouped by the dominant skinning weight, named by its region
        assert s.joint == int(np.argmax(weights[s.vertex]))
        assert s.name.endswith(f":v{s.vertex}")
    # spread: the sampled vertices are farther apart than the same number taken in a row
    v = body._v_shaped.numpy()
    picked = v[[s.vertex for s in pool]]
    spacing = np.min(np.linalg.norm(picked[:, None] - picked[None], axis=-1) + np.eye(60) * 9, 1)
    in_row = v[:60]
    row = np.min(np.linalg.norm(in_row[:, None] - in_row[None], axis=-1) + np.eye(60) * 9, 1)
    assert spacing.mean() > 2 * row.mean()
    t = 3
    rot = torch.tensor(Rotation.random(t * 24, random_state=5).as_matrix().reshape(t, 24, 3, 3))
    full = smplx_model(arrays)(
        betas=torch.zeros(t, 10, dtype=torch.float64), global_orient=rot[:, :1],
        body_pose=rot[:, 1:],
        transl=torch.zeros(t, 3, dtype=torch.float64), pose2rot=False,
    )  # fmt: skip
    got = body.mount_points(rot, torch.zeros(t, 3, dtype=torch.float64), pool)
    torch.testing.assert_close(got, full.vertices[:, [s.vertex for s in pool]])
    with pytest.raises(InputError, match="vertex pool"):
        body.surface_pool(0)
