"""Inference over many windows: batched prediction and metrics of a trained surrogate."""

from __future__ import annotations

import torch

from placement.compute import autocast
from placement.conventions import DEFAULT_CONVENTION, MetricConvention, convention_errors
from placement.core.scoring import PoseModel
from placement.data.windows import Windows

__all__ = ["evaluate", "model_device", "predict_batched"]


def model_device(model: PoseModel) -> torch.device:
    """The device a model's parameters live on (the CPU for a model without parameters)."""
    params = getattr(model, "parameters", None)
    if params is not None:
        for p in params():
            return p.device
    return torch.device(getattr(model, "device", "cpu"))


@torch.no_grad()
def predict_batched(
    model: PoseModel, x: torch.Tensor, batch_size: int = 256, *, precision: str = "fp32"
) -> torch.Tensor:
    """``model.predict`` over ``x`` of shape (N, T, S*12) in batches -> (N, T, 24, 3, 3).

    Each batch is moved to the model's device; the result stays there, float32.
    """
    dev = model_device(model)
    with autocast(dev, precision):
        out = [model.predict(x[i : i + batch_size].to(dev)) for i in range(0, len(x), batch_size)]
    return torch.cat(out).float()


def evaluate(
    model: PoseModel,
    windows: Windows,
    batch_size: int = 256,
    *,
    precision: str = "fp32",
    convention: str | MetricConvention = DEFAULT_CONVENTION,
) -> dict[str, float]:
    """Metrics (:data:`placement.metrics.METRICS`) of a trained surrogate on ``windows``, every
    site present (e.g. held-out test windows, or real IMUs over the same pool), computed on
    the model's device under a metric ``convention`` (:mod:`placement.conventions`;
    TransPose/PIP's by default: averaged per sequence, then over sequences)."""
    pred = predict_batched(model, windows.flat, batch_size, precision=precision)
    return convention_errors(
        pred,
        windows.y.to(pred.device),
        convention,
        sequences=windows.sequences,
        fps=windows.fps,
    )
