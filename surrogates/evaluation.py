"""Inference over many windows: batched prediction and metrics of a trained surrogate."""

from __future__ import annotations

import copy

import torch

from placement.conventions import DEFAULT_CONVENTION, MetricConvention, convention_errors
from placement.core.scoring import PoseModel
from placement.data.windows import Windows
from placement.runtime import Runtime

__all__ = ["evaluate", "inference_copy", "model_device", "model_dtype", "predict_batched"]


def model_device(model: PoseModel) -> torch.device:
    """The device a model's parameters live on (the CPU for a model without parameters)."""
    params = getattr(model, "parameters", None)
    if params is not None:
        for p in params():
            return p.device
    return torch.device(getattr(model, "device", "cpu"))


def model_dtype(model: PoseModel) -> torch.dtype:
    """The dtype of a model's floating-point parameters (float32 for a model without any)."""
    params = getattr(model, "parameters", None)
    if params is not None:
        for p in params():
            if p.is_floating_point():
                return p.dtype
    return torch.float32


def inference_copy(model: PoseModel, precision: str = "fp32") -> PoseModel:
    """The model to run inference with at ``precision``.

    ``"fp32"`` gives the model itself.  ``"bf16"`` and ``"fp16"`` give an eval-mode copy of a
    :class:`torch.nn.Module` with its weights in that dtype, so the whole network (its fused
    inference kernels included) runs in it: on a CPU with AMX the small Transformer's
    forward pass takes a third of its fp32 time, where autocast (which turns torch's fused
    encoder path off) gave 1.7-2.1x (docs/performance.md).  The surrogate's output and the
    rotation maths after it stay float32.  A model that is not a module is returned as is
    (:func:`predict_batched` autocasts it).
    """
    if precision == "fp32" or not isinstance(model, torch.nn.Module):
        return model
    dtype = torch.bfloat16 if precision == "bf16" else torch.float16
    return copy.deepcopy(model).to(dtype).eval()


@torch.no_grad()
def predict_batched(
    model: PoseModel, x: torch.Tensor, batch_size: int = 256, *, precision: str = "fp32"
) -> torch.Tensor:
    """``model.predict`` over ``x`` of shape (N, T, S*12) in batches -> (N, T, 24, 3, 3).

    Each batch is moved to the model's device (and cast to its dtype: a model from
    :func:`inference_copy` runs in its own precision; otherwise ``precision`` autocasts);
    the result stays there, float32.
    """
    dev, dtype = model_device(model), model_dtype(model)
    with Runtime.resolve(dev, precision if dtype == torch.float32 else "fp32").autocast():
        out = [
            model.predict(x[i : i + batch_size].to(dev, dtype))
            for i in range(0, len(x), batch_size)
        ]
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
