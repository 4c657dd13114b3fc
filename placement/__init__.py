"""imuoptimize core: sites, motion, body models, IMU synthesis, datasets, metrics, candidates,
scorers, selections and the public API.

Heavy pieces are imported lazily so ``import placement`` stays cheap.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

_LAZY = {
    "select_sensors": "placement.api",
    "prepare": "placement.api",
    "load_dataset": "placement.api",
    "Site": "placement.sites",
    "SitePool": "placement.sites",
    "SMPL_SITES": "placement.sites",
    "PRESETS": "placement.sites",
    "Motion": "placement.motion",
    "Skeleton": "placement.skeleton",
    "IMU": "placement.imu",
    "synthesize": "placement.imu",
    "Candidate": "placement.candidates",
    "Constraints": "placement.constraints",
    "Group": "placement.constraints",
    "Selection": "placement.selection",
    "MaskedScorer": "placement.scorers",
    "Scorer": "placement.scorers",
    "PoseDataset": "placement.datasets",
    "from_arrays": "placement.datasets",
    "synthetic_dataset": "placement.synthetic",
    "pose_errors": "placement.metrics",
}

__all__ = sorted(_LAZY) + ["__version__"]


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'placement' has no attribute {name!r}")
