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
from placement.metrics import IGNORED_JOINTS, SIP_JOINTS, per_window_errors, pose_errors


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


def _reference_transpose(pred: np.ndarray, true: np.ndarray, seqs, fps: float) -> dict:
    """TransPose's and PIP's evaluator, written from their papers' definitions with numpy and
    scipy (no library code): the ignored joints' local rotations set to identity in both;
    global rotations and joint positions by forward kinematics of the skeleton; SIP (hips and
    shoulders) and angular error as the geodesic angle of the global rotations (Rodrigues,
    ``Rotation.magnitude``), positional error in cm, jitter as the norm of the third
    difference of the predicted joint positions times fps^3 in 10^2 m/s^3; every metric
    averaged over a sequence's frames, then over sequences."""
    from placement.body.skeleton import Skeleton
    from placement.core.sites import PARENTS

    offsets = Skeleton().bone_offsets()

    def fk(local):  # (T, 24, 3, 3) -> global rotations, positions
        g = np.empty_like(local)
        p = np.zeros(local.shape[:2] + (3,))
        for j in range(24):
            if j == 0:
                g[:, 0] = local[:, 0]
            else:
                g[:, j] = g[:, PARENTS[j]] @ local[:, j]
                p[:, j] = p[:, PARENTS[j]] + g[:, PARENTS[j]] @ offsets[j]
        return g, p

    def angle(a, b):  # degrees, (..., 3, 3)
        rel = np.swapaxes(a, -1, -2) @ b
        return np.degrees(Rotation.from_matrix(rel.reshape(-1, 3, 3)).magnitude()).reshape(
            rel.shape[:-2]
        )

    per_seq: dict[str, dict[str, list]] = {}
    for i, s in enumerate(seqs):
        pf, tf = pred[i].copy(), true[i].copy()
        pf[:, list(IGNORED_JOINTS)] = np.eye(3)
        tf[:, list(IGNORED_JOINTS)] = np.eye(3)
        (gp, pp), (gt, pt) = fk(pf), fk(tf)
        ang = angle(gp, gt)  # (T, 24)
        jerk = pp[3:] - 3 * pp[2:-1] + 3 * pp[1:-2] - pp[:-3]
        row = {
            "sip_err": ang[:, list(SIP_JOINTS)].mean(1),
            "ang_err": ang.mean(1),
            "pos_err": np.linalg.norm(pp - pt, axis=-1).mean(1) * 100.0,
            "jitter": np.linalg.norm(jerk, axis=-1).mean(1) * fps**3 / 100.0,
        }
        for k, v in row.items():
            per_seq.setdefault(s, {}).setdefault(k, []).append(v)
    return {k: float(np.mean([np.concatenate(d[k]).mean() for d in per_seq.values()]))
            for k in ("sip_err", "ang_err", "pos_err", "jitter")}  # fmt: skip


@pytest.mark.parametrize("preset", ["transpose", "pip"])
def test_each_preset_reproduces_its_reference_evaluators_definitions(preset):
    """On random poses in sequences of unequal length (windows of 16 frames, 4.5 degree
    perturbations): SIP, angular, positional error and jitter equal the published
    definitions to 1e-6 relative, jitter included on the identity-filled prediction."""
    rng = np.random.default_rng(3)
    true = Rotation.random(6 * 16 * 24, random_state=4).as_matrix().reshape(6, 16, 24, 3, 3)
    noise = Rotation.from_rotvec(rng.normal(0, np.radians(4.5), (6 * 16 * 24, 3))).as_matrix()
    pred = true @ noise.reshape(6, 16, 24, 3, 3)
    seqs = np.array(["a", "a", "a", "b", "c", "c"])
    got = convention_errors(torch.as_tensor(pred, dtype=torch.float32),
                            torch.as_tensor(true, dtype=torch.float32), preset,
                            sequences=seqs, fps=60.0)  # fmt: skip
    ref = _reference_transpose(pred.astype(np.float32).astype(np.float64),
                               true.astype(np.float32).astype(np.float64), seqs, 60.0)  # fmt: skip
    for metric, value in ref.items():
        assert got[metric] == pytest.approx(value, rel=1e-6), metric


def test_identical_rotations_score_zero_and_a_hundredth_of_a_degree_scores_it():
    true = Rotation.random(2 * 8 * 24, random_state=1).as_matrix().reshape(2, 8, 24, 3, 3)
    turn = Rotation.from_rotvec([0.0, 0.0, np.radians(0.01)]).as_matrix()
    for dtype in (torch.float32, torch.float64):
        t = torch.as_tensor(true, dtype=dtype)
        same = per_window_errors(t, t)
        for metric in ("loc_rot_err", "global_rot_err", "sip_err", "ang_err"):
            assert same[metric].abs().max() == 0.0, (metric, dtype)
        small = per_window_errors(t @ torch.as_tensor(turn, dtype=dtype), t)
        assert small["loc_rot_err"].numpy() == pytest.approx(0.01, abs=1e-4), dtype
