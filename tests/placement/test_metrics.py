import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from placement.body.rotations import angle_between, rotation_6d_to_matrix
from placement.metrics import METRICS, SIP_JOINTS, per_window_errors, pose_errors


def _identity(b=2, t=8):
    return torch.eye(3).expand(b, t, 24, 3, 3).clone()


def _rot(deg, axis=(1, 0, 0)):
    return torch.tensor(
        Rotation.from_rotvec(np.radians(deg) * np.array(axis)).as_matrix(), dtype=torch.float32
    )


def test_identical_poses_have_zero_error():
    e = pose_errors(_identity(), _identity())
    assert set(e) == set(METRICS)
    for k in ("mse", "loc_rot_err", "global_rot_err", "sip_err", "ang_err", "pos_err", "jitter"):
        assert e[k] == pytest.approx(0.0, abs=1e-3), k


def test_thirty_degree_error_on_every_joint_reads_thirty():
    pred = _identity()
    pred[:] = _rot(30, (0, 0, 1))
    e = pose_errors(pred, _identity())
    assert e["loc_rot_err"] == pytest.approx(30.0, abs=1e-3)


def test_single_joint_error_is_averaged_over_24():
    pred = _identity()
    pred[:, :, 16] = _rot(30, (0, 0, 1))  # left shoulder, lowers the T-pose arm
    e = pose_errors(pred, _identity())
    assert e["loc_rot_err"] == pytest.approx(30 / 24, abs=1e-3)
    # global error reaches the shoulder and its 3 descendants (elbow, wrist, hand): 4 of 24
    assert e["global_rot_err"] == pytest.approx(30 * 4 / 24, abs=1e-3)
    # SIP covers the shoulder; the wrist and hand are ignored (identity locally) but their
    # global rotations still inherit the shoulder's: 4 of 24 for ang_err as well
    assert e["sip_err"] == pytest.approx(30 / len(SIP_JOINTS), abs=1e-3)
    assert e["ang_err"] == pytest.approx(30 * 4 / 24, abs=1e-3)
    assert e["pos_err"] > 0


def test_ignored_joints_do_not_count():
    pred = _identity()
    pred[:, :, [0, 7, 20]] = _rot(45, (0, 1, 0))  # root, ankle, wrist
    e = pose_errors(pred, _identity())
    assert e["loc_rot_err"] == pytest.approx(45 * 3 / 24, abs=1e-3)
    assert e["global_rot_err"] > 40  # the root moves every joint globally
    assert e["sip_err"] == pytest.approx(0, abs=1e-3)
    assert e["ang_err"] == pytest.approx(0, abs=1e-3)
    assert e["pos_err"] == pytest.approx(0, abs=1e-4)


def test_position_error_in_cm_for_a_known_case():
    """A 90° knee error swings the lower leg: ankle and foot positions move by known amounts."""
    from placement.body.skeleton import Skeleton

    body = Skeleton()
    pred = _identity(1, 4)
    pred[:, :, 4] = _rot(90)
    e = pose_errors(pred, _identity(1, 4), body=body)
    rest = body.rest_joints()
    shank = np.linalg.norm(rest[7] - rest[4])
    # ankle moves along a quarter circle chord; the foot (ignored locally) rigidly follows
    ankle = shank * math.sqrt(2)
    foot_vec = rest[10] - rest[4]
    foot_rot = Rotation.from_rotvec([math.pi / 2, 0, 0]).apply(foot_vec)
    foot = np.linalg.norm(foot_rot - foot_vec)
    assert e["pos_err"] == pytest.approx((ankle + foot) / 24 * 100, rel=1e-4)


def test_jitter_zero_when_still_and_large_when_shaking():
    t = 20
    still = _identity(1, t)
    still[0, :, 18] = _rot(40, (0, 0, 1))
    assert pose_errors(still, still)["jitter"] == pytest.approx(0.0, abs=1e-4)
    smooth = _identity(1, t)
    for i in range(t):
        smooth[0, i, 18] = _rot(i * 0.5, (0, 0, 1))  # 30 deg/s at 60 Hz
    shaky = _identity(1, t)
    shaky[0, ::2, 18] = _rot(5, (0, 0, 1))
    j_smooth, j_shaky = pose_errors(smooth, smooth)["jitter"], pose_errors(shaky, shaky)["jitter"]
    assert j_shaky > 1.0 and j_smooth < 0.01 * j_shaky


def test_per_window_then_mean():
    pred = _identity(2, 6)
    pred[0] = _rot(20)
    w = per_window_errors(pred, _identity(2, 6))
    assert w["loc_rot_err"].shape == (2,)
    assert float(w["loc_rot_err"][0]) == pytest.approx(20, abs=1e-3)
    assert float(w["loc_rot_err"][1]) == pytest.approx(0, abs=1e-3)


def test_shape_errors():
    with pytest.raises(ValueError, match=r"\(B, T, 24, 3, 3\)"):
        pose_errors(torch.zeros(2, 5, 23, 3, 3), torch.zeros(2, 5, 23, 3, 3))


@settings(max_examples=30, deadline=None)
@given(
    st.lists(st.floats(-5, 5), min_size=6, max_size=6).filter(
        lambda v: np.linalg.norm(v[:3]) > 0.1 and np.linalg.norm(np.cross(v[:3], v[3:])) > 0.1
    )
)
def test_6d_to_matrix_is_a_rotation(v):
    r = rotation_6d_to_matrix(torch.tensor([v], dtype=torch.float64))[0]
    assert torch.allclose(r.T @ r, torch.eye(3, dtype=torch.float64), atol=1e-9)
    assert torch.det(r) == pytest.approx(1.0)
    assert float(angle_between(r, r)) == pytest.approx(0.0, abs=1e-6)
