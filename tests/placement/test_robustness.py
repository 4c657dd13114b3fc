"""Damaged cache entries are rebuilt, not fatal; library calls leave the caller's global state
(random generators, thread count, matplotlib backend, Optuna's log level) as they found it;
bad arrays and short recordings are reported."""

from __future__ import annotations

import json
import warnings

import numpy as np
import optuna
import pytest
import torch

from benchmarks.store import ResultStore
from placement import runtime
from placement.api import prepare
from placement.core.candidates import Candidate
from placement.core.errors import InputError
from placement.data.datasets import from_arrays
from placement.scorers import MaskedScorer
from placement.scorers.retrain import RetrainScorer
from placement.testing import signal_dataset
from strategies.optuna_search import OptunaStrategy
from strategies.shapley import ShapleyStrategy
from surrogates.model import build_surrogate
from surrogates.training import TrainConfig, fit, train_cached
from tests.conftest import TINY_NET
from tests.helpers import AdditiveScorer


@pytest.fixture(scope="module")
def windows():
    data = signal_dataset(n=30, t=12)
    return data.windows(12, 12)


def _tiny(windows, seed=0):
    return build_surrogate("transformer", len(windows.pool), seed=seed, **TINY_NET["transformer"])


CFG = TrainConfig(epochs=2, batch_size=16)


def test_corrupt_cached_surrogate_is_rebuilt(windows, tmp_path):
    with runtime.settings(cache_dir=tmp_path):
        model, info = train_cached(_tiny(windows), windows, windows, CFG)
        path = tmp_path / "surrogates" / f"transformer-{info['key']}.pt"
        path.write_bytes(path.read_bytes()[:100])  # truncated, as by a full disk
        with pytest.warns(UserWarning, match="rebuilding"):
            again, info2 = train_cached(_tiny(windows), windows, windows, CFG)
        assert not info2["cached"] and path.exists()
        _, info3 = train_cached(_tiny(windows), windows, windows, CFG)
    assert info3["cached"]  # the rebuilt entry is whole again
    x = windows.flat[:4]
    torch.testing.assert_close(model.predict(x), again.predict(x))


def test_corrupt_training_checkpoint_starts_over(windows, tmp_path):
    ckpt = tmp_path / "run.partial.pt"
    ckpt.write_bytes(b"PK\x03\x04 not really a checkpoint")
    ref = _tiny(windows)
    fit(ref, windows, windows, CFG, progress=False)
    model = _tiny(windows)
    with pytest.warns(UserWarning, match="corrupt"):
        fit(model, windows, windows, CFG, progress=False, checkpoint=ckpt)
    for a, b in zip(ref.state_dict().values(), model.state_dict().values()):
        torch.testing.assert_close(a, b)


def test_corrupt_retrain_metrics_are_recomputed(windows, tmp_path):
    def scorer():
        with runtime.settings(cache_dir=tmp_path):
            return RetrainScorer(
                windows,
                windows,
                "transformer",
                surrogate_params=TINY_NET["transformer"],
                train_config=TrainConfig(epochs=1, batch_size=16),
            )

    cand = Candidate.from_sites(windows.pool, ["left_wrist", "right_knee"])
    first = scorer().score_one(cand)
    (entry,) = (tmp_path / "retrain").glob("*.json")
    entry.write_text('{"sites": ["left_wrist"], "metr')  # truncated
    s = scorer()
    assert s.score_one(cand) == first and s.cost.trainings == 1
    assert json.loads(entry.read_text())["metrics"] == first


def test_corrupt_benchmark_record_is_redone(tmp_path):
    store = ResultStore(tmp_path)
    store.put("search-a", {"kind": "search", "x": 1})
    store.put("search-b", {"kind": "search", "x": 2})
    store.path("search-b").write_text("{ half a rec")
    with pytest.warns(UserWarning, match="corrupt"):
        assert not ResultStore(tmp_path).has("search-b")
    fresh = ResultStore(tmp_path)
    assert fresh.has("search-a") and [r["x"] for r in fresh.records()] == [1]


def test_training_leaves_the_callers_random_state_and_threads(windows):
    torch.manual_seed(1234)
    threads = torch.get_num_threads()
    before = torch.random.get_rng_state()
    fit(_tiny(windows), windows, windows, TrainConfig(epochs=1, threads=1), progress=False)
    assert torch.equal(torch.random.get_rng_state(), before)
    assert torch.get_num_threads() == threads


def test_retrain_in_process_leaves_the_thread_count(windows):
    torch.set_num_threads(1)
    try:
        with runtime.settings(cache_dir=""):
            scorer = RetrainScorer(
                windows,
                windows,
                "transformer",
                surrogate_params=TINY_NET["transformer"],
                train_config=TrainConfig(epochs=1, batch_size=16),
            )
        scorer.score_one(Candidate.from_sites(windows.pool, ["head"]))
        assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(2)


def test_shapley_leaves_the_callers_random_state(signal_workbench):
    torch.manual_seed(99)
    before = torch.random.get_rng_state()
    wb = signal_workbench
    ShapleyStrategy(n_samples=2).select(MaskedScorer(wb.surrogate, wb.val), 2, seed=0)
    assert torch.equal(torch.random.get_rng_state(), before)


def test_optuna_log_level_is_restored():
    optuna.logging.set_verbosity(optuna.logging.INFO)
    OptunaStrategy(n_trials=3).select(AdditiveScorer(), 2)
    assert optuna.logging.get_verbosity() == optuna.logging.INFO


