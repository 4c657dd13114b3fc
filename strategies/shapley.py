"""Shapley value sampling over site groups (Captum ShapleyValueSampling)."""

from __future__ import annotations

from dataclasses import dataclass

from captum.attr import ShapleyValueSampling

from placement.compute import seeded_cpu_rng

from .base import SearchContext, SearchResult, check_positive_int
from .helpers.attribution import AttributionStrategy, ceil_div


@dataclass(eq=False, repr=False)
class ShapleyStrategy(AttributionStrategy):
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
        Windows per attribution call.
    """

    name = "shapley"
    summary = "Captum Shapley value sampling over sites: credit shared among redundant sites"
    cost_hint = "n_samples * ceil(S / perturbations_per_eval) + 1 forward passes per batch"

    n_samples: int = 25
    perturbations_per_eval: int = 8
    batch_size: int = 64

    method = ShapleyValueSampling

    def check_params(self) -> None:
        check_positive_int(self.n_samples, "n_samples")
        check_positive_int(self.perturbations_per_eval, "perturbations_per_eval")
        check_positive_int(self.batch_size, "batch_size")

    def attribute_kwargs(self) -> dict:
        return {"n_samples": self.n_samples, "perturbations_per_eval": self.perturbations_per_eval}

    def passes_per_batch(self, n_groups: int) -> int:
        return 1 + self.n_samples * ceil_div(n_groups, self.perturbations_per_eval)

    def search(self, ctx: SearchContext) -> SearchResult:
        # captum draws its permutations from torch's global generator: seed a fork of it from
        # the search, so the caller's random state is untouched
        with seeded_cpu_rng(int(ctx.rng.integers(2**31))):
            return super().search(ctx)
