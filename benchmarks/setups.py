"""The small setups the benchmarks share: the quick benchmark's data and network, trained once
as a full-pool and once as an any-subset surrogate; a generated SMPL-size model and the
full-mesh path the synthesis timings compare with."""

from __future__ import annotations

import time

import numpy as np
import torch

from placement.run.api import Workbench, prepare
from placement.scorers.finetune import FinetuneScorer
from surrogates.training import TrainConfig

#: the quick benchmark's data and network (benchmarks/configs/quick.toml)
DATA = {"n_subjects": 8, "trials": 1, "duration": 6.0}
NET = {"d_model": 64, "layers": 2, "heads": 4, "ff": 128}


def workbenches(dataset_params: dict, cache_dir) -> tuple[Workbench, Workbench]:
    """(full-pool, any-subset) workbenches on the built-in data, 8 training epochs each."""
    data = {"params": dataset_params}
    net = {"network": NET, "train": {"epochs": 8}}
    compute = {"cache_dir": cache_dir, "progress": False}
    return (
        prepare(data, net, compute=compute),
        prepare(data, {**net, "any_subset": True}, compute=compute),
    )


def finetune_scorer(anys: Workbench, epochs: int) -> FinetuneScorer:
    """A fresh fine-tune scorer from an any-subset workbench's surrogate (caching in the
    cache in force, :mod:`placement.runtime`)."""
    return FinetuneScorer(
        anys.surrogate,
        anys.train,
        anys.val,
        train_config=TrainConfig(epochs=epochs, patience=epochs),
    )


def generated_model() -> dict[str, np.ndarray]:
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from tests.helpers import make_smpl_arrays

    return make_smpl_arrays()


def rate(fn, frames: int, min_seconds: float = 1.0) -> float:
    fn()  # warm up
    n, start = 0, time.perf_counter()
    while time.perf_counter() - start < min_seconds:
        fn()
        n += 1
    return n * frames / (time.perf_counter() - start)


@torch.no_grad()
def full_mesh(model, rot, trans, idx):
    betas = torch.zeros(rot.shape[0], 10, dtype=rot.dtype)
    out = model(
        betas=betas, global_orient=rot[:, :1], body_pose=rot[:, 1:], transl=trans, pose2rot=False
    )
    return out.vertices[:, idx]
