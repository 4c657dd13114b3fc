"""The IMUOptimize paper's strategy: one-shot Captum feature ablation of a trained surrogate."""

from __future__ import annotations

from dataclasses import dataclass

from captum.attr import FeatureAblation

from .base import check_positive_int
from .helpers.attribution import AttributionStrategy, ceil_div


@dataclass(eq=False, repr=False)
class AblationStrategy(AttributionStrategy):
    """Rank sites by FeatureAblation importance on the validation windows; keep the top k.

    A site's importance is the mean increase of the surrogate's loss when its 12 features are
    replaced by the zero baseline (all other sites present).

    Parameters
    ----------
    perturbations_per_eval : int
        Site groups ablated in one forward pass (memory against speed).
    batch_size : int
        Windows per attribution call.
    """

    name = "ablation"
    summary = "the paper's one-shot Captum feature ablation: rank sites by loss increase"
    cost_hint = "1 + S/perturbations_per_eval forward passes per batch; 1 scorer evaluation"

    method = FeatureAblation

    perturbations_per_eval: int = 4
    batch_size: int = 64

    def check_params(self) -> None:
        check_positive_int(self.perturbations_per_eval, "perturbations_per_eval")
        check_positive_int(self.batch_size, "batch_size")

    def attribute_kwargs(self) -> dict:
        return {"perturbations_per_eval": self.perturbations_per_eval}

    def passes_per_batch(self, n_groups: int) -> int:
        return 1 + ceil_div(n_groups, self.perturbations_per_eval)
