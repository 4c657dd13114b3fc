"""Data sources: datasets, windows and splits, the synthetic activities, AMASS, DIP-IMU,
TotalCapture and DeepMimic loaders.

Each source is registered in the ``imuoptimize.datasets`` entry-point group (see
:func:`placement.run.api.load_dataset`); heavy loaders are imported only when used, and so are the
names below (:mod:`placement.core.lazy`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from placement.core.lazy import lazy_attributes

if TYPE_CHECKING:
    from placement.data.datasets import PoseDataset, Recording, from_arrays, from_motions
    from placement.data.windows import Windows

__all__ = ["PoseDataset", "Recording", "Windows", "from_arrays", "from_motions"]

__getattr__ = lazy_attributes(__name__, {
    "PoseDataset": "datasets", "Recording": "datasets", "from_arrays": "datasets",
    "from_motions": "datasets", "Windows": "windows",
})  # fmt: skip
