"""The extended generator: free motion, flight, spins, floor work, transitions."""

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from placement.body.rom import JOINT_LIMITS, joint_angles, soft_limit, within_limits
from placement.body.skeleton import Skeleton
from placement.data.extended_activities import (
    EXPLORATION_ACTIVITIES,
    EXTENDED_ACTIVITIES,
    GRAVITY,
    CoordinationModel,
    activity_coordination,
    ballistic_height,
    clip_coordination,
)
from placement.data.generator import _JOINT_RADIUS, generate_motion


def _limited_angles(m) -> np.ndarray:
    """XYZ angles (T, 24, 3) of a motion's local rotations, degrees (root included)."""
    return joint_angles(m.rotations)


def test_joint_angles_invert_the_generators_angles():
    rng = np.random.default_rng(0)
    lo, hi = (
        np.nan_to_num(JOINT_LIMITS[..., 0], nan=-170),
        np.nan_to_num(JOINT_LIMITS[..., 1], nan=170),
    )
    angles = rng.uniform(lo, hi, size=(400, 24, 3))
    angles[:, 0, 1] = rng.uniform(-85, 85, 400)  # the root: scipy's own decomposition
    rot = Rotation.from_euler("XYZ", angles.reshape(-1, 3), degrees=True).as_matrix()
    back = joint_angles(rot.reshape(400, 24, 3, 3))
    np.testing.assert_allclose(back, angles, atol=1e-9)
    # a flexed elbow reads as flexion, not as scipy's (180, -60, 180)
    elbow = np.tile(np.eye(3), (24, 1, 1))
    elbow[18] = Rotation.from_euler("Y", -120, degrees=True).as_matrix()
    np.testing.assert_allclose(joint_angles(elbow)[18], [0, -120, 0], atol=1e-9)


@pytest.mark.parametrize("activity", sorted({**EXTENDED_ACTIVITIES, **EXPLORATION_ACTIVITIES}))
def test_joint_angles_stay_within_the_ranges_of_motion(activity):
    for seed in range(3):
        m = generate_motion(
            activity,
            Skeleton.random(np.random.default_rng(seed)),
            np.random.default_rng(seed),
            duration=5.0,
        )
        inside = within_limits(_limited_angles(m)[:, 1:], JOINT_LIMITS[1:], tol=0.05)
        assert inside.all(), (activity, seed, np.argwhere(~inside)[:3])


def test_soft_limit_is_smooth_identity_inside_and_bounded_outside():
    a = np.linspace(-400, 400, 8001)
    grid = np.zeros((len(a), 24, 3))
    grid[:, 4, 0] = a  # left knee flexion, range (-8, 140)
    out = soft_limit(grid)[:, 4, 0]
    assert out.min() > -8 - 1e-6 and out.max() < 140 + 1e-6
    middle = (a > -8 + 6 * 7.4) & (a < 140 - 6 * 7.4)  # six bend widths (5 % of the range) in
    np.testing.assert_allclose(out[middle], a[middle], atol=1e-3 * 148)
    slope = np.diff(out) / np.diff(a)
    assert (slope >= 0).all() and (slope[middle[1:]] > 0.99).all()  # monotone
    assert np.abs(np.diff(slope)).max() < 0.01  # no kink
    np.testing.assert_array_equal(soft_limit(grid)[:, 0], grid[:, 0])  # the root is free


def test_free_motion_follows_the_coordination_model_but_is_not_periodic():
    model = activity_coordination()
    assert model.components.shape == (12, 69)
    np.testing.assert_allclose(model.components @ model.components.T, np.eye(12), atol=1e-9)
    m = generate_motion("free", Skeleton(), np.random.default_rng(0), duration=8.0)
    x = _limited_angles(m)[:, 1:].reshape(m.n_frames, 69)
    # most of the variance lies in the model's subspace ...
    centred = x - x.mean(0)
    inside = ((centred @ model.components.T) ** 2).sum()
    assert inside / (centred**2).sum() > 0.5
    # ... and the trajectory does not repeat: its autocorrelation never comes back near 1
    z = centred @ model.components[0]
    ac = [np.corrcoef(z[:-lag], z[lag:])[0, 1] for lag in range(60, 240, 10)]
    assert max(ac) < 0.9


def test_coordination_model_fits_any_angles():
    rng = np.random.default_rng(0)
    basis = np.linalg.qr(rng.standard_normal((69, 3)))[0].T
    x = rng.standard_normal((500, 3)) * [5.0, 2.0, 1.0] @ basis + 10.0
    model = CoordinationModel.fit(x.reshape(500, 23, 3), n_components=3)
    np.testing.assert_allclose(np.abs(model.components @ basis.T), np.eye(3), atol=0.05)
    np.testing.assert_allclose(model.scale, [5.0, 2.0, 1.0], rtol=0.1)


def test_weighted_coordination_fit_equals_repeating_frames(tmp_path):
    rng = np.random.default_rng(1)
    x = rng.standard_normal((60, 69)) @ rng.standard_normal((69, 69))
    repeat = np.repeat(np.arange(60), np.where(np.arange(60) < 20, 3, 1))
    weighted = CoordinationModel.fit(x, 5, weights=np.where(np.arange(60) < 20, 3.0, 1.0))
    repeated = CoordinationModel.fit(x[repeat], 5)
    np.testing.assert_allclose(weighted.mean, repeated.mean, atol=1e-9)
    np.testing.assert_allclose(weighted.scale, repeated.scale, rtol=1e-9)
    np.testing.assert_allclose(
        np.abs(weighted.components @ repeated.components.T), np.eye(5), atol=1e-6
    )
    weighted.save(tmp_path / "m.npz")
    back = CoordinationModel.load(tmp_path / "m.npz")
    np.testing.assert_array_equal(back.components, weighted.components)


