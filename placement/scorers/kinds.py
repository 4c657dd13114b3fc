"""Building a registered scorer kind from the run's sections.

A scorer plug-in is a :class:`~placement.core.scoring.Scorer` subclass with a classmethod
``from_sections(train, val, *, data, surrogate, scorer, **options)``
(:mod:`placement.scorers.build`); :func:`build_scorer` calls it.  A plug-in written to the
earlier ``from_setup(setup, **options)`` contract is still built, with a
:class:`DeprecationWarning`.
"""

from __future__ import annotations

import inspect
import warnings
from typing import TYPE_CHECKING, Any

from placement import runtime
from placement.core import registry
from placement.core.scoring import Scorer
from placement.scorers.setup import ScorerSetup
from placement.sections import DataConfig, ScorerConfig, SurrogateConfig

if TYPE_CHECKING:
    from placement.data.windows import Windows

__all__ = ["SECTION_PARAMETERS", "build_scorer", "builder_signature"]

#: the parameters of ``from_sections`` the run fills in (the rest are the scorer's options)
SECTION_PARAMETERS = ("train", "val", "data", "surrogate", "scorer")


def builder_signature(cls: type[Scorer]) -> tuple[inspect.Signature, frozenset[str]]:
    """The signature of a scorer class's builder and the names in it the run fills in (the
    others are ``scorer.options``): ``from_sections``, or an earlier plug-in's
    ``from_setup``."""
    if _builds_from_sections(cls):
        return inspect.signature(cls.from_sections), frozenset(SECTION_PARAMETERS)
    return inspect.signature(cls.from_setup), frozenset({"setup"})


def build_scorer(
    kind: str | type[Scorer],
    train: Windows,
    val: Windows,
    *,
    data: DataConfig | None = None,
    surrogate: SurrogateConfig | None = None,
    scorer: ScorerConfig | None = None,
    **options: Any,
) -> Scorer:
    """A scorer of a registered ``kind`` (or a class) built from the sections, in the runtime
    in force, with ``scorer.options`` and then ``options``.

    Raises
    ------
    TypeError
        For a class with neither ``from_sections`` nor ``from_setup``.
    """
    cls = registry.load("scorer", kind) if isinstance(kind, str) else kind
    data = data or DataConfig()
    surrogate = surrogate or SurrogateConfig()
    scorer = scorer or ScorerConfig()
    options = {**scorer.options, **options}
    if _builds_from_sections(cls):
        return cls.from_sections(
            train, val, data=data, surrogate=surrogate, scorer=scorer, **options
        )
    if not hasattr(cls, "from_setup"):
        raise TypeError(
            f"scorer {cls.__name__} has no classmethod from_sections(train, val, *, data, "
            f"surrogate, scorer, **options) (placement.scorers.build)"
        )
    warnings.warn(
        f"scorer {cls.__name__} is built with from_setup(setup, ...); write "
        f"from_sections(train, val, *, data, surrogate, scorer, ...) instead "
        f"(placement.scorers.build): the runtime in force gives the device, cache and seeds",
        DeprecationWarning,
        stacklevel=2,
    )
    rt = runtime.current()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # warned once above
        setup = ScorerSetup.in_runtime(train, val, data, surrogate, scorer, rt)
    return cls.from_setup(setup, **options)


def _builds_from_sections(cls: type) -> bool:
    """Whether the class is built with ``from_sections``: it has one, and no ``from_setup``
    defined below it (a subclass of a built-in written to the earlier contract)."""

    def owner(name: str) -> type | None:
        return next((k for k in cls.__mro__ if name in vars(k)), None)

    sections, setup = owner("from_sections"), owner("from_setup")
    if sections is None:
        return False
    return setup is None or setup is sections or not issubclass(setup, sections)
