"""Fixed-length windows of IMU features and poses: what surrogates train and score on."""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from placement.core.sites import SitePool


@dataclass(frozen=True, eq=False)
class Windows:
    """Fixed-length windows ready for a surrogate.

    Attributes
    ----------
    x : Tensor, shape (N, W, S, 12)
        Features per site: 9 orientation entries then 3 scaled accelerations.
    y : Tensor, shape (N, W, 24, 3, 3)
        Local joint rotations.
    subjects, activities, sources : ndarray of str, shape (N,)
    pool : SitePool
    fps : float
    """

    x: torch.Tensor
    y: torch.Tensor
    subjects: np.ndarray
    activities: np.ndarray
    sources: np.ndarray
    pool: SitePool
    fps: float

    def __len__(self) -> int:
        return self.x.shape[0]

    @property
    def flat(self) -> torch.Tensor:
        """Features as (N, W, S*12), site i owning columns 12*i..12*i+11."""
        return self.x.flatten(-2)

    def select(self, index: np.ndarray | torch.Tensor) -> Windows:
        idx = np.asarray(index)
        t = torch.as_tensor(idx)
        return Windows(
            self.x[t],
            self.y[t],
            self.subjects[idx],
            self.activities[idx],
            self.sources[idx],
            self.pool,
            self.fps,
        )

    def with_sites(self, sites: Sequence[str]) -> Windows:
        """Only ``sites`` (in pool order), e.g. to train a surrogate on one candidate."""
        pool = self.pool.subset(sites)
        idx = torch.tensor([self.pool.index(n) for n in pool.names])
        return Windows(
            self.x[:, :, idx], self.y, self.subjects, self.activities, self.sources, pool, self.fps
        )

    def masked(self, sites: Sequence[str]) -> Windows:
        """The same pool with every site but ``sites`` zeroed (the masking convention), e.g. to
        fine-tune a whole-pool surrogate on one candidate."""
        keep = torch.tensor([n in set(sites) for n in self.pool.names], dtype=self.x.dtype)
        return Windows(
            self.x * keep[:, None],
            self.y,
            self.subjects,
            self.activities,
            self.sources,
            self.pool,
            self.fps,
        )

    @property
    def sequences(self) -> np.ndarray:
        """A label per window naming its subject and activity, shape (N,): the unit paired
        statistics resample (windows of one sequence are not independent)."""
        return np.char.add(np.char.add(self.subjects.astype(str), "/"), self.activities.astype(str))

    def where(self, activity: str | None = None, subject: str | None = None) -> Windows:
        keep = np.ones(len(self), dtype=bool)
        if activity is not None:
            keep &= self.activities == activity
        if subject is not None:
            keep &= self.subjects == subject
        return self.select(np.nonzero(keep)[0])

    def fingerprint(self) -> str:
        h = hashlib.sha1()
        h.update(self.x.numpy().tobytes())
        h.update(self.y.numpy().tobytes())
        h.update(",".join(self.pool.names).encode())
        return h.hexdigest()[:16]
