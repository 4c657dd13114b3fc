"""Test data and scorers built so that the right answer is known."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from placement import runtime
from placement.core.scoring import Scorer
from placement.core.sites import SitePool
from placement.metrics import METRICS
from placement.testing import SIGNAL_POOL, signal_dataset  # noqa: F401 (re-exported)

#: The repository's root folder.
ROOT = Path(__file__).resolve().parents[1]


def run_module(module: str, *args: str, tail: int = 4000) -> subprocess.CompletedProcess:
    """``python -m module args...`` in the repository's root, asserted to succeed (its last
    ``tail`` characters of stderr in the failure)."""
    done = subprocess.run(
        [sys.executable, "-m", module, *args], cwd=ROOT, capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr[-tail:]
    return done


class AdditiveScorer(Scorer):
    """A scorer with a known optimum: error = 100 - sum of the chosen sites' weights.

    Used where the search logic, not the pose model, is under test (e.g. several processes
    sharing one Optuna study).
    """

    name = "additive"

    def __init__(
        self, weights: Mapping[str, float] | None = None, pool: Sequence[str] = SIGNAL_POOL
    ):
        from placement.core.sites import SMPL_SITES

        super().__init__(SMPL_SITES.subset(pool) if not isinstance(pool, SitePool) else pool)
        self.weights = dict(weights or {n: float(i) for i, n in enumerate(self.pool.names)})

    def _evaluate(self, candidates):
        out = []
        for c in candidates:
            err = 100.0 - sum(self.weights[s] for s in c.sites)
            out.append({m: err for m in METRICS})
        return out


def make_smpl_arrays(n_vertices: int = 6890, seed: int = 0) -> dict[str, np.ndarray]:
    """A model in SMPL's format and size: 24 joints, 6,890 vertices scattered around the
    built-in skeleton, random shape and pose blend shapes, skinning weights and faces."""
    from placement.body.skeleton import Skeleton
    from placement.core.sites import PARENTS

    rng = np.random.default_rng(seed)
    joints = Skeleton().rest_joints() + np.array([0.0, 0.9, 0.0])
    v = n_vertices
    owner = np.arange(v) % 24
    offsets = rng.normal(0, 0.04, size=(v, 3))
    for j in range(24):  # centre each joint's vertices on it, so the regressor is exact
        offsets[owner == j] -= offsets[owner == j].mean(0)
    v_template = joints[owner] + offsets
    weights = np.zeros((v, 24))
    weights[np.arange(v), owner] = rng.uniform(0.6, 1.0, v)
    parent = np.array([max(PARENTS[j], 0) for j in owner])
    weights[np.arange(v), parent] += 1 - weights[np.arange(v), owner]
    j_reg = np.zeros((24, v))
    j_reg[owner, np.arange(v)] = 1.0 / np.bincount(owner)[owner]
    kintree = np.array([[2**32 - 1] + list(PARENTS[1:]), list(range(24))], dtype=np.int64)
    return {
        "v_template": v_template,
        "shapedirs": rng.normal(0, 0.01, size=(v, 3, 10)).astype(np.float32),
        "posedirs": rng.normal(0, 0.002, size=(v, 3, 207)).astype(np.float32),
        "J_regressor": j_reg,
        "weights": weights,
        "kintree_table": kintree,
        "f": rng.integers(0, v, size=(2 * v, 3)),
    }


def write_chumpy_pickle(arrays: dict[str, np.ndarray], path) -> None:
    """Write ``arrays`` as the original SMPL ``.pkl`` does: protocol 2, ``shapedirs`` and
    ``weights`` as chumpy ``Ch`` objects, ``J_regressor`` as a scipy CSC matrix."""
    import pickle
    import sys
    import types

    from scipy import sparse

    module = types.ModuleType("chumpy.ch")

    class Ch:  # pickled under chumpy's name; chumpy itself is never imported
        def __init__(self, x):
            self.x = x

        def __reduce__(self):
            import copyreg

            return (
                copyreg._reconstructor,
                (Ch, object, None),
                {"x": self.x, "_dirty_vars": set(), "_itr": None},
            )

    Ch.__module__, Ch.__qualname__ = "chumpy.ch", "Ch"
    module.Ch = Ch
    saved = {k: sys.modules.get(k) for k in ("chumpy", "chumpy.ch")}
    sys.modules["chumpy"] = types.ModuleType("chumpy")
    sys.modules["chumpy.ch"] = module
    try:
        data = dict(arrays)
        data["shapedirs"] = Ch(arrays["shapedirs"])
        data["weights"] = Ch(arrays["weights"])
        data["J_regressor"] = sparse.csc_matrix(arrays["J_regressor"])
        data["bs_style"], data["bs_type"] = "lbs", "lrotmin"
        with open(path, "wb") as f:
            pickle.dump(data, f, protocol=2)
    finally:
        for k, mod in saved.items():
            if mod is None:
                sys.modules.pop(k, None)
            else:
                sys.modules[k] = mod


class LockstepScorer(AdditiveScorer):
    """An :class:`AdditiveScorer` whose first ``rounds`` evaluations wait at a barrier shared
    with another process, so two workers interleave deterministically."""

    def __init__(self, barrier, rounds: int = 3, **kwargs):
        super().__init__(**kwargs)
        self.barrier, self.rounds = barrier, rounds

    def _evaluate(self, candidates):
        if self.rounds > 0:
            self.rounds -= 1
            self.barrier.wait(timeout=120)  # a deadlock fails loudly instead of hanging
        return super()._evaluate(candidates)


def shared_study_worker(journal: str, worker: int, barrier) -> None:
    """One of two processes searching one journal-backed Optuna study."""
    from strategies.optuna_search import OptunaStrategy

    OptunaStrategy(n_trials=20, storage=journal, study_name="shared", worker=worker).select(
        LockstepScorer(barrier), 3
    )


def interrupt_after(n_complete: int):
    """An Optuna callback that interrupts the study (as Ctrl-C would) once it holds
    ``n_complete`` complete trials: the run decides when, not a clock."""
    import optuna

    def interrupt(study, trial) -> None:
        if len(study.get_trials(states=(optuna.trial.TrialState.COMPLETE,))) >= n_complete:
            raise KeyboardInterrupt

    return interrupt


#: ``imuopt`` options for a tiny surrogate trained one epoch, quietly: a command line's test
#: checks the command, not the model
TINY_MODEL_ARGS = [
    "--set",
    "surrogate.train=" + '{"epochs": 1, "batch_size": 16}',
    "--set",
    "surrogate.network=" + '{"d_model": 16, "layers": 1, "heads": 2, "ff": 32}',
    "--quiet",
]


def uncached(make):
    """``make()`` with no cache in force (:mod:`placement.runtime`): the scorer or training it
    makes keeps nothing on disk, whatever the machine's default cache holds."""
    with runtime.settings(cache_dir=""):
        return make()
