"""Robust objectives (``"cvar:M"``, ``"drop_mean:M"``, ``"drop_worst:M"``, or any registered
one, :mod:`placement.scorers.objectives`) of one trained model on its windows: what the retrain
and fine-tune scorers add to their metrics.

The masked scorer computes the same quantities in its own batched pass
(:meth:`placement.scorers.masked.MaskedScorer.per_window`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from placement.core.metric_names import split_objective
from placement.core.scoring import PoseModel
from placement.data.windows import Windows
from placement.metrics import per_window_errors
from placement.scorers import objectives
from surrogates.evaluation import predict_batched


@torch.no_grad()
def robust_objective(
    model: PoseModel,
    windows: Windows,
    objective: str,
    sensors: Sequence[int],
    batch_size: int = 256,
) -> float:
    """The robust ``objective`` of ``model`` on ``windows`` (as the model sees them).

    Parameters
    ----------
    model : PoseModel
    windows : Windows
        The model's inputs: its own sites (a retrained model) or the masked pool (a fine-tuned
        one).
    objective : str
        ``"KIND:metric"``.
    sensors : sequence of int
        Positions on the windows' site axis of the placement's sensors (the ones a drop
        objective removes one at a time).
    """
    kind, metric = split_objective(objective)
    if kind is None:
        raise ValueError(f"{objective!r} is not a robust objective")
    robust = objectives.load(kind)
    x, y = windows.x, windows.y

    def errors(features: torch.Tensor) -> np.ndarray:
        pred = predict_batched(model, features.flatten(-2), batch_size)
        return per_window_errors(pred, y.to(pred.device), fps=windows.fps)[metric].cpu().numpy()

    dropped = []
    for p in sensors if robust.drops else ():
        without = x.clone()
        without[:, :, p] = 0.0
        dropped.append(errors(without))
    return float(robust.per_window(errors(x), dropped).mean(dtype=np.float64))
