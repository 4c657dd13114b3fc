"""Metric conventions: each choice changes exactly what it says."""

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from placement.conventions import (
    CONVENTIONS,
    MetricConvention,
    convention_errors,
    get_convention,
)
from placement.core.errors import InputError
from placement.metrics import IGNORED_JOINTS, pose_errors


def _poses(n=4, t=8, seed=0):
    rng = np.random.default_rng(seed)
    r = Rotation.from_rotvec(rng.normal(0, 0.4, (n * t * 24, 3))).as_matrix()
    return torch.tensor(r, dtype=torch.float32).reshape(n, t, 24, 3, 3)


def _perturb(true, joints, deg=20.0):
    out = true.clone()
    turn = torch.tensor(Rotation.from_euler("x", deg, degrees=True).as_matrix(), dtype=out.dtype)
    out[..., list(joints), :, :] = out[..., list(joints), :, :] @ turn
    return out


def test_default_is_transpose_and_equals_the_window_mean_on_equal_sequences():
    true = _poses()
    pred = _perturb(true, [1, 5, 16])
    default = convention_errors(pred, true)
    assert default == pytest.approx(pose_errors(pred, true), rel=1e-6)
    assert get_convention("transpose").describe().startswith("metric convention 'transpose'")


def test_sequence_averaging_weighs_every_sequence_the_same():
    true = _poses(n=4)
    pred = true.clone()
    pred[0] = _perturb(true[:1], [1, 2], 30.0)[0]  # only window 0 is wrong
    seqs = np.array(["a", "b", "b", "b"])  # sequence a has one window, b three
    per_seq = convention_errors(pred, true, "transpose", sequences=seqs)
    per_win = convention_errors(pred, true, "per_window", sequences=seqs)
    # window mean: error / 4; sequence mean: (error + 0) / 2
    assert per_seq["sip_err"] == pytest.approx(2 * per_win["sip_err"], rel=0.01)


def test_ignored_joints_identity_versus_truth_fill():
    true = _poses()
    pred = _perturb(true, IGNORED_JOINTS)  # wrong only where the convention ignores
    identity = convention_errors(pred, true, "transpose")
    filled = convention_errors(pred, true, "truth_fill")
    assert identity["ang_err"] == pytest.approx(0.0, abs=0.05)  # ignored in global angles
    assert identity["loc_rot_err"] > 5  # local error still counts every joint
    assert filled["loc_rot_err"] == pytest.approx(0.0, abs=0.05)
    assert filled["pos_err"] == pytest.approx(0.0, abs=0.05)


def test_all_joints_scores_the_root_and_sip_joints_are_configurable():
    true = _poses()
    pred = _perturb(true, [0])  # the root only
    assert convention_errors(pred, true, "transpose")["ang_err"] == pytest.approx(0.0, abs=0.05)
    assert convention_errors(pred, true, "all_joints")["ang_err"] > 5
    knees = MetricConvention("knees", sip_joints=(4, 5))
    wrong_knees = _perturb(true, [4, 5])
    assert convention_errors(wrong_knees, true, knees)["sip_err"] > 5
    assert convention_errors(wrong_knees, true, "transpose")["sip_err"] == pytest.approx(
        0.0, abs=0.05
    )


def test_bad_conventions_are_refused():
    with pytest.raises(InputError, match="transpose"):
        get_convention("dip-ish")
    with pytest.raises(InputError, match="average"):
        MetricConvention("x", average="frame")
    with pytest.raises(InputError, match="one label per window"):
        convention_errors(_poses(), _poses(), sequences=["a"])
    assert set(CONVENTIONS) >= {"transpose", "pip", "truth_fill", "all_joints", "per_window"}
