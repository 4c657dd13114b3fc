"""What the strategies are built from, beside the plug-ins themselves.

- :mod:`~strategies.helpers.attribution`: per-site Captum attribution of a trained surrogate
  (the ablation and Shapley strategies);
- :mod:`~strategies.helpers.screening`: ranking a greedy step's candidates on a subset of the
  windows (backward and forward elimination);
- :mod:`~strategies.helpers.subset_sampler`: the Optuna sampler for k-subsets;
- :mod:`~strategies.helpers.refine`: :class:`~strategies.helpers.refine.Refined`, the swap
  stage any strategy can end with.

These import from :mod:`strategies.base` and never from a plug-in module, so a plug-in can
use any of them.
"""
