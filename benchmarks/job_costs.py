"""What one job of each kind the executors run costs: its seconds on one thread (a cluster
worker's share) and the megabytes it carries, when its arguments travel whole with it and as
local workers and submitit send them shared (windows stored once, read from disk).

Run by ``python -m benchmarks.perf --sections executors``; each kind's job function is called
here, in this process, on the main job's data, on the arguments a worker rebuilds from what it
is sent shared (stored windows reopened, a scorer without what it derived).
"""

from __future__ import annotations

import copy
import pickle
import tempfile
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

from benchmarks.config import from_dict
from benchmarks.harness import _validate_job
from benchmarks.strategy_quality import _one_run
from placement.compute import torch_threads
from placement.evaluation.nested import _best_of_size
from placement.evaluation.stability import _one_resample
from placement.executors import _store_shared
from placement.run.config import ComputeConfig, RunConfig, SearchProblem, StrategyConfig
from placement.scorers.retrain import _train_and_score
from placement.testing import interacting_scorer
from strategies.ablation import AblationStrategy

K = 6


def job_costs(wb, sites: list[str], epochs: int) -> list[tuple[str, float, float, float]]:
    """``(kind, seconds, MB carried whole, MB carried shared)`` for one job of each kind on
    ``wb``'s data, trainings of ``epochs`` epochs, placements of ``sites`` (six of them) and
    searches for ``K`` sites."""
    s = wb.sections["surrogate"]
    arch, net = s.architecture, dict(s.network)
    retrain = wb.build_scorer("retrain", epochs=epochs)
    run = RunConfig(
        surrogate=replace(s, train={"epochs": epochs}), problem=SearchProblem(k=K),
        strategy=StrategyConfig("ablation"), compute=ComputeConfig(device="cpu", cache_dir=""),
    )  # fmt: skip
    grid = from_dict({
        "name": "job-costs", "architectures": [arch], "strategies": ["ablation"], "k": [K],
        "retrain": {"epochs": epochs}, "surrogate_params": {arch: net},
        "datasets": [{"name": "synthetic", "source": "synthetic"}],
    })  # fmt: skip
    wb.scorer.clear_cache()
    wb.scorer.truth()  # derived by the nested path's forward search before its jobs go
    kinds: list[tuple[str, Callable[..., Any], tuple]] = [
        (f"a retraining (the retrain scorer, a verification rung): {K} sites, {epochs} epochs",
         _train_and_score, (arch, s.size, net,
                            retrain.train_config, retrain.train, retrain.val, 1, None,
                            retrain.objective, sites)),
        (f"a stability resample: a bootstrap training of {epochs} epochs, then ablation for "
         f"k={K}", _one_resample, (0, run, wb.train, wb.val)),
        (f"a nested path's size: ablation for k={K} on the masked scorer", _best_of_size,
         (AblationStrategy(), wb.scorer, K, None, None, 0, False)),
        (f"a benchmark grid's validation retraining: {K} sites, {epochs} epochs, tested per "
         "group", _validate_job, (grid, grid.datasets[0], arch, tuple(sites), 0, 1,
                                  wb.train, wb.val, wb.test, None)),
        (f"a strategy-quality run: forward + swap for k={K} on the interacting oracle",
         _one_run, (interacting_scorer(), "forward", "swap", K, 0, 450)),
    ]  # fmt: skip
    out = []
    with tempfile.TemporaryDirectory() as store:
        for kind, fn, args in kinds:
            whole = len(pickle.dumps(args)) / 2**20
            shared = _store_shared([args, args], Path(store))[0]  # as two jobs share them
            sent = len(pickle.dumps(shared)) / 2**20
            # what a worker rebuilds from them (a copy takes the same reduce path as a pickle)
            received = copy.deepcopy(shared)
            with torch_threads(1):
                start = time.perf_counter()
                fn(*received)
                seconds = time.perf_counter() - start
            out.append((kind, seconds, whole, sent))
    return out
