"""The masked scorer: one trained surrogate; a candidate's absent sites are zeroed."""

from __future__ import annotations

from typing import Any

import torch

from placement.core.candidates import Candidate
from placement.core.scoring import ModelScorer, PoseModel
from placement.data.windows import Windows
from placement.metrics import pose_errors, truth_kinematics
from placement.scorers.setup import ScorerSetup
from surrogates.evaluation import predict_batched


class MaskedScorer(ModelScorer):
    """One trained surrogate; a candidate's absent sites are replaced by the zero baseline.

    Parameters
    ----------
    model : PoseModel
        A surrogate trained on the full pool (or with random subsets: ``any_subset``).
    windows : Windows
        Validation windows; their pool is the scorer's.
    objective : str
        Metric to minimise.
    batch_size : int
        Windows per forward pass.
    """

    name = "masked"

    def __init__(
        self,
        model: PoseModel,
        windows: Windows,
        objective: str = "loc_rot_err",
        batch_size: int = 256,
    ):
        super().__init__(windows.pool, objective)
        self.model = model
        self.windows = windows
        self.batch_size = batch_size
        self._truth = None  # ground-truth kinematics, computed on first use
        #: how the surrogate was obtained (set by :meth:`from_setup`)
        self.training: dict[str, Any] = {}

    @classmethod
    def from_setup(cls, setup: ScorerSetup, batch_size: int = 256) -> MaskedScorer:
        """Train (or load from the cache) one surrogate on the whole pool and score with it."""
        from surrogates.training import train_surrogate

        model, info = train_surrogate(
            setup.arch,
            setup.train,
            setup.val,
            size=setup.size,
            any_subset=setup.any_subset,
            surrogate_params=setup.surrogate_params,
            train=setup.train_config,
            seed=setup.seed,
            cache_dir=setup.cache_dir,
            progress=setup.progress,
        )
        scorer = cls(model, setup.val, objective=setup.objective, batch_size=batch_size)
        scorer.training = info
        if not info.get("cached"):
            scorer.cost.trainings += 1
        return scorer

    @property
    def surrogate_kind(self) -> str:
        """``"any-subset"`` when the surrogate was trained with random site masks, else
        ``"full-pool"`` (masking then puts it out of distribution)."""
        return "any-subset" if getattr(self.model, "any_subset", False) else "full-pool"

    def masked_inputs(self, candidate: Candidate, x: torch.Tensor | None = None) -> torch.Tensor:
        """(N, W, S*12) features with the candidate's absent sites zeroed."""
        x = self.windows.x if x is None else x
        keep = torch.as_tensor(candidate.mask, dtype=x.dtype)
        return (x * keep[:, None]).flatten(-2)

    def predict(self, candidate: Candidate) -> torch.Tensor:
        """(N, W, 24, 3, 3) predicted local rotations with only the candidate's sites."""
        return predict_batched(self.model, self.masked_inputs(candidate), self.batch_size)

    def _evaluate(self, candidates):
        if self._truth is None:
            self._truth = truth_kinematics(self.windows.y)
        return [
            pose_errors(self.predict(c), None, truth=self._truth, fps=self.windows.fps)
            for c in candidates
        ]

    def describe(self) -> dict:
        return {
            **super().describe(),
            "surrogate": self.surrogate_kind,
            "windows": len(self.windows),
        }
