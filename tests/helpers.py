"""Test data and scorers built so that the right answer is known."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from placement.datasets import from_arrays
from placement.metrics import METRICS
from placement.scorers import Scorer
from placement.sites import SitePool

SIGNAL_POOL = ["pelvis", "spine3", "head", "left_wrist", "right_wrist", "left_knee",
               "right_knee", "left_foot"]  # fmt: skip


def signal_dataset(signal=("left_wrist", "right_knee"), shares: Sequence[int] | None = None,
                   n=60, t=24, seed=0, pool=SIGNAL_POOL):  # fmt: skip
    """A user-array dataset where only the sites in ``signal`` determine the pose.

    Joint j's local rotation is the orientation of one signal site: round-robin by default, or
    the first ``shares[0]`` joints from ``signal[0]``, the next ``shares[1]`` from
    ``signal[1]``, ...  Every other sensor reads independent random rotations and accelerations.
    """
    rng = np.random.default_rng(seed)
    s = len(pool)
    ori = Rotation.random(n * t * s, random_state=seed).as_matrix().reshape(n, t, s, 3, 3)
    acc = rng.normal(0, 5, size=(n, t, s, 3))
    idx = [pool.index(name) for name in signal]
    if shares is None:
        owner = [idx[j % len(idx)] for j in range(24)]
    else:
        assert sum(shares) == 24
        owner = [i for i, n_j in zip(idx, shares) for _ in range(n_j)]
    poses = np.stack([ori[:, :, owner[j]] for j in range(24)], axis=2)
    subjects = [f"p{i % 10}" for i in range(n)]
    return from_arrays(poses, pool, orientation=ori, acceleration=acc, subjects=subjects,
                       name="signal")  # fmt: skip


class AdditiveScorer(Scorer):
    """A scorer with a known optimum: error = 100 - sum of the chosen sites' weights.

    Used where the search logic, not the pose model, is under test (e.g. several processes
    sharing one Optuna study).
    """

    name = "additive"

    def __init__(self, weights: Mapping[str, float] | None = None,
                 pool: Sequence[str] = SIGNAL_POOL):  # fmt: skip
        from placement.sites import SMPL_SITES

        super().__init__(SMPL_SITES.subset(pool) if not isinstance(pool, SitePool) else pool)
        self.weights = dict(weights or {n: float(i) for i, n in enumerate(self.pool.names)})

    def _evaluate(self, candidates):
        out = []
        for c in candidates:
            err = 100.0 - sum(self.weights[s] for s in c.sites)
            out.append({m: err for m in METRICS})
        return out
