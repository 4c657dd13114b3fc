"""Sensor realism end to end: device profiles and per-site specs, slip/latency/rate, error
draws of windows, training with errors, robust objectives, and the behaviour they must cause
(a noisy twin site is avoided by every strategy; an irreplaceable sensor is demoted)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from placement.api import prepare
from placement.body.imu import IMU, features_to_imu, imu_features
from placement.body.sensor_errors import ErrorModel, apply_errors
from placement.body.sensor_profiles import (
    PROFILES,
    check_sensor_spec,
    parse_sensor_spec,
    sensor_models,
)
from placement.core import registry
from placement.core.candidates import Candidate
from placement.core.errors import InputError
from placement.data.datasets import from_arrays
from placement.metrics import pose_errors
from placement.scorers import MaskedScorer
from placement.testing import SIGNAL_POOL
from surrogates.model import TransformerSurrogate
from surrogates.training import TrainConfig, cache_key, fit
from tests.conftest import SIGNAL_NET, TINY_NET
from tests.helpers import uncached
from tests.strategies.test_strategy_correctness import SEARCHES

TWINS = ("left_wrist", "right_wrist")


def _moving_imu(t: int, s: int, seed: int = 0) -> IMU:
    rng = np.random.default_rng(seed)
    angles = np.cumsum(rng.normal(0, 0.05, size=(t, s, 3)), axis=0)
    ori = Rotation.from_rotvec(angles.reshape(-1, 3)).as_matrix().reshape(t, s, 3, 3)
    acc = rng.normal(0, 3.0, size=(t, s, 3))
    return IMU(
        ori.astype(np.float32), acc.astype(np.float32), tuple(f"s{i}" for i in range(s)), 60.0
    )


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    rel = np.swapaxes(a, -1, -2) @ b
    return np.rad2deg(Rotation.from_matrix(rel.reshape(-1, 3, 3)).magnitude()).reshape(a.shape[:-2])


# -- profiles and specs --------------------------------------------------------------------------


def test_every_profile_value_says_where_it_comes_from():
    assert {"ideal", "xsens", "watch", "phone_pocket", "earbud"} <= set(PROFILES)
    assert PROFILES["ideal"].model.is_ideal
    default = ErrorModel()
    for p in PROFILES.values():
        changed = {k for k, v in p.model.to_dict().items() if v != getattr(default, k)}
        changed -= {"slip_tau_s", "dropout_s"}  # shapes of processes whose size has a source
        assert changed <= set(p.sources), (p.name, changed - set(p.sources))
    # the datasheet figure (Xsens MTi-1: 120 ug/sqrt(Hz)) in SI units
    assert PROFILES["xsens"].model.acc_noise_density == pytest.approx(120e-6 * 9.80665)


def test_specs_assign_profiles_per_site():
    sites = ["pelvis", "left_wrist", "right_hip"]
    models = sensor_models("xsens,left_wrist=watch,right_hip=phone_pocket", sites)
    assert models == [PROFILES[n].model for n in ("xsens", "watch", "phone_pocket")]
    assert sensor_models("watch", sites) == [PROFILES["watch"].model] * 3
    assert sensor_models(None, sites) == [ErrorModel()] * 3
    custom = sensor_models({"left_wrist": {"profile": "watch", "slip_deg": 9.0}}, sites)
    assert custom[0].is_ideal and custom[1].slip_deg == 9.0 and custom[1].rate_hz == 50.0
    assert parse_sensor_spec("xsens, head=earbud") == {"*": "xsens", "head": "earbud"}


@pytest.mark.parametrize(
    "spec, match",
    [
        ("wacth", "did you mean 'watch'"),
        ({"left_wrist": {"slipdeg": 1}}, "unknown ErrorModel fields"),
        ("xsens,watch", "two defaults"),
        ({"left_wirst": "watch"}, "not in the pool"),
    ],
)
def test_bad_specs_are_refused_by_name(spec, match):
    with pytest.raises(InputError, match=match):
        sensor_models(spec, ["pelvis", "left_wrist"])


def test_a_bad_training_spec_is_refused_before_training():
    with pytest.raises(InputError, match="did you mean"):
        TrainConfig(sensors="phone_pockett")
    check_sensor_spec({"left_wrist": "watch", "*": "xsens"})  # site names need no pool here


# -- the new error terms ---------------------------------------------------------------------


def test_per_site_models_touch_only_their_sites():
    imu = _moving_imu(50, 3)
    out = apply_errors(imu, [ErrorModel(), ErrorModel(orientation_noise_deg=5.0), ErrorModel()], 1)
    err = _angle_deg(imu.orientation.astype(np.float64), out.orientation.astype(np.float64))
    assert err[:, [0, 2]].max() < 0.05 and err[:, 1].mean() > 3.0


def test_latency_delays_and_a_slower_rate_holds_samples():
    imu = _moving_imu(60, 2)
    out = apply_errors(imu, ErrorModel(latency_s=5 / 60), 0)
    np.testing.assert_allclose(out.orientation[5:], imu.orientation[:-5], atol=1e-6)
    np.testing.assert_allclose(out.orientation[:5], imu.orientation[[0] * 5], atol=1e-6)
    held = apply_errors(imu, ErrorModel(rate_hz=20.0), 0)  # every third frame is new
    for start in range(0, 60, 3):
        for j in (1, 2):
            np.testing.assert_allclose(
                held.orientation[start + j], imu.orientation[start], atol=1e-6
            )


def test_slip_wanders_at_its_stated_size_and_leaves_the_calibrated_acceleration():
    t, s, slip = 3000, 20, 6.0
    imu = _moving_imu(t, s, seed=3)
    out = apply_errors(imu, ErrorModel(slip_deg=slip, slip_tau_s=0.5), 2)
    rel = np.swapaxes(imu.orientation.astype(np.float64), -1, -2) @ out.orientation.astype(
        np.float64
    )
    vec = np.rad2deg(Rotation.from_matrix(rel.reshape(-1, 3, 3)).as_rotvec()).reshape(t, s, 3)
    # a stationary process: the components' spread is the stated sd (60 s of 0.5 s correlation
    # per sensor, 60 sensor-axes: well within 10 %), and it moves (not a fixed offset)
    assert vec.std() == pytest.approx(slip, rel=0.1)
    assert np.abs(np.diff(vec, axis=0)).mean() > 0.05
    np.testing.assert_allclose(out.acceleration, imu.acceleration, atol=2e-3)


def test_a_point_off_the_axis_of_a_spinning_segment_feels_the_centripetal_acceleration():
    from placement.body.sensor_errors import lever_arm_acceleration

    fps, omega, t = 200.0, 3.0, 400  # rad/s about the vertical (y) axis
    angles = omega * np.arange(t) / fps
    ori = Rotation.from_rotvec(np.outer(angles, [0, 1, 0])).as_matrix()[:, None]  # (T, 1, 3, 3)
    offset = np.broadcast_to([0.1, 0.05, 0.0], (t, 1, 3))  # 10 cm out, 5 cm up
    acc = lever_arm_acceleration(ori, offset, fps)[5:-5, 0]
    radial = np.einsum("tij,j->ti", ori[5:-5, 0], [0.1, 0.0, 0.0])
    # a = -omega^2 r, toward the axis; the vertical part of the offset adds nothing
    np.testing.assert_allclose(acc, -(omega**2) * radial, rtol=1e-3, atol=1e-6)


def test_slide_moves_the_point_not_the_frame():
    still = IMU(
        np.broadcast_to(np.eye(3, dtype=np.float32), (3000, 40, 3, 3)).copy(),
        np.zeros((3000, 40, 3), dtype=np.float32),
        tuple(f"s{i}" for i in range(40)),
        60.0,
    )
    rms = {}
    for tau in (0.5, 1.0):
        out = apply_errors(still, ErrorModel(slide_cm=2.0, slip_tau_s=tau), 5)
        np.testing.assert_allclose(out.orientation, still.orientation, atol=1e-6)
        rms[tau] = np.sqrt((out.acceleration.astype(np.float64) ** 2).mean())
    # on a still segment the extra acceleration is the wander's own second derivative: of
    # order sd / tau^2 (0.02 m / 0.25 s^2 = 0.08 m/s^2 for tau 0.5), a quarter at twice tau
    assert 0.02 < rms[0.5] < 0.5
    assert 2.5 < rms[0.5] / rms[1.0] < 6.0


@pytest.mark.parametrize("normalization", ["global", "root_relative"])
def test_features_invert_to_the_signals(normalization):
    rng = np.random.default_rng(0)
    ori = torch.tensor(Rotation.random(40, random_state=1).as_matrix(), dtype=torch.float32)
    ori = ori.reshape(5, 8, 3, 3)
    acc = torch.tensor(rng.normal(0, 5, size=(5, 8, 3)), dtype=torch.float32)
    feats = imu_features(ori, acc, normalization=normalization, root=0)
    o, a = features_to_imu(feats, normalization=normalization, root=0)
    torch.testing.assert_close(o, ori, atol=1e-5, rtol=0)
    torch.testing.assert_close(a, acc, atol=1e-4, rtol=0)


# -- windows, training --------------------------------------------------------------------------


def test_error_draws_of_windows_are_seeded_stacked_and_share_the_truth(tiny_dataset):
    w = tiny_dataset.windows(40, 40)
    real = w.with_errors("watch", draws=3, seed=5)
    assert len(real) == 3 * len(w) and real.draws == 3
    assert torch.equal(real.y[len(w) : 2 * len(w)], w.y)
    np.testing.assert_array_equal(real.sequences[: len(w)], w.sequences)
    again = w.with_errors("watch", draws=3, seed=5)
    assert torch.equal(real.x, again.x)
    assert not torch.equal(real.x[: len(w)], real.x[len(w) : 2 * len(w)])  # draws differ
    ideal = w.with_errors("ideal")
    torch.testing.assert_close(ideal.x, w.x, atol=2e-5, rtol=0)
    with pytest.raises(InputError, match="already"):
        real.with_errors("watch")


def test_training_with_errors_is_seeded_and_keyed(transformer_workbench):
    wb = transformer_workbench
    weights = []
    for sensors in ("phone_pocket", "phone_pocket", None):
        torch.manual_seed(0)
        m = TransformerSurrogate(24, **TINY_NET["transformer"])
        fit(
            m,
            wb.train,
            wb.val,
            TrainConfig(epochs=1, batch_size=16, sensors=sensors),
            progress=False,
        )
        weights.append(torch.cat([p.flatten() for p in m.parameters()]))
    assert torch.equal(weights[0], weights[1])  # the same draws for the same seed
    assert not torch.equal(weights[0], weights[2])  # and they did change training
    m = TransformerSurrogate(24, **TINY_NET["transformer"])
    keys = {
        cache_key(m, wb.train, wb.val, TrainConfig(sensors=s)) for s in (None, "xsens", "watch")
    }
    assert len(keys) == 3
    assert "sensors" not in TrainConfig().key_fields()  # keys made before it existed still match


# -- scoring on draws, robust objectives -----------------------------------------------------------


def test_scoring_on_draws_averages_plain_scoring_of_every_draw(transformer_workbench):
    wb = transformer_workbench
    sites = ["pelvis", "head", "left_wrist", "right_ankle"]
    cand = Candidate.from_sites(wb.scorer.pool, sites)
    scorer = MaskedScorer(wb.surrogate, wb.val, sensors="watch", draws=2, seed=1)
    got = scorer.score_one(cand)
    real = wb.val.with_errors("watch", 2, 1).masked(sites)
    expected = pose_errors(wb.surrogate.predict(real.flat), real.y, fps=real.fps)
    for k, v in expected.items():
        assert got[k] == pytest.approx(v, rel=1e-5), k
    assert scorer.describe()["draws"] == 2 and scorer.describe()["sensors"] == "watch"
    sub = scorer.subset(5, seed=0)
    assert len(sub.windows) == 10 and sub.windows.draws == 2
    assert sub.describe()["sensors"] == "watch"


def test_robust_objectives_are_what_they_say(transformer_workbench):
    wb = transformer_workbench
    pool = wb.scorer.pool
    sites = ["pelvis", "head", "left_wrist"]
    cand = Candidate.from_sites(pool, sites)
    kw = dict(sensors="xsens", draws=2)
    plain = MaskedScorer(wb.surrogate, wb.val, **kw)
    values = {}
    for kind in ("cvar", "drop_mean", "drop_worst"):
        s = MaskedScorer(wb.surrogate, wb.val, objective=f"{kind}:loc_rot_err", **kw)
        values[kind] = s.score_one(cand)[s.objective]
        row = s.per_window([cand])[0]
        assert row[s.objective].mean() == pytest.approx(values[kind])  # paired tests apply
        assert s.score_one(cand)["loc_rot_err"] == pytest.approx(
            plain.score_one(cand)["loc_rot_err"]
        )
    mean = plain.score_one(cand)["loc_rot_err"]
    per = plain.per_window([cand])[0]["loc_rot_err"]
    worst = np.sort(per)[-int(np.ceil(0.1 * len(per))) :]
    assert values["cvar"] == pytest.approx(worst.mean()) and values["cvar"] > mean
    drops = [
        plain.score_one(Candidate.from_sites(pool, [x for x in sites if x != d]))["loc_rot_err"]
        for d in sites
    ]
    assert values["drop_mean"] == pytest.approx(np.mean(drops))
    assert values["drop_worst"] == pytest.approx(max(drops))
    with pytest.raises(InputError, match="robust forms"):
        MaskedScorer(wb.surrogate, wb.val, objective="worst:loc_rot_err")


# -- behaviour -------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def twins_workbench():
    """Two sites (the wrists) read the same signal, which is every joint's rotation; the
    other sites read noise.  Trained with random site masks, on ideal signals."""
    rng = np.random.default_rng(0)
    n, t, s = 60, 24, len(SIGNAL_POOL)
    ori = Rotation.random(n * t * s, random_state=0).as_matrix().reshape(n, t, s, 3, 3)
    acc = rng.normal(0, 5, size=(n, t, s, 3))
    a, b = (SIGNAL_POOL.index(x) for x in TWINS)
    ori[:, :, b], acc[:, :, b] = ori[:, :, a], acc[:, :, a]
    poses = np.repeat(ori[:, :, a, None], 24, axis=2)
    data = from_arrays(
        poses,
        SIGNAL_POOL,
        orientation=ori,
        acceleration=acc,
        subjects=[f"p{i % 10}" for i in range(n)],
        name="twins",
    )
    return prepare(
        {"source": data, "window": 24, "stride": 24},
        {"network": SIGNAL_NET, "any_subset": True,
         "train": {"epochs": 60, "batch_size": 8, "patience": 60}},
        compute={"cache_dir": "", "progress": False},
    )  # fmt: skip


@pytest.mark.parametrize("name", sorted(SEARCHES))
def test_every_strategy_avoids_the_twin_with_a_noisy_sensor(name, twins_workbench):
    wb = twins_workbench
    noisy = {"left_wrist": {"orientation_noise_deg": 25.0}}
    ideal = MaskedScorer(wb.surrogate, wb.val)
    real = MaskedScorer(wb.surrogate, wb.val, sensors=noisy, draws=2)
    one = {x: Candidate.from_sites(ideal.pool, [x]) for x in TWINS}
    # on ideal signals the twins are equally good; with the noisy one, clearly not
    gap = ideal.objective_of(one["left_wrist"]) - ideal.objective_of(one["right_wrist"])
    assert abs(gap) < 1.0
    assert real.objective_of(one["left_wrist"]) > real.objective_of(one["right_wrist"]) + 5.0
    sel = registry.load("strategy", name)(**SEARCHES[name]).select(real, 1, seed=0)
    assert sel.sites == ("right_wrist",), (name, sel.sites)


@pytest.mark.parametrize("name", ["exhaustive", "backward", "random"])
def test_dropout_robustness_demotes_a_single_irreplaceable_sensor(name, twins_workbench):
    wb = twins_workbench
    plain = MaskedScorer(wb.surrogate, wb.val)
    robust = MaskedScorer(wb.surrogate, wb.val, objective="drop_worst:loc_rot_err")
    fragile = Candidate.from_sites(plain.pool, ["left_wrist", "head"])  # all on one sensor
    spare = Candidate.from_sites(plain.pool, list(TWINS))  # the same signal, twice
    plain_gap = plain.objective_of(fragile) - plain.objective_of(spare)
    robust_gap = robust.objective_of(fragile) - robust.objective_of(spare)
    # losing its one carrier leaves the fragile placement nothing: the robust objective puts
    # it far behind, where the plain one sees a few degrees
    assert robust_gap > 5 * max(plain_gap, 1.0), (plain_gap, robust_gap)
    sel = registry.load("strategy", name)(**SEARCHES[name]).select(robust, 2, seed=0)
    assert set(sel.sites) == set(TWINS), (name, sel.sites)


@pytest.mark.parametrize("kind", ["cvar", "drop_mean", "drop_worst"])
def test_the_retrain_scorer_computes_robust_objectives_of_its_own_model(
    kind, transformer_workbench
):
    from placement.scorers.retrain import RetrainScorer
    from placement.scorers.robust import robust_objective
    from surrogates.model import build_surrogate

    wb = transformer_workbench
    config = TrainConfig(epochs=1, batch_size=16, seed=3)
    params = TINY_NET["transformer"]
    val = wb.val.with_errors("watch", draws=2, seed=0)
    objective = f"{kind}:loc_rot_err"
    scorer = uncached(lambda: RetrainScorer(
        wb.train, val, "transformer", surrogate_params=params, train_config=config,
        objective=objective,
    ))  # fmt: skip
    sites = ["pelvis", "head", "left_wrist"]
    got = scorer.score_one(Candidate.from_sites(scorer.pool, sites))[objective]
    # the same recipe by hand: the candidate's model, then the definition
    model = build_surrogate("transformer", 3, seed=3, size="small", **params)
    fit(model, wb.train.with_sites(sites), val.with_sites(sites), config, progress=False)
    assert got == pytest.approx(
        robust_objective(model, val.with_sites(sites), objective, [0, 1, 2])
    )


def test_the_finetune_scorer_computes_robust_objectives_of_its_fine_tuned_model(twins_workbench):
    import copy

    from placement.scorers.finetune import FinetuneScorer
    from placement.scorers.robust import robust_objective

    wb = twins_workbench  # its surrogate was trained with random site masks
    config = TrainConfig(epochs=1, batch_size=8, seed=1)
    objective = "drop_worst:loc_rot_err"
    scorer = uncached(
        lambda: FinetuneScorer(
            wb.surrogate, wb.train, wb.val, train_config=config, objective=objective
        )
    )
    sites = ["head", "left_wrist"]
    got = scorer.score_one(Candidate.from_sites(scorer.pool, sites))[objective]
    model = copy.deepcopy(wb.surrogate)
    val = wb.val.masked(sites)
    fit(model, wb.train.masked(sites), val, config, progress=False)
    positions = [wb.val.pool.index(s) for s in sites]
    assert got == pytest.approx(robust_objective(model, val, objective, positions))
    # losing the wrist leaves only noise: far worse than the plain error
    assert got > scorer.score_one(Candidate.from_sites(scorer.pool, sites))["loc_rot_err"] + 20


@pytest.mark.parametrize("name", sorted(SEARCHES))
def test_every_strategy_runs_unchanged_on_a_robust_objective(name, twins_workbench):
    wb = twins_workbench
    objective = "drop_mean:loc_rot_err"
    scorer = MaskedScorer(wb.surrogate, wb.val, objective=objective, sensors="watch", draws=2)
    sel = registry.load("strategy", name)(**SEARCHES[name]).select(scorer, 2, seed=0)
    assert len(sel.sites) == 2 and sel.objective == objective
    assert sel.score[objective] == pytest.approx(
        scorer.score_one(Candidate.from_sites(scorer.pool, sel.sites))[objective]
    )
