"""The IMUOptimize paper's strategy: one-shot Captum feature ablation of a trained surrogate.

Each site is one feature group (its 12 features).  The forward returns the per-example loss
(REFERENCE §7: a scalar forward is silently wrong with ``perturbations_per_eval > 1``), and the
targets travel through ``additional_forward_args``.  A site's importance is the mean increase
of the loss when its features are replaced by the zero baseline.
"""

from __future__ import annotations

import torch
from captum.attr import FeatureAblation
from tqdm.auto import tqdm

from placement.imu import FEATURES_PER_SITE

from .base import SearchContext, SearchResult, Strategy, choose_from_ranking


class AblationStrategy(Strategy):
    """Rank sites by Captum FeatureAblation importance on the validation windows; keep the top k.

    Parameters
    ----------
    perturbations_per_eval : int
        Site groups ablated in one forward pass (memory against speed).
    batch_size : int
        Windows per attribution call.
    progress : bool
    """

    name = "ablation"
    summary = "the paper's one-shot Captum feature ablation: rank sites by loss increase"
    cost_hint = "1 + S forward passes over the validation windows; 1 scorer evaluation"

    def __init__(
        self, perturbations_per_eval: int = 4, batch_size: int = 64, progress: bool = False
    ):
        self.perturbations_per_eval = perturbations_per_eval
        self.batch_size = batch_size
        self.progress = progress

    def search(self, ctx: SearchContext) -> SearchResult:
        scorer = ctx.scorer
        model, windows = getattr(scorer, "model", None), getattr(scorer, "windows", None)
        if model is None or windows is None:
            raise TypeError(
                "the ablation strategy attributes a trained surrogate, so it needs a masked "
                f"scorer (got {type(scorer).__name__}); use scorer='masked'"
            )
        full = scorer.pool
        in_pool = torch.tensor([n in ctx.pool.names for n in full.names])
        group = torch.arange(len(full))
        group[~in_pool] = len(full)  # sites outside the search pool: zeroed, one ignored group
        feature_mask = group.repeat_interleave(FEATURES_PER_SITE).view(1, 1, -1)
        x = (windows.x * in_pool.to(windows.x.dtype)[:, None]).flatten(-2)
        y = windows.y
        model.eval()
        ablation = FeatureAblation(model.loss_per_example)
        total = torch.zeros(len(full) + 1, dtype=torch.float64)
        passes = 0
        batches = range(0, len(x), self.batch_size)
        for i in tqdm(batches, desc="ablation", disable=not self.progress, leave=False):
            xb, yb = x[i : i + self.batch_size], y[i : i + self.batch_size]
            with torch.no_grad():
                attr = ablation.attribute(
                    xb,
                    baselines=0.0,
                    feature_mask=feature_mask,
                    additional_forward_args=(yb,),
                    perturbations_per_eval=self.perturbations_per_eval,
                )
            # attribution = loss(x) - loss(ablated); every feature of a group holds the same value
            per_group = torch.zeros(len(full) + 1, dtype=torch.float64)
            per_group.index_add_(0, group, attr[:, 0, ::FEATURES_PER_SITE].double().sum(0))
            total -= per_group
            n_groups = int(in_pool.sum()) + int((~in_pool).any())
            passes += 1 + -(-n_groups // self.perturbations_per_eval)
        importance = (total[: len(full)] / len(x)).tolist()
        importances = {n: importance[i] for i, n in enumerate(full.names) if n in ctx.pool.names}
        ranking = sorted(importances, key=importances.get, reverse=True)
        cand = choose_from_ranking(ctx, ranking)
        ctx.evaluate([cand])
        return SearchResult(cand, importances, ranking, extra_cost={"forward_passes": passes})
