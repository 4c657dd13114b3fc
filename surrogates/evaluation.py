"""Inference over many windows: batched prediction and metrics of a trained surrogate."""

from __future__ import annotations

import torch

from placement.core.scoring import PoseModel
from placement.data.windows import Windows
from placement.metrics import pose_errors


@torch.no_grad()
def predict_batched(model: PoseModel, x: torch.Tensor, batch_size: int = 256) -> torch.Tensor:
    """``model.predict`` over ``x`` of shape (N, T, S*12) in batches -> (N, T, 24, 3, 3)."""
    return torch.cat([model.predict(x[i : i + batch_size]) for i in range(0, len(x), batch_size)])


def evaluate(model: PoseModel, windows: Windows, batch_size: int = 256) -> dict[str, float]:
    """Metrics (:data:`placement.metrics.METRICS`) of a trained surrogate on ``windows``, every
    site present (e.g. held-out test windows, or real IMUs over the same pool)."""
    pred = predict_batched(model, windows.flat, batch_size)
    return pose_errors(pred, windows.y, fps=windows.fps)
