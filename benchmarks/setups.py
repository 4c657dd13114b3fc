"""The small setups the scorer and strategy benchmarks share: the quick benchmark's data and
network, trained once as a full-pool and once as an any-subset surrogate."""

from __future__ import annotations

from placement.api import Workbench, prepare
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


def finetune_scorer(anys: Workbench, epochs: int, cache_dir) -> FinetuneScorer:
    """A fresh fine-tune scorer from an any-subset workbench's surrogate."""
    return FinetuneScorer(
        anys.surrogate,
        anys.train,
        anys.val,
        train_config=TrainConfig(epochs=epochs, patience=epochs),
        cache_dir=cache_dir,
    )
