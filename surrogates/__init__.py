"""Surrogate pose models: IMU features of any candidate -> 24 local joint rotations."""

from .model import BiRNNSurrogate, PoseSurrogate, TransformerSurrogate
from .training import TrainConfig, fit

__all__ = ["PoseSurrogate", "BiRNNSurrogate", "TransformerSurrogate", "TrainConfig", "fit"]
