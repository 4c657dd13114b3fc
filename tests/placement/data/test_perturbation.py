"""Smooth random variations of a recorded motion (placement.data.augment.perturb_motion)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from placement.body.imu import synthesize
from placement.body.motion import Motion
from placement.body.rom import JOINT_LIMITS, joint_angles, within_limits
from placement.body.skeleton import Skeleton
from placement.data.augment import perturb_motion
from placement.data.generator import generate_motion


def _motion(activity="boxing", fps=60.0, duration=3.0, seed=3) -> Motion:
    return generate_motion(
        activity, Skeleton(), np.random.default_rng(seed), duration=duration, fps=fps
    )


def _angles(m: Motion, joint: int, order: str) -> np.ndarray:
    a = Rotation.from_matrix(m.rotations[:, joint].astype(np.float64)).as_euler(order, True)
    return np.unwrap(a, period=360.0, axis=0)


def test_a_variation_changes_what_moves_by_about_its_amplitude_and_keeps_the_rest():
    m = _motion()
    rot = m.rotations.copy()
    rot[:, 20] = np.eye(3)  # a left wrist the recording does not animate
    m = Motion(rot, m.translation, m.fps, subject="s", activity="boxing", source="test")
    p = perturb_motion(m, 8.0, seed=1)
    assert (p.subject, p.activity, p.source) == (m.subject, m.activity, m.source)
    np.testing.assert_array_equal(p.translation, m.translation)
    rel = np.swapaxes(m.rotations, -1, -2) @ p.rotations
    change = np.degrees(Rotation.from_matrix(rel.reshape(-1, 3, 3)).magnitude()).reshape(-1, 24)
    moving = np.ptp(_angles_all(m), axis=0).max(-1) > 1.0
    moving[0] = False
    perturbed = sorted(p.meta["perturbation"]["orders"])
    assert perturbed and set(perturbed) <= set(np.flatnonzero(moving))
    # joints the motion holds still stay still; the moving ones change by degrees, not tens
    assert not moving[20] and 20 not in perturbed
    assert change[:, ~moving & (np.arange(24) > 0)].max() < 1e-3
    typical = change[:, perturbed].mean()
    assert 2.0 < typical < 20.0, typical
    assert change[:, 0].mean() > 1.0  # the root is tilted too
    # the same seed gives the same variation, another seed another
    np.testing.assert_array_equal(perturb_motion(m, 8.0, seed=1).rotations, p.rotations)
    assert np.abs(perturb_motion(m, 8.0, seed=2).rotations - p.rotations).max() > 1e-2
    assert perturb_motion(m, 0.0, root_amplitude=0.0) is m


def _angles_all(m: Motion) -> np.ndarray:
    return np.stack([_angles(m, j, "XYZ") for j in range(24)], 1)


@pytest.mark.parametrize("activity", ["boxing", "kicks", "crawl", "free"])
def test_a_variation_stays_within_the_joint_ranges(activity):
    m = _motion(activity)
    for seed in range(3):
        p = perturb_motion(m, 15.0, seed=seed)
        for j, order in p.meta["perturbation"]["orders"].items():
            if order == "XYZ":
                # the generated motion is within its ranges, so the variation is too
                inside = within_limits(joint_angles(p.rotations), JOINT_LIMITS, tol=0.05)[:, j]
            else:
                before, after = (
                    _angles(m, j, order),
                    _angles(p, j, order),
                )  # near gimbal lock in XYZ: within the recording's angles +- the amplitude
                shift = np.round((after - before) / 360.0) * 360.0
                after = after - shift
                inside = (after >= before.min(0) - 15.05) & (after <= before.max(0) + 15.05)
            assert inside.all(), (activity, seed, j, order)


def test_a_variation_is_twice_differentiable():
    """As the generator's test: sampled twice as fast, the same accelerations and bounded
    jerk (a kink in the offset's velocity would make jerk grow with the rate)."""
    body = Skeleton()
    out = {}
    for fps in (120.0, 240.0):
        p = perturb_motion(_motion("boxing", fps=fps), 10.0, seed=4)
        acc = synthesize(p, body, fps=fps).acceleration
        out[fps] = (acc, np.abs(np.diff(acc, axis=0)).max() * fps)
    (a1, j1), (a2, j2) = out[120.0], out[240.0]
    assert j2 < 1.3 * j1, (j1, j2)
    np.testing.assert_allclose(a2[2:-2:2], a1[1:-1], atol=0.05 * np.abs(a1).max() + 0.1)


@pytest.mark.parametrize(
    "kwargs, word",
    [
        ({"amplitude": -1.0}, "amplitude"),
        ({"period": 0.0}, "period"),
        ({"root_amplitude": float("nan")}, "root_amplitude"),
    ],
)
def test_bad_perturbation_parameters_are_refused(kwargs, word):
    with pytest.raises(ValueError, match=word):
        perturb_motion(_motion(), **kwargs)
