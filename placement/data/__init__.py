"""Data sources: datasets, windows and splits, the synthetic activities, AMASS, DIP-IMU,
TotalCapture and DeepMimic loaders.

Each source is registered in the ``imuoptimize.datasets`` entry-point group (see
:func:`placement.api.load_dataset`); heavy loaders are imported only when used.
"""

from placement.data.datasets import PoseDataset, Recording, from_arrays, from_motions
from placement.data.windows import Windows

__all__ = ["PoseDataset", "Recording", "Windows", "from_arrays", "from_motions"]
