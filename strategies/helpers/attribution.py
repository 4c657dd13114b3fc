"""Per-site attribution of a trained surrogate with Captum, shared by ablation and Shapley.

Each site of the scorer's pool is one feature group (its 12 features; docs/reference.md §7: a
feature mask of shape (1, 1, S*12) holding ``arange(S*12) // 12``).  The forward is the per-example
loss (a scalar forward is silently wrong with ``perturbations_per_eval > 1``) and the targets
travel through ``additional_forward_args``.  Sites outside the search pool are zeroed first and
share one extra group whose attribution is dropped.
"""

from __future__ import annotations

import math

import torch
from tqdm.auto import tqdm

from placement.body.imu import FEATURES_PER_SITE
from placement.core.scoring import ModelScorer
from strategies.base import SearchContext, SearchResult, Strategy, choose_from_ranking
from surrogates.evaluation import model_device


def site_attributions(
    ctx: SearchContext,
    method,
    *,
    strategy: str,
    batch_size: int = 64,
    passes_per_batch=None,
    **attribute_kwargs,
) -> tuple[dict[str, float], int]:
    """Mean per-site attribution of the loss, sign flipped so that higher = more useful.

    Parameters
    ----------
    ctx : SearchContext
        Its scorer is a :class:`~placement.core.scoring.ModelScorer`; ``ctx.progress`` shows
        a bar over forward passes.
    method : type
        A Captum perturbation attribution class (``FeatureAblation``,
        ``ShapleyValueSampling``).
    strategy : str
        Name for error messages.
    batch_size : int
        Windows per ``attribute`` call.
    passes_per_batch : callable, optional
        ``n_groups -> forward passes`` for one call, to count cost.
    **attribute_kwargs
        Passed to ``attribute`` (e.g. ``perturbations_per_eval``, ``n_samples``).

    Returns
    -------
    importances : dict of str to float
        For each search-pool site, the mean loss *reduction* its presence brings.
    forward_passes : int
    """
    model, windows = ctx.scorer.model, ctx.scorer.windows
    dev = model_device(model)
    full = ctx.scorer.pool
    in_pool = torch.tensor([n in ctx.pool.names for n in full.names])
    n_in = int(in_pool.sum())
    group = torch.full((len(full),), n_in)
    group[in_pool] = torch.arange(n_in)
    n_groups = n_in + int((~in_pool).any())
    feature_mask = group.repeat_interleave(FEATURES_PER_SITE).view(1, 1, -1).to(dev)
    x = (windows.x * in_pool.to(windows.x.dtype)[:, None]).flatten(-2).to(dev)
    y = windows.y.to(dev)
    model.eval()
    explainer = method(model.loss_per_example)
    total = torch.zeros(n_groups, dtype=torch.float64)
    passes = 0
    n_batches = ceil_div(len(x), batch_size)
    per_batch = passes_per_batch(n_groups) if passes_per_batch else 1
    bar = tqdm(
        total=n_batches * per_batch,
        desc=strategy,
        unit="pass",
        disable=not ctx.progress,
        leave=False,
    )
    for i in range(0, len(x), batch_size):
        xb, yb = x[i : i + batch_size], y[i : i + batch_size]
        with torch.no_grad():
            attr = explainer.attribute(
                xb,
                baselines=0.0,
                feature_mask=feature_mask,
                additional_forward_args=(yb,),
                **attribute_kwargs,
            )
        per_group = torch.zeros(n_groups, dtype=torch.float64)
        # every feature of a group holds the group's attribution: read one per site
        # summed in float64 on the host: MPS has no float64
        per_group.index_add_(0, group, attr[:, 0, ::FEATURES_PER_SITE].cpu().double().sum(0))
        total -= per_group  # attribution is in loss units: presence lowers the loss
        passes += passes_per_batch(n_groups) if passes_per_batch else 0
        bar.update(per_batch)
    bar.close()
    pool_sites = [n for n in full.names if n in ctx.pool.names]
    importance = (total / len(x)).tolist()
    return {n: importance[i] for i, n in enumerate(pool_sites)}, passes


def ceil_div(a: int, b: int) -> int:
    return math.ceil(a / b)


class AttributionStrategy(Strategy):
    """Rank sites by a Captum attribution of the surrogate's loss; keep the top k that satisfy
    the constraints.  Subclasses set :attr:`method` and :meth:`passes_per_batch`."""

    method: type
    batch_size: int
    requires = ModelScorer

    def attribute_kwargs(self) -> dict:
        return {}

    def passes_per_batch(self, n_groups: int) -> int:
        raise NotImplementedError

    def search(self, ctx: SearchContext) -> SearchResult:
        importances, passes = site_attributions(
            ctx,
            self.method,
            strategy=self.name,
            batch_size=self.batch_size,
            passes_per_batch=self.passes_per_batch,
            **self.attribute_kwargs(),
        )
        ranking = sorted(importances, key=importances.get, reverse=True)
        cand = choose_from_ranking(ctx, ranking)
        return SearchResult(cand, importances, ranking, extra_cost={"forward_passes": passes})
