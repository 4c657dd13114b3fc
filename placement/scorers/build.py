"""How a scorer plug-in is built from the run's sections, in the runtime in force.

A scorer plug-in is a :class:`~placement.core.scoring.Scorer` subclass with a classmethod
``from_sections(train, val, *, data, surrogate, scorer, **options)``: the main path's
training and validation windows, the run's :class:`~placement.sections.DataConfig`,
:class:`~placement.sections.SurrogateConfig` and :class:`~placement.sections.ScorerConfig`,
and the scorer's own options (``scorer.options``).  Where it computes, at which precision,
where it caches, where its jobs run and with which seeds is the runtime the entry point put in
force (:mod:`placement.runtime`; ``placement.api.prepare`` and ``run`` resolve the run's
``compute`` section and seed into it), so none of that is a parameter.

The functions here are what the built-in scorers are made of, for a plug-in to use alike:
:func:`whole_pool_surrogate`, :func:`own_training` and :func:`scoring_windows`.
:func:`placement.scorers.kinds.build_scorer` builds a registered kind.
"""

from __future__ import annotations

import weakref
from typing import TYPE_CHECKING, Any

from placement import runtime

if TYPE_CHECKING:
    from placement.data.windows import Windows
    from placement.sections import DataConfig, SurrogateConfig
    from surrogates.training import TrainConfig

__all__ = ["own_training", "scoring_windows", "surrogate_training", "whole_pool_surrogate"]


def whole_pool_surrogate(
    surrogate: SurrogateConfig, train: Windows, val: Windows, *, any_subset: bool | None = None
) -> tuple[Any, dict[str, Any]]:
    """Train (or load from the cache) the whole-pool surrogate a section describes.

    Parameters
    ----------
    surrogate : SurrogateConfig
        Architecture, preset, any-subset training, network overrides, training options.
    train, val : Windows
        Training and validation windows over the whole pool.
    any_subset : bool, optional
        Overrides the section's (the fine-tune scorer needs a supernet).

    Returns
    -------
    model, info
        The trained surrogate and its training record (``cached``, ``key``, losses), as
        :func:`surrogates.training.train_surrogate` returns them; trained with the runtime's
        device, precision, cache, bars and training seed (:attr:`Seeds.training
        <placement.runtime.Seeds.training>`).
    """
    from surrogates.training import train_surrogate

    return train_surrogate(  # its cache and bars: those in force
        surrogate.architecture,
        train,
        val,
        size=surrogate.size,
        any_subset=surrogate.any_subset if any_subset is None else any_subset,
        surrogate_params=dict(surrogate.network),
        train=surrogate_training(surrogate),
        seed=runtime.current().seeds.training,
    )


def surrogate_training(surrogate: SurrogateConfig) -> dict[str, Any]:
    """The :class:`~surrogates.training.TrainConfig` fields the whole-pool surrogate is
    trained with: the section's ``train`` at the runtime's precision, on its device."""
    rt = runtime.current()
    return {"precision": rt.precision, **surrogate.train, "device": str(rt.device)}


def own_training(options: dict[str, Any], **defaults: Any) -> TrainConfig:
    """The :class:`~surrogates.training.TrainConfig` of a scorer's own trainings (one per
    candidate, or a fine-tuning): ``options`` over ``defaults``, with the runtime's training
    seed, device and precision."""
    from surrogates.training import TrainConfig

    rt = runtime.current()
    return TrainConfig.from_dict(
        options, **defaults, seed=rt.seeds.training, device=str(rt.device),
        precision=rt.precision,
    )  # fmt: skip


#: validation windows -> {(sensors, draws, seed): those windows with the error model drawn}
_DRAWN: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def scoring_windows(val: Windows, data: DataConfig) -> Windows:
    """The validation windows as a scorer sees them: with ``data.draws`` draws of
    ``data.sensors``'s error model (seeded by :attr:`Seeds.draws
    <placement.runtime.Seeds.draws>`), or as they are without sensors.

    Drawn once per windows, sensors and seed: every scorer of a run (a verification builds
    several) scores the same readings."""
    sensors, draws = data.sensors, data.draws
    if sensors is None:
        return val
    seed = runtime.current().seeds.draws
    drawn = _DRAWN.setdefault(val, {})
    key = (repr(sensors), draws, seed)
    if key not in drawn:
        drawn[key] = val.with_errors(sensors, draws, seed)
    return drawn[key]
