"""The DeepMimic mocap clips shipped with pybullet (the `mocap` extra)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

pytest.importorskip("pybullet_data", reason="install the mocap extra: pip install -e '.[mocap]'")

from placement.cli import main  # noqa: E402
from placement.data.deepmimic import clip_names, deepmimic_dataset, deepmimic_motions  # noqa: E402
from tests.helpers import TINY_MODEL_ARGS  # noqa: E402


def test_all_fifteen_clips_load_as_valid_motions():
    names = clip_names()
    assert len(names) == 15 and {"walk", "run", "cartwheel", "backflip"} <= set(names)
    motions = deepmimic_motions()
    total = sum(m.duration for m in motions)
    assert 30 < total < 36  # about 34 s of source motion, resampled to 60 Hz
    assert all(m.fps == 60 and m.source == "deepmimic" for m in motions)


def test_retargeted_walk_looks_like_walking():
    walk = deepmimic_motions(["walk"])[0]
    travel = walk.translation[-1] - walk.translation[0]
    assert travel[2] > 0.8 and abs(travel[0]) < 0.3  # forward is SMPL +z
    knee = np.degrees(
        np.linalg.norm(
            Rotation.from_matrix(walk.rotations[:, [4, 5]].reshape(-1, 3, 3)).as_rotvec(), axis=-1
        )
    ).reshape(-1, 2)
    assert knee.max() > 40  # the knees bend in swing...
    # ... and the legs alternate: left and right knee flexion are out of phase
    assert np.corrcoef(knee[:, 0], knee[:, 1])[0, 1] < 0
    # arms hang down (retargeted from DeepMimic's rest), not in SMPL's T-pose
    import torch

    from placement.body.skeleton import Skeleton

    _, joints = Skeleton().forward_kinematics(
        torch.tensor(walk.rotations).double(), torch.tensor(walk.translation)
    )
    assert (joints[:, 20, 1] < joints[:, 16, 1] - 0.3).all()  # wrists well below shoulders


@pytest.mark.slow
def test_clips_as_a_dataset_and_from_the_cli(tmp_path):
    ds = deepmimic_dataset(["walk", "run", "jump"])
    assert len(ds) == 3 and ds.activities == ["jump", "run", "walk"]
    out = tmp_path / "walk.png"
    assert main(["show", "--clip", "walk", "--out", str(out), "--frames", "4"]) == 0
    assert out.read_bytes()[:4] == b"\x89PNG"
    varied = tmp_path / "walk-varied.png"
    assert (
        main(
            [
                "show",
                "--clip",
                "walk",
                "--perturb-degrees",
                "10",
                "--out",
                str(varied),
                "--frames",
                "4",
            ]
        )
        == 0
    )
    assert varied.read_bytes()[:4] == b"\x89PNG" and varied.read_bytes() != out.read_bytes()
    rc = main(
        [
            "select",
            "--k",
            "2",
            "--dataset",
            "deepmimic",
            *TINY_MODEL_ARGS,
            "--out",
            str(tmp_path),
            "--cache-dir",
            str(tmp_path / "c"),
        ]
    )
    assert rc == 0


@pytest.mark.slow
def test_held_out_clips_never_enter_training():
    from placement.data.deepmimic import (
        CLIPS,
        HELD_OUT_CLIPS,
        TRAINING_CLIPS,
        VALIDATION_CLIPS,
    )

    assert tuple(clip_names()) == CLIPS
    assert set(HELD_OUT_CLIPS) | set(VALIDATION_CLIPS) | set(TRAINING_CLIPS) == set(CLIPS)
    assert not set(HELD_OUT_CLIPS) & (set(VALIDATION_CLIPS) | set(TRAINING_CLIPS))
    ds = deepmimic_dataset(speeds=(0.8, 1.25), mirror=True, blends=8, seed=3)
    train, val, test, subjects = ds.split_windows(32, 16)
    held = {f"deepmimic:{c}" for c in HELD_OUT_CLIPS}
    assert set(subjects["test"]) == held
    assert not held & set(subjects["train"]) and not held & set(subjects["val"])
    for part in (train, val):
        # no window, retimed, mirrored or blended, carries a held-out clip's motion
        for label in set(part.activities):
            assert not set(label.split("+")) & set(HELD_OUT_CLIPS), label
    # the held-out clips are tested as recorded: one recording each, no augmented copies
    test_recs = [r for r in ds.recordings if r.subject in held]
    assert sorted(r.activity for r in test_recs) == sorted(HELD_OUT_CLIPS)
    # the augmentation really adds data: retimed and mirrored copies of each training clip
    n_train = sum(r.subject == "deepmimic:roll" for r in ds.recordings)
    assert n_train >= 6  # original + 2 retimed, all mirrored
    assert len(test.x) > 0 and len(train.x) > len(val.x)


def test_perturbed_clips_are_variations_of_training_clips_only():
    from placement.data.deepmimic import HELD_OUT_CLIPS, augment_clips

    motions = deepmimic_motions(["roll", "kick", "walk"])  # training, validation, held out
    out = augment_clips(motions, speeds=(0.8,), perturb=3, amplitude=6.0, mirror=True, seed=2)
    # (2 clips + 2 retimed) x (1 + 3 variations), mirrored, and the held-out clip as recorded
    assert len(out) == 4 * 4 * 2 + 1
    held = [m for m in out if m.activity in HELD_OUT_CLIPS]
    assert len(held) == 1 and "perturbation" not in held[0].meta
    varied = [m for m in out if "perturbation" in m.meta]
    assert len(varied) == 4 * 3 * 2
    assert {m.subject for m in varied} == {"deepmimic:roll", "deepmimic:kick"}
    assert len({m.meta["perturbation"]["seed"] for m in varied}) == 12  # mirrored share seeds
    with pytest.raises(ValueError, match="whole number"):
        augment_clips(motions, perturb=1.5)
    again = augment_clips(motions, speeds=(0.8,), perturb=3, amplitude=6.0, mirror=True, seed=2)
    for a, b in zip(out, again, strict=True):
        np.testing.assert_array_equal(a.rotations, b.rotations)


def test_the_development_folds_never_hold_a_held_out_clip():
    from experiments.sim_to_real_dev import folds, parse_variant
    from placement.data.deepmimic import HELD_OUT_CLIPS, TRAINING_CLIPS, VALIDATION_CLIPS

    dev = set(TRAINING_CLIPS) | set(VALIDATION_CLIPS)
    fs = folds(64)
    assert {clip for clip, _ in fs} == dev - {"run"}  # run is shorter than a window
    for clip, train in fs:
        assert clip not in train and set(train) == dev - {clip}
        assert not (set(train) | {clip}) & set(HELD_OUT_CLIPS)
    assert parse_variant("p:perturb=4,amplitude=8,speeds=0.8/1.25,mirror=true") == (
        "p",
        {"perturb": 4, "amplitude": 8.0, "speeds": [0.8, 1.25], "mirror": True},
    )
    with pytest.raises(SystemExit, match="held"):
        parse_variant("p:held=1")


def test_retimed_clip_is_faster_and_blend_joins_two_clips():
    from placement.data.augment import blend_motions

    walk, run = deepmimic_motions(["walk", "run"])
    fast = walk.retimed(1.25)
    assert fast.n_frames == pytest.approx(walk.n_frames / 1.25, abs=2)
    np.testing.assert_allclose(fast.translation[-1], walk.translation[-1], atol=0.02)
    both = blend_motions(walk, run, overlap=0.3)
    assert both.n_frames == walk.n_frames + run.n_frames - 18
    assert both.activity == "walk+run"
    # no jump in position or pose at the seam
    step = np.linalg.norm(np.diff(both.translation, axis=0), axis=1)
    assert step.max() < 0.1
    rot = Rotation.from_matrix(both.rotations[:, 0].astype(np.float64))
    turn = np.degrees((rot[1:] * rot[:-1].inv()).magnitude())
    assert turn.max() < 20


def test_a_30hz_clip_upsampled_on_splines_loses_the_interpolation_zigzag():
    from experiments.clip_spectra import high_frequency_share
    from placement.body.imu import synthesize
    from placement.body.skeleton import Skeleton
    from placement.data.deepmimic import clip_dir, read_clip

    path = clip_dir() / "humanoid3d_run.txt"  # a training clip recorded at 30 Hz
    body = Skeleton()
    shares = {
        how: high_frequency_share(
            synthesize(read_clip(path, interpolation=how), body).acceleration, 60.0, 12.0
        )
        for how in ("linear", "spline")
    }
    assert shares["spline"] < 0.7 * shares["linear"]
    with pytest.raises(ValueError, match="interpolation"):
        read_clip(path, interpolation="cubic")


def test_the_shipped_clip_coordination_is_fitted_to_the_training_clips_only():
    from placement.data.deepmimic import TRAINING_CLIPS, clip_coordination_model
    from placement.data.extended_activities import clip_coordination

    shipped, refit = clip_coordination(), clip_coordination_model(TRAINING_CLIPS)
    np.testing.assert_allclose(refit.mean, shipped.mean, atol=1e-8)
    np.testing.assert_allclose(refit.scale, shipped.scale, rtol=1e-8)
    # components up to sign (an SVD's sign is its LAPACK's choice)
    np.testing.assert_allclose(
        np.abs(refit.components @ shipped.components.T), np.eye(16), atol=1e-6
    )
    with pytest.raises(ValueError, match="held out for evaluation"):
        clip_coordination_model(["roll", "walk"])
