import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from placement.body.imu import synthesize
from placement.body.skeleton import Skeleton
from placement.data.activities import ACTIVITIES
from placement.data.generator import ALL_ACTIVITIES, generate_motion

# Generous anatomical limits on the local rotation angle of each joint, degrees.
MAX_ANGLE = {
    "left_knee": 150,
    "right_knee": 150,
    "left_hip": 130,
    "right_hip": 130,
    "left_elbow": 150,
    "right_elbow": 150,
}
DEFAULT_MAX = 100  # spine, neck, head, collars, wrists, ankles, feet, hands
SHOULDER_MAX = 180


@pytest.fixture(scope="module")
def motions():
    rng = np.random.default_rng(3)
    body = Skeleton.random(rng)
    return body, {a: generate_motion(a, body, rng, duration=4.0) for a in ACTIVITIES}


def test_at_least_ten_activities():
    assert len(ACTIVITIES) >= 10


def test_deterministic_from_seed():
    a = generate_motion("boxing", Skeleton(), np.random.default_rng(5))
    b = generate_motion("boxing", Skeleton(), np.random.default_rng(5))
    c = generate_motion("boxing", Skeleton(), np.random.default_rng(6))
    np.testing.assert_array_equal(a.rotations, b.rotations)
    assert not np.allclose(a.rotations, c.rotations)


def test_joint_angles_within_human_ranges(motions):
    from placement.core.sites import JOINT_NAMES

    _, ms = motions
    for act, m in ms.items():
        angles = np.degrees(
            np.linalg.norm(
                Rotation.from_matrix(m.rotations[:, 1:].reshape(-1, 3, 3)).as_rotvec(), axis=-1
            )
        ).reshape(m.n_frames, 23)
        for j, name in enumerate(JOINT_NAMES[1:]):
            limit = SHOULDER_MAX if "shoulder" in name else MAX_ANGLE.get(name, DEFAULT_MAX)
            assert angles[:, j].max() < limit, (act, name, angles[:, j].max())


def test_every_joint_moves_independently(motions):
    """No joint's rotation is a fixed (linear) function of another's.

    Antiphase limbs in gait correlate strongly by design; the independent smooth variation
    keeps every pair below 0.998 (a fixed function would give 1.0).
    """
    _, ms = motions
    for act, m in ms.items():
        vec = Rotation.from_matrix(m.rotations[:, 1:].reshape(-1, 3, 3)).as_rotvec()
        vec = vec.reshape(m.n_frames, 23 * 3)
        assert (vec.std(0) > 1e-3).all(), act
        corr = np.corrcoef(vec.T)
        for j in range(23):  # channels of one joint are coupled by the rotation itself
            corr[3 * j : 3 * j + 3, 3 * j : 3 * j + 3] = 0
        assert np.abs(corr).max() < 0.998, act


def test_smooth_and_physical_accelerations(motions):
    body, ms = motions
    for act, m in ms.items():
        acc = synthesize(m, body).acceleration
        assert np.isfinite(acc).all()
        # limbs of vigorous movements reach tens of m/s^2, never hundreds
        assert np.abs(acc).max() < 150, (act, np.abs(acc).max())


@pytest.mark.parametrize("activity", sorted(ALL_ACTIVITIES))
def test_motion_is_twice_differentiable(activity):
    """Sampled twice as fast, a C2 motion gives the same accelerations and bounded jerk;
    a kink in velocity or a jump in acceleration would make jerk grow with the rate."""
    body = Skeleton()
    out = {}
    for fps in (120.0, 240.0):
        m = generate_motion(activity, body, np.random.default_rng(11), duration=3.0, fps=fps)
        acc = synthesize(m, body, fps=fps).acceleration
        out[fps] = (acc, np.abs(np.diff(acc, axis=0)).max() * fps)
    (a1, j1), (a2, j2) = out[120.0], out[240.0]
    assert j2 < 1.3 * j1, (activity, j1, j2)
    np.testing.assert_allclose(a2[2:-2:2], a1[1:-1], atol=0.05 * np.abs(a1).max() + 0.1)


def test_feet_stay_on_the_ground_and_walkers_travel(motions):
    body, ms = motions
    for act, m in ms.items():
        _, joints = body.forward_kinematics(
            torch.tensor(m.rotations).double(), torch.tensor(m.translation).double()
        )
        lowest = joints[:, [7, 8, 10, 11], 1].min(1).values.numpy()
        assert lowest.min() > -0.05 and lowest.max() < 0.25, act
    travel = {
        a: np.linalg.norm(m.translation[-1, [0, 2]] - m.translation[0, [0, 2]])
        for a, m in ms.items()
    }
    assert travel["walk"] > 2.0 and travel["jog"] > 4.0
    assert travel["squat"] < 0.05 and travel["waving"] < 0.05


def test_squat_lowers_the_pelvis(motions):
    _, ms = motions
    y = ms["squat"].translation[:, 1]
    assert y.max() - y.min() > 0.25


def test_unknown_activity():
    with pytest.raises(KeyError, match="walk"):
        generate_motion("moonwalk", Skeleton(), np.random.default_rng(0))
