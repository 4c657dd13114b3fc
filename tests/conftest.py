"""Shared fixtures: a tiny synthetic dataset and tiny trained surrogates (session-scoped)."""

from __future__ import annotations

import os

import numpy as np
import pytest
import torch

from placement import runtime
from placement.api import prepare
from placement.data.synthetic import synthetic_dataset

from .helpers import signal_dataset

torch.set_num_threads(2)
# Tests compare trainings bit for bit; threads="auto" follows the machine's load, and another
# thread count changes float summation order between two runs in one test (a CI flake seen
# on a busy machine).  A fixed count, as the docs advise for reproducible runs.
os.environ.setdefault("IMUOPT_THREADS", "2")

TINY_DATA = {
    "n_subjects": 5,
    "trials": 1,
    "duration": 3.0,
    "activities": ["walk", "squat", "waving", "kicks"],
}
TINY_NET = {
    "transformer": {"d_model": 32, "layers": 1, "heads": 2, "ff": 64},
    "birnn": {"hidden": 32, "layers": 1},
}
TINY_TRAIN = {"epochs": 3, "batch_size": 16}
#: compute settings of a test run: no cache, no progress bars, and the CPU, where the tests'
#: bit-for-bit comparisons hold (CUDA's attention and cuDNN LSTM backward passes are not
#: deterministic)
NO_CACHE = {"cache_dir": "", "progress": False, "device": "cpu"}


@pytest.fixture
def tmp_cache(tmp_path):
    """``tmp_path``, the cache in force for the test (:mod:`placement.runtime`): what a scorer,
    a training or a loader made inside it caches goes there."""
    with runtime.settings(cache_dir=tmp_path):
        yield tmp_path


@pytest.fixture(scope="session")
def tiny_dataset():
    return synthetic_dataset(**TINY_DATA, seed=0)


@pytest.fixture(scope="session")
def cache_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("imuopt-cache")


@pytest.fixture(scope="session", params=["transformer", "birnn"])
def workbench(request, tiny_dataset, cache_dir):
    arch = request.param
    return prepare(
        {"source": tiny_dataset, "window": 32, "stride": 16},
        {"architecture": arch, "network": TINY_NET[arch], "train": TINY_TRAIN},
        seed=0,
        compute={"cache_dir": cache_dir, "progress": False, "device": "cpu"},
    )


@pytest.fixture(scope="session")
def transformer_workbench(tiny_dataset, cache_dir):
    return prepare(
        {"source": tiny_dataset, "window": 32, "stride": 16},
        {"network": TINY_NET["transformer"], "train": TINY_TRAIN},
        seed=0,
        compute={"cache_dir": cache_dir, "progress": False, "device": "cpu"},
    )


@pytest.fixture
def rng():
    return np.random.default_rng(0)


SIGNAL_NET = {"d_model": 32, "layers": 1, "heads": 2, "ff": 64}
SIGNAL_TRAIN = {"epochs": 25, "batch_size": 8, "patience": 25}


@pytest.fixture(scope="session")
def signal_workbench():
    """A surrogate on data where only left_wrist and right_knee determine the pose."""
    return prepare(
        {"source": signal_dataset(), "window": 24, "stride": 24},
        {"network": SIGNAL_NET, "train": SIGNAL_TRAIN},
        compute=NO_CACHE,
    )


@pytest.fixture(scope="session")
def nested_workbench():
    """Signal split 12/8/4 joints over left_wrist, right_knee, head: the optimum is nested."""
    data = signal_dataset(("left_wrist", "right_knee", "head"), shares=(12, 8, 4))
    return prepare(
        {"source": data, "window": 24, "stride": 24},
        {"network": SIGNAL_NET, "train": SIGNAL_TRAIN},
        compute=NO_CACHE,
    )


@pytest.fixture
def count_loads(monkeypatch):
    """How often a dataset is loaded or synthesised (the real loader, counted)."""
    calls = []
    import placement.api as api

    real = api.load_dataset

    def counted(*args, **kwargs):
        calls.append(args)
        return real(*args, **kwargs)

    # the harness loads through api.load_data too, so one patch counts both
    monkeypatch.setattr(api, "load_dataset", counted)
    return calls
