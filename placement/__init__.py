"""imuoptimize: data-driven IMU placement.

Subpackages: :mod:`placement.core` (sites, candidates, constraints, selection, the scorer
contract, the registry), :mod:`placement.body` (body models, motion, IMU synthesis),
:mod:`placement.data` (datasets and sources), :mod:`placement.scorers`; at the top,
:mod:`placement.metrics`, :mod:`placement.evaluation.stats`, :mod:`placement.plotting`,
:mod:`placement.evaluation` (verification, stability, near-best, nested), :mod:`placement.testing`
and the API.

Heavy pieces are imported lazily so ``import placement`` stays cheap.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

_LAZY = {
    "select_sensors": "placement.run.api",
    "prepare": "placement.run.api",
    "load_dataset": "placement.run.api",
    "stability": "placement.run.api",
    "Windows": "placement.data.windows",
    "FinetuneScorer": "placement.scorers.finetune",
    "RetrainScorer": "placement.scorers.retrain",
    "paired_difference": "placement.evaluation.stats",
    "Site": "placement.core.sites",
    "SitePool": "placement.core.sites",
    "SMPL_SITES": "placement.core.sites",
    "PRESETS": "placement.core.sites",
    "Motion": "placement.body.motion",
    "Skeleton": "placement.body.skeleton",
    "IMU": "placement.body.imu",
    "synthesize": "placement.body.imu",
    "Candidate": "placement.core.candidates",
    "Constraints": "placement.core.constraints",
    "Group": "placement.core.constraints",
    "Selection": "placement.core.selection",
    "MaskedScorer": "placement.scorers",
    "Scorer": "placement.core.scoring",
    "PoseDataset": "placement.data.datasets",
    "from_arrays": "placement.data.datasets",
    "synthetic_dataset": "placement.data.synthetic",
    "pose_errors": "placement.metrics",
    "MetricConvention": "placement.conventions",
    "convention_errors": "placement.conventions",
    "generate_motion": "placement.data.generator",
    "deepmimic_dataset": "placement.data.deepmimic",
}

__all__ = sorted(_LAZY) + ["__version__"]


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'placement' has no attribute {name!r}")