def test_clip_free_motion_follows_the_shipped_clip_coordination():
    model = clip_coordination()
    assert model.components.shape == (16, 69) and (np.diff(model.scale) <= 0).all()
    np.testing.assert_allclose(model.components @ model.components.T, np.eye(16), atol=1e-9)
    m = generate_motion("free_clips", Skeleton(), np.random.default_rng(0), duration=8.0)
    centred = (x := _limited_angles(m)[:, 1:].reshape(m.n_frames, 69)) - x.mean(0)
    inside = ((centred @ model.components.T) ** 2).sum()
    assert inside / (centred**2).sum() > 0.5
    # the clips' coordination is not the activities': their subspaces differ
    overlap = np.linalg.svd(model.components[:6] @ activity_coordination().components[:6].T)[1]
    assert overlap.min() < 0.9


def test_jump_flight_is_ballistic():
    omega = 2 * np.pi * 1.6
    dt = 1e-4
    phase = np.pi + omega * dt * np.arange(-1, 2)
    h = ballistic_height(phase, omega, k=3.0)  # the jump's push
    accel = (h[0] - 2 * h[1] + h[2]) / dt**2
    # mid-flight: free fall, but for the push's tail exp(-2k) / I0(k)-ish (1 % at k = 3)
    assert accel == pytest.approx(-GRAVITY, rel=0.015)
    assert ballistic_height(np.array([0.0]), omega, k=3.0)[0] == pytest.approx(0.0, abs=1e-12)
    m = generate_motion("jump", Skeleton(), np.random.default_rng(3), duration=4.0)
    assert np.ptp(m.translation[:, 1]) > 0.15  # it leaves the ground


@pytest.mark.parametrize("activity", ["lie", "crawl", "roll", "get_up"])
def test_floor_work_has_non_upright_roots_and_touches_the_floor(activity):
    body = Skeleton()
    m = generate_motion(activity, body, np.random.default_rng(2), duration=5.0)
    glob, joints = body.forward_kinematics(
        torch.from_numpy(m.rotations).double(), torch.from_numpy(m.translation).double()
    )
    up = glob[:, 0, :, 1].numpy()  # the pelvis's own up axis in the world
    tilt = np.degrees(np.arccos(np.clip(up[:, 1], -1, 1)))
    assert tilt.max() > 60, activity  # lying or on all fours at some point
    skin = joints[..., 1].numpy() - body.height * _JOINT_RADIUS
    assert skin.min(1).max() < 0.05 and skin.min() > -0.05, activity  # on, not in, the floor


def test_get_up_goes_from_lying_to_standing():
    body = Skeleton()
    for seed in range(4):
        m = generate_motion("get_up", body, np.random.default_rng(seed), duration=6.0)
        up = Rotation.from_matrix(m.rotations[:, 0].astype(np.float64)).apply([0, 1, 0])[:, 1]
        ends = sorted([up[:30].mean(), up[-30:].mean()])
        assert ends[0] < 0.3 and ends[1] > 0.9, (seed, ends)


def test_spin_turns_fast():
    m = generate_motion("spin", Skeleton(), np.random.default_rng(0), duration=4.0)
    forward = Rotation.from_matrix(m.rotations[:, 0].astype(np.float64)).apply([0, 0, 1])
    heading = np.unwrap(np.arctan2(forward[:, 0], forward[:, 2]))
    rate = np.degrees(np.abs(np.diff(heading))) * m.fps
    assert rate.max() > 400  # degrees per second, a pirouette rather than a walk's turn


def test_transitions_blend_different_activities():
    ms = [
        generate_motion("transitions", Skeleton(), np.random.default_rng(s), duration=8.0)
        for s in range(3)
    ]
    for m in ms:
        x = _limited_angles(m)[:, 1:].reshape(m.n_frames, 69)
        first, last = x[: m.n_frames // 5], x[-m.n_frames // 5 :]
        # the opening and closing activities differ in mean posture
        assert np.abs(first.mean(0) - last.mean(0)).max() > 10


def test_show_draws_an_extended_activity(tmp_path):
    from placement.cli import main

    out = tmp_path / "crawl.png"
    assert main(["show", "crawl", "--out", str(out), "--frames", "3", "--duration", "2"]) == 0
    assert out.read_bytes()[:4] == b"\x89PNG"


def test_exploration_covers_most_of_each_range_of_motion():
    # what sets it apart from the scripted activities: shoulders and hips visit most of their
    # ranges in every degree of freedom within half a minute
    m = generate_motion("explore", Skeleton(), np.random.default_rng(3), duration=30.0)
    angles = _limited_angles(m)
    span = angles.max(0) - angles.min(0)  # (24, 3)
    ranges = JOINT_LIMITS[..., 1] - JOINT_LIMITS[..., 0]
    for joint in (1, 2, 16, 17):  # hips, shoulders
        assert (span[joint] > 0.5 * ranges[joint]).all(), (joint, span[joint], ranges[joint])


def test_activity_sets_join_with_plus():
    from placement.data.synthetic import ACTIVITY_SETS, synthetic_dataset

    assert len(ACTIVITY_SETS["all"]) == 21 and "explore" not in ACTIVITY_SETS["all"]
    assert ACTIVITY_SETS["explore"] == ("explore",) and "free_clips" not in ACTIVITY_SETS["all"]
    ds = synthetic_dataset(n_subjects=1, trials=1, duration=1.0, activities="extended+explore")
    assert sorted(set(ds.activities)) == sorted((*EXTENDED_ACTIVITIES, "explore"))
    with pytest.raises(KeyError, match="joined by"):
        synthetic_dataset(n_subjects=1, activities="all+dance")
