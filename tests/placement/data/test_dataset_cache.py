"""The built-in data is generated once per parameters and code: a second run reads it back,
memory-mapped, and gets the same windows (so the same surrogate and the same answer)."""

from __future__ import annotations

import numpy as np
import pytest

from placement import runtime
from placement.api import load_data
from placement.config import DataConfig
from placement.data.dataset_cache import code_version
from placement.data.synthetic import synthetic_dataset
from tests.conftest import TINY_DATA

SMALL = {**TINY_DATA, "n_subjects": 3, "duration": 2.0}


def _entries(root):
    return sorted((root / "datasets" / "synthetic").iterdir())


def test_a_second_call_reads_the_first_ones_dataset_memory_mapped(tmp_path):
    made = synthetic_dataset(**SMALL, seed=0, cache_dir=tmp_path)
    (entry,) = _entries(tmp_path)
    read = synthetic_dataset(**SMALL, seed=0, cache_dir=tmp_path)
    assert read.fingerprint() == made.fingerprint() and len(read) == len(made)
    for a, b in zip(made.recordings, read.recordings):
        assert (a.subject, a.activity, a.source) == (b.subject, b.activity, b.source)
        assert np.array_equal(a.imu.orientation, b.imu.orientation)
        assert np.array_equal(a.pose, b.pose) and a.pose.dtype == b.pose.dtype
    assert isinstance(read.recordings[0].imu.acceleration.base, np.memmap)
    # other parameters, another entry; no cache, nothing written
    synthetic_dataset(**SMALL, seed=1, cache_dir=tmp_path)
    assert len(_entries(tmp_path)) == 2 and entry in _entries(tmp_path)
    synthetic_dataset(**SMALL, seed=2, cache_dir="")
    assert len(_entries(tmp_path)) == 2
    assert len(code_version()) == 12


def test_a_damaged_entry_is_generated_again_with_a_warning(tmp_path):
    made = synthetic_dataset(**SMALL, seed=0, cache_dir=tmp_path)
    (entry,) = _entries(tmp_path)
    data = (entry / "pose.npy").read_bytes()
    (entry / "pose.npy").write_bytes(data[: len(data) // 3])
    with pytest.warns(RuntimeWarning, match="is damaged"):
        again = synthetic_dataset(**SMALL, seed=0, cache_dir=tmp_path)
    assert again.fingerprint() == made.fingerprint()
    stored = synthetic_dataset(**SMALL, seed=0, cache_dir=tmp_path)
    assert stored.fingerprint() == made.fingerprint()


def test_a_run_caches_its_data_in_its_cache_folder_and_honours_no_cache(tmp_path):
    data = DataConfig(params=SMALL)
    with runtime.settings(cache_dir=tmp_path):  # as a run puts its compute.cache_dir in force
        first = load_data(data, seed=0)
        assert len(_entries(tmp_path)) == 1
        assert load_data(data, seed=0).fingerprint() == first.fingerprint()
    with runtime.settings(cache_dir=""):
        assert load_data(data, seed=0).fingerprint() == first.fingerprint()
    assert len(_entries(tmp_path)) == 1
