"""The low-pass of captured motion (placement.body.filtering) and its policy in file sources."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from placement.body.filtering import (
    capture_noise,
    continuous_quaternions,
    high_frequency_share,
    lowpass,
)
from placement.body.imu import synthesize
from placement.body.motion import Motion
from placement.body.skeleton import Skeleton
from placement.core.errors import InputError
from placement.data.augment import jittered
from placement.data.generator import generate_motion


@pytest.fixture(scope="module")
def walk120():
    return generate_motion("walk", Skeleton(), np.random.default_rng(3), duration=3.0, fps=120)


def test_the_low_pass_keeps_slow_motion_and_removes_fast_motion():
    fps, t = 120.0, 600
    time = np.arange(t) / fps
    slow, fast = np.sin(2 * np.pi * 1.0 * time), 0.1 * np.sin(2 * np.pi * 30.0 * time)
    rotvec = np.zeros((t, 24, 3))
    rotvec[:, 5, 0] = 0.5 * slow + fast  # a knee swinging, with a 30 Hz tremor
    rot = Rotation.from_rotvec(rotvec.reshape(-1, 3)).as_matrix().reshape(t, 24, 3, 3)
    trans = np.stack([slow + fast, np.zeros(t), np.zeros(t)], 1)
    out = lowpass(Motion(rot, trans, fps), 10.0)
    mid = slice(60, -60)  # away from the ends' transients
    np.testing.assert_allclose(out.translation[mid, 0], slow[mid], atol=2e-3)
    angle = Rotation.from_matrix(out.rotations[:, 5]).as_rotvec()[:, 0]
    np.testing.assert_allclose(angle[mid], 0.5 * slow[mid], atol=2e-3)
    assert out.meta["lowpass_hz"] == 10.0 and out.n_frames == t and out.fps == fps
    # at or above Nyquist there is nothing to remove
    assert lowpass(Motion(rot, trans, 15.0), 10.0).meta.get("lowpass_hz") is None
    with pytest.raises(ValueError, match="cutoff_hz"):
        lowpass(Motion(rot, trans, fps), 0.0)


def test_quaternions_are_made_continuous_in_sign():
    angles = np.linspace(0, 4 * np.pi, 200)  # two full turns: as_quat's sign flips on the way
    rot = Rotation.from_rotvec(np.outer(angles, [0, 1.0, 0])).as_matrix()[:, None]
    q = continuous_quaternions(rot)
    assert (np.einsum("tjc,tjc->tj", q[1:], q[:-1]) > 0).all()
    assert np.allclose(Rotation.from_quat(q[:, 0]).as_matrix(), rot[:, 0], atol=1e-6)


def test_the_share_above_a_cutoff_tells_jitter_from_movement(walk120):
    rng = np.random.default_rng(0)
    white = rng.normal(size=(1200, 2, 3))
    assert high_frequency_share(white, 100.0, 10.0) == pytest.approx(0.8, abs=0.03)
    assert high_frequency_share(np.zeros((50, 1, 3)), 60.0, 10.0) == 0.0
    body = Skeleton()
    assert capture_noise(walk120, body) < 0.05
    assert capture_noise(jittered(walk120, 0.15, 0.5, 1), body) > 0.8


def test_a_noisy_capture_is_low_passed_by_default_and_said(walk120, tmp_path):
    pytest.importorskip("bvhio", reason="needs the mocap extra")
    from placement.data.bvh import bvh_dataset
    from tests.placement.data.test_bvh_source import HIPS_STYLE, _names, write_rig

    truth = synthesize(walk120, Skeleton())
    noisy = write_rig(tmp_path / "walk.bvh", jittered(walk120, 0.15, 0.5, 2),
                      _names(HIPS_STYLE), apose=False, units="m", facing=0.0)  # fmt: skip
    clean = write_rig(tmp_path / "clean.bvh", walk120, _names(HIPS_STYLE), apose=False,
                      units="m", facing=0.0)  # fmt: skip

    def rms(ds):
        err = ds.recordings[0].imu.acceleration - truth.acceleration
        return float(np.sqrt(np.mean(err**2)))

    auto, raw = bvh_dataset(noisy), bvh_dataset(noisy, lowpass_hz=None)
    assert auto.notes == ["low-passed at 10 Hz: walk"]
    assert raw.notes[0].startswith("noisy for its frame rate") and "lowpass_hz = 10" in raw.notes[0]
    assert rms(auto) < 0.25 * rms(raw), (rms(auto), rms(raw))
    untouched = bvh_dataset(clean)
    assert untouched.notes == [] and rms(untouched) < 0.05
    assert bvh_dataset(clean, lowpass_hz=6).notes == ["low-passed at 6 Hz: clean"]
    assert bvh_dataset(clean, lowpass_hz="none").notes == []
    for bad in (0, -3, "often", True):
        with pytest.raises(InputError, match="lowpass_hz"):
            bvh_dataset(clean, lowpass_hz=bad)
