"""The built-in synthetic activity dataset: works with no downloads."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .activities import ACTIVITIES, generate_motion
from .datasets import PoseDataset, from_motions
from .sites import SMPL_SITES, SitePool
from .skeleton import Skeleton


def synthetic_dataset(
    n_subjects: int = 10,
    trials: int = 2,
    duration: float = 6.0,
    activities: Sequence[str] | None = None,
    *,
    seed: int = 0,
    smoothing: int = 1,
    noise_deg: float = 4.0,
    pool: SitePool = SMPL_SITES,
) -> PoseDataset:
    """Generate subjects performing activities, and synthesise their IMUs.

    Parameters
    ----------
    n_subjects : int
        Distinct bodies (height and proportions drawn per subject).
    trials : int
        Randomised trials of each activity per subject.
    duration : float
        Seconds per trial (60 Hz).
    activities : sequence of str, optional
        Subset of :data:`placement.activities.ACTIVITIES`; all 13 by default.
    seed : int
        Everything is determined by it.
    smoothing : int
        Finite-difference half-width for acceleration (1 = paper, 4 = TransPose).
    noise_deg : float
        Independent smooth per-joint variation, degrees.
    pool : SitePool
        Sites to synthesise.

    Returns
    -------
    PoseDataset
        ``n_subjects * len(activities) * trials`` recordings labelled by subject and activity.
    """
    activities = list(activities or ACTIVITIES)
    for a in activities:
        if a not in ACTIVITIES:
            raise KeyError(f"unknown activity {a!r}; activities: {', '.join(ACTIVITIES)}")
    if n_subjects < 1 or trials < 1 or duration <= 0:
        raise ValueError("n_subjects and trials must be >= 1 and duration > 0")
    rng = np.random.default_rng(seed)
    bodies = {f"s{i:02d}": Skeleton.random(rng) for i in range(n_subjects)}
    motions = [
        generate_motion(a, body, rng, duration=duration, subject=s, noise_deg=noise_deg)
        for s, body in bodies.items()
        for a in activities
        for _ in range(trials)
    ]
    return from_motions(motions, bodies, pool, smoothing=smoothing, name="synthetic")
