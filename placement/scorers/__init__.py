"""Scorer plug-ins: ``masked`` (one trained surrogate, absent sites zeroed) and ``retrain``
(a fresh surrogate per candidate).  The contract is :class:`placement.core.scoring.Scorer`."""

from placement.core.scoring import Cost, ModelScorer, PoseModel, Scorer
from placement.scorers.masked import MaskedScorer
from placement.scorers.setup import ScorerSetup

__all__ = [
    "Cost",
    "MaskedScorer",
    "ModelScorer",
    "PoseModel",
    "RetrainScorer",
    "Scorer",
    "ScorerSetup",
]


def __getattr__(name: str):
    # the retrain scorer pulls in joblib and the training loop: import it when asked
    if name == "RetrainScorer":
        from placement.scorers.retrain import RetrainScorer

        return RetrainScorer
    raise AttributeError(f"module 'placement.scorers' has no attribute {name!r}")
