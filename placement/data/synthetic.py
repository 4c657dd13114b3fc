"""The built-in synthetic activity dataset: works with no downloads."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from placement import runtime
from placement.body.pools import pool_from_spec
from placement.body.skeleton import Skeleton
from placement.core.errors import InputError
from placement.core.sites import SMPL_SITES, SitePool
from placement.data.activities import ACTIVITIES
from placement.data.dataset_cache import cached
from placement.data.datasets import PoseDataset, from_motions
from placement.data.extended_activities import EXPLORATION_ACTIVITIES, EXTENDED_ACTIVITIES
from placement.data.generator import ALL_ACTIVITIES, generate_motion

#: Named activity sets for ``synthetic_dataset(activities=...)``.
ACTIVITY_SETS: dict[str, tuple[str, ...]] = {
    "activities": tuple(ACTIVITIES),
    "extended": tuple(EXTENDED_ACTIVITIES),
    "all": tuple(ACTIVITIES) + tuple(EXTENDED_ACTIVITIES),
    # one set per exploration activity (sets join with "+": "all+free_clips")
    **{name: (name,) for name in EXPLORATION_ACTIVITIES},
}


def synthetic_dataset(
    n_subjects: int = 10,
    trials: int = 2,
    duration: float = 6.0,
    activities: Sequence[str] | str | None = None,
    *,
    seed: int = 0,
    smoothing: int = 1,
    noise_deg: float = 4.0,
    pool: SitePool | str = SMPL_SITES,
    mirror: bool = False,
    cache_dir: str | Path | None = "",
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
    activities : sequence of str or str, optional
        Names from :data:`placement.data.generator.ALL_ACTIVITIES`, or a set of
        :data:`ACTIVITY_SETS`: ``"activities"`` (the 13 parametric ones, the default),
        ``"extended"`` (jumps, spins, floor work, free motion, transitions), ``"all"`` (both)
        or ``"explore"`` (range-of-motion exploration), or sets joined by ``+``
        (``"all+explore"``).
    seed : int
        Everything is determined by it.
    smoothing : int
        Finite-difference half-width for acceleration (1 = paper, 4 = TransPose).
    noise_deg : float
        Independent smooth per-joint variation, degrees.
    pool : SitePool or str
        Sites to synthesise, or a pool name: ``"joints"``, ``"surface"``, ``"surface:N"``
        (:func:`placement.body.pools.pool_from_spec`).
    mirror : bool
        Also add every motion mirrored left/right (:meth:`placement.body.motion.Motion.mirrored`),
        as the same subject, so a split never separates a motion from its mirror image.
    cache_dir : path, optional
        Keep the dataset under ``CACHE/datasets/synthetic/`` and read it from there next
        time, keyed by these parameters and the generating code
        (:mod:`placement.data.dataset_cache`); ``None``: the cache in force
        (:mod:`placement.runtime`: a run's ``compute.cache_dir``, else the default folder),
        ``""`` (the default here): no cache.

    Returns
    -------
    PoseDataset
        ``n_subjects * len(activities) * trials`` recordings (twice that mirrored) labelled by
        subject and activity.
    """
    pool = pool_from_spec(pool)
    activities = activity_list(activities)
    if n_subjects < 1 or trials < 1 or duration <= 0:
        raise InputError(
            f"n_subjects and trials must be >= 1 and duration > 0; got n_subjects={n_subjects}, "
            f"trials={trials}, duration={duration}"
        )

    def make() -> PoseDataset:
        motions, bodies = _motions(n_subjects, trials, duration, activities, seed, noise_deg,
                                   mirror)  # fmt: skip
        return from_motions(motions, bodies, pool, smoothing=smoothing, name="synthetic")

    params = {"n_subjects": n_subjects, "trials": trials, "duration": duration,
              "activities": activities, "seed": seed, "smoothing": smoothing,
              "noise_deg": noise_deg, "mirror": mirror}  # fmt: skip
    with runtime.settings(cache_dir=cache_dir):
        return cached("synthetic", params, pool, make)


def activity_list(activities: Sequence[str] | str | None) -> list[str]:
    """Activity names from a list, a set of :data:`ACTIVITY_SETS` or sets joined by ``+``
    (default: the parametric activities); an unknown name is refused, naming the known."""
    if isinstance(activities, str):  # a set, or sets joined by "+" ("all+explore")
        for name in activities.split("+"):
            if name not in ACTIVITY_SETS:
                raise KeyError(
                    f"unknown activity set {name!r}; sets: {', '.join(ACTIVITY_SETS)}, joined "
                    f"by '+' (or give a list of activity names)"
                )
        activities = [a for name in activities.split("+") for a in ACTIVITY_SETS[name]]
    activities = list(activities or ACTIVITIES)
    for a in activities:
        if a not in ALL_ACTIVITIES:
            raise KeyError(f"unknown activity {a!r}; activities: {', '.join(ALL_ACTIVITIES)}")
    return activities


def _motions(n_subjects, trials, duration, activities, seed, noise_deg, mirror):
    """The generated motions (mirrored too, with ``mirror``) and each subject's body."""
    rng = np.random.default_rng(seed)
    bodies = {f"s{i:02d}": Skeleton.random(rng) for i in range(n_subjects)}
    jobs = [(s, b, a) for s, b in bodies.items() for a in activities for _ in range(trials)]
    motions = [
        generate_motion(a, body, rng, duration=duration, subject=s, noise_deg=noise_deg)
        for s, body, a in tqdm(
            jobs, desc="generate motion", disable=not runtime.bars(), leave=False
        )
    ]
    if mirror:
        motions += [m.mirrored() for m in motions]
    return motions, bodies
