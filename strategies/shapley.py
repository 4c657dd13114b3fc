"""Shapley value sampling over site groups (Captum ShapleyValueSampling)."""

from __future__ import annotations

from captum.attr import ShapleyValueSampling

from .attribution import ceil_div, site_attributions
from .base import SearchContext, SearchResult, Strategy, choose_from_ranking


class ShapleyStrategy(Strategy):
    """Rank sites by sampled Shapley value of the surrogate's loss; keep the top k.

    Unlike one-shot ablation, which removes one site from the full set, a Shapley value
    averages a site's marginal contribution over random orders of adding sites, so redundant
    sites (two that carry the same information) share credit instead of both looking useless.
    The values of all sites sum to ``loss(no sites) - loss(all sites)``.

    Parameters
    ----------
    n_samples : int
        Random site permutations.
    perturbations_per_eval : int
        Perturbed inputs per forward pass.
    batch_size : int
    progress : bool
    """

    name = "shapley"
    summary = "Captum Shapley value sampling over sites: credit shared among redundant sites"
    cost_hint = "n_samples * ceil(S / perturbations_per_eval) + 1 forward passes per batch"

    def __init__(
        self,
        n_samples: int = 25,
        perturbations_per_eval: int = 8,
        batch_size: int = 64,
        progress: bool = False,
    ):
        self.n_samples = n_samples
        self.perturbations_per_eval = perturbations_per_eval
        self.batch_size = batch_size
        self.progress = progress

    def search(self, ctx: SearchContext) -> SearchResult:
        # captum draws its permutations from torch's global generator: seed it from the search
        import torch

        torch.manual_seed(int(ctx.rng.integers(2**31)))
        ppe = self.perturbations_per_eval
        importances, passes = site_attributions(
            ctx,
            ShapleyValueSampling,
            strategy=self.name,
            batch_size=self.batch_size,
            progress=self.progress,
            n_samples=self.n_samples,
            perturbations_per_eval=ppe,
            passes_per_batch=lambda groups: 1 + self.n_samples * ceil_div(groups, ppe),
        )
        ranking = sorted(importances, key=importances.get, reverse=True)
        cand = choose_from_ranking(ctx, ranking)
        return SearchResult(cand, importances, ranking, extra_cost={"forward_passes": passes})