def test_plotting_does_not_switch_the_matplotlib_backend(tmp_path):
    import matplotlib

    from placement.plotting import importance_bars

    backend = matplotlib.get_backend()
    matplotlib.use("svg")
    try:
        importance_bars({"head": 1.0, "pelvis": 0.5}, ["head"], tmp_path / "bars.png")
        assert matplotlib.get_backend() == "svg"
    finally:
        matplotlib.use(backend)
    assert (tmp_path / "bars.png").read_bytes()[:4] == b"\x89PNG"


def _arrays(n=3, t=20):
    from scipy.spatial.transform import Rotation

    poses = np.tile(np.eye(3, dtype=np.float32), (n, t, 24, 1, 1))
    ori = Rotation.random(n * t * 2, random_state=0).as_matrix().reshape(n, t, 2, 3, 3)
    return poses, ori, np.zeros((n, t, 2, 3))


def test_from_arrays_refuses_matrices_that_are_not_rotations():
    poses, ori, acc = _arrays()
    bad = poses.copy()
    bad[1, 4, 7] *= 2.0
    with pytest.raises(
        InputError, match="poses are not all rotation matrices: sequence 1, frame 4"
    ):
        from_arrays(bad, ["head", "pelvis"], orientation=ori, acceleration=acc)
    skew = ori.copy()
    skew[2, 0, 1, 0, 1] += 0.5
    with pytest.raises(InputError, match="orientation are not all rotation matrices"):
        from_arrays(poses, ["head", "pelvis"], orientation=skew, acceleration=acc)


@pytest.mark.parametrize("fps", [0, -60, float("nan")])
def test_from_arrays_refuses_a_bad_frame_rate(fps):
    poses, ori, acc = _arrays()
    with pytest.raises(InputError, match="fps must be a positive number"):
        from_arrays(poses, ["head", "pelvis"], orientation=ori, acceleration=acc, fps=fps)


def test_from_arrays_names_duplicate_sites():
    poses, ori, acc = _arrays()
    with pytest.raises(InputError, match=r"repeated: \['head'\]"):
        from_arrays(poses, ["head", "head"], orientation=ori, acceleration=acc)


def test_short_recordings_are_dropped_with_a_count():
    poses, ori, acc = _arrays(t=20)
    data = from_arrays(poses, ["head", "pelvis"], orientation=ori, acceleration=acc)
    short = from_arrays(
        poses[:1, :8], ["head", "pelvis"], orientation=ori[:1, :8], acceleration=acc[:1, :8]
    )
    data.recordings.extend(short.recordings)
    with pytest.warns(UserWarning, match="1 of 4 recordings .* shorter than the 12-frame window"):
        assert len(data.windows(12, 12)) == 3
    with pytest.raises(InputError, match="data.window in a run file"):
        short.windows(12, 12)


def test_split_fractions_are_exposed_and_named_in_the_error():
    data = signal_dataset(n=30, t=12)  # 10 subjects
    with pytest.raises(InputError, match="data.split: the validation and test fractions sum"):
        prepare({"source": data, "split": (0.5, 0.5)})
    wb = prepare(
        {"source": data, "window": 12, "stride": 12, "split": (0.3, 0.1)},
        {"network": TINY_NET["transformer"], "train": {"epochs": 1}},
        compute={"cache_dir": "", "progress": False},
    )
    subjects = wb.config["split_subjects"]
    assert (len(subjects["train"]), len(subjects["val"]), len(subjects["test"])) == (6, 3, 1)


def test_resumed_training_and_synthesis_say_what_they_do(windows, tmp_path, capsys):
    from placement import runtime
    from placement.data.synthetic import synthetic_dataset

    with runtime.settings(progress=True):
        synthetic_dataset(2, 1, 1.0, ["walk"])
    assert "synthesise" in capsys.readouterr().err
    synthetic_dataset(2, 1, 1.0, ["walk"])  # outside it, the library's default: no bars
    assert "synthesise" not in capsys.readouterr().err

    class Stop(Exception):
        pass

    def crash(epoch, losses):
        if epoch == 0:
            raise Stop

    ckpt = tmp_path / "ckpt.pt"
    with pytest.raises(Stop):
        fit(
            _tiny(windows),
            windows,
            windows,
            CFG,
            progress=False,
            checkpoint=ckpt,
            callbacks=[crash],
        )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fit(_tiny(windows), windows, windows, CFG, progress=True, checkpoint=ckpt)
    assert "resuming transformer training after epoch 1 of 2" in capsys.readouterr().out


def test_the_importance_charts_axis_label_fits_a_small_chart(tmp_path):
    """A strategy's long importance label (forward's) on a chart of three sites stays inside
    the figure: it is wrapped, not clipped."""
    from placement.plotting import importance_bars

    label = "importance (loss decrease when added, degrees of local rotation error)"
    fig = importance_bars({"head": 1.0, "pelvis": 0.5, "left_wrist": 0.2}, ["head"],
                          tmp_path / "bars.png", ylabel=label)  # fmt: skip
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    renderer = FigureCanvasAgg(fig).get_renderer()
    fig.draw(renderer)
    box = fig.axes[0].yaxis.label.get_window_extent(renderer)
    inside = fig.bbox
    assert box.y0 >= inside.y0 and box.y1 <= inside.y1 and box.x0 >= inside.x0, (box, inside)
    assert "\n" in fig.axes[0].get_ylabel()
