"""Frame-backed windows (memory-mapped per-frame store): same contents, same training."""

import numpy as np
import pytest
import torch

from placement.core.errors import InputError
from placement.data.windows import Windows
from surrogates.model import TransformerSurrogate
from surrogates.training import TrainConfig, evaluate_loss, fit
from tests.conftest import TINY_NET


@pytest.fixture(scope="module")
def both(tiny_dataset, tmp_path_factory):
    store = tmp_path_factory.mktemp("store")
    data = tiny_dataset.subset(subjects=["s00", "s01", "s02"])
    return data.windows(40, 15), data.windows(40, 15, store=store), data.n_frames


def _same(a: Windows, b: Windows) -> None:
    assert len(a) == len(b) and a.pool.names == b.pool.names
    assert torch.equal(a.x, b.x) and torch.equal(a.y, b.y)
    for key in ("subjects", "activities", "sources"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key))


def test_stored_windows_equal_stacked_and_are_memory_mapped(both):
    stacked, stored, n_frames = both
    assert stored.lazy and not stacked.lazy
    _same(stacked, stored)
    assert stored.fingerprint() == stacked.fingerprint()  # cache keys do not change
    frames = stored._frames
    assert isinstance(frames.x, np.memmap) and not frames.x.flags.writeable
    # overlapping windows are stored once: frames, not windows x frames
    assert frames.x.shape[0] == n_frames
    assert frames.x.shape[0] < len(stored) * stored.length


def test_views_compose_like_stacked(both):
    stacked, stored, _ = both
    index = np.array([5, 0, 7, 7, 2])
    sites = ["head", "left_wrist", "right_ankle", "pelvis"]
    _same(stacked.select(index), stored.select(index))
    _same(stacked.with_sites(sites), stored.with_sites(sites))
    _same(stacked.masked(sites[:2]), stored.masked(sites[:2]))
    _same(stacked.masked(sites).with_sites(sites[1:]), stored.masked(sites).with_sites(sites[1:]))
    _same(stacked.with_sites(sites).masked(sites[:1]), stored.with_sites(sites).masked(sites[:1]))
    _same(stacked.where(activity="walk"), stored.where(activity="walk"))
    xb, yb = stored.batch(index)
    torch.testing.assert_close(xb, stacked.x[torch.as_tensor(index)], rtol=0, atol=0)
    assert yb.shape == (5, 40, 24, 3, 3)
    assert not stored.materialize().lazy
    _same(stored.materialize(), stacked)


def test_training_streams_from_the_store_with_the_same_result(both):
    stacked, stored, _ = both
    half = len(stacked) // 2
    train_a, val_a = stacked.select(np.arange(half)), stacked.select(np.arange(half, len(stacked)))
    train_b, val_b = stored.select(np.arange(half)), stored.select(np.arange(half, len(stored)))
    weights, histories = [], []
    for train, val in ((train_a, val_a), (train_b, val_b)):
        torch.manual_seed(0)  # the same initial weights
        m = TransformerSurrogate(24, **TINY_NET["transformer"])
        cfg = TrainConfig(epochs=2, batch_size=8, seed=3, any_subset=True)
        histories.append(fit(m, train, val, cfg, progress=False)["history"])
        weights.append(m.state_dict())
        assert evaluate_loss(m, val) == pytest.approx(evaluate_loss(m, val.materialize()))
    assert histories[0] == histories[1]
    for k in weights[0]:
        assert torch.equal(weights[0][k], weights[1][k]), k


def test_windows_travel_to_jobs_as_their_files_names(both, tmp_path):
    """A store's windows, and in-memory ones written out with ``stored``, pickle as their
    files' names (a job reads them from disk); a missing or rewritten file is refused."""
    import os
    import pickle

    stacked, from_store, _ = both
    written = stacked.select(np.arange(6)).stored(tmp_path)
    assert written.lazy and written.nbytes == 0 and stacked.nbytes > 0
    for w, like in ((from_store, stacked), (written, stacked.select(np.arange(6)))):
        data = pickle.dumps(w.with_sites(["pelvis", "head"]))
        assert len(data) < 0.05 * len(pickle.dumps(like.with_sites(["pelvis", "head"])))
        back = pickle.loads(data)
        _same(back, like.with_sites(["pelvis", "head"]))
        assert str(back._frames.x.filename) == str(w._frames.x.filename)
    first = str(written._frames.x.filename)
    again = stacked.select(np.arange(6)).stored(tmp_path)
    assert str(again._frames.x.filename) == first  # the files are reused
    assert first.startswith(str(tmp_path / written.fingerprint()))
    data = pickle.dumps(written)
    os.utime(first, ns=(0, 0))  # as if another run wrote the file again
    with pytest.raises(InputError, match="changed after its windows were made"):
        pickle.loads(data)
    os.remove(first)
    with pytest.raises(InputError, match="is not on this machine .* every worker sees"):
        pickle.loads(data)


def test_split_windows_writes_one_store_per_part(tiny_dataset, tmp_path):
    parts = tiny_dataset.split_windows(40, 20, seed=1)
    stored = tiny_dataset.split_windows(40, 20, seed=1, store=tmp_path)
    for a, b, name in zip(parts[:3], stored[:3], ("train", "val", "test")):
        assert (tmp_path / name / "x.npy").exists()
        _same(a, b)
    assert parts[3] == stored[3]


def test_bad_frame_arrays_are_refused(both):
    _, stored, _ = both
    f = stored._frames
    labels = (stored.subjects, stored.activities, stored.sources, stored.pool, stored.fps)
    with pytest.raises(InputError, match="frame arrays"):
        Windows.from_frames(f.x[:, :3], f.y, f.starts, 40, *labels)
    with pytest.raises(InputError, match="window starts"):
        Windows.from_frames(f.x, f.y, f.starts + len(f.x), 40, *labels)


def test_windows_concat_joins_sets_and_refuses_mismatches(tiny_dataset):
    a = tiny_dataset.subset(tiny_dataset.subjects[:2]).windows(32, 16)
    b = tiny_dataset.subset(tiny_dataset.subjects[2:]).windows(32, 16)
    both = Windows.concat([a, b])
    assert len(both) == len(a) + len(b)
    assert list(both.subjects) == list(a.subjects) + list(b.subjects)
    torch.testing.assert_close(both.x[len(a) :], b.x)
    with pytest.raises(InputError, match="share sites"):
        Windows.concat([a, b.with_sites(["pelvis", "head"])])
    with pytest.raises(InputError, match="before drawing"):
        Windows.concat([a, b.with_errors("watch", draws=2)])
