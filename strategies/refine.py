"""Moved to :mod:`strategies.helpers.refine`; this path keeps working, with a warning."""

import warnings

from strategies.helpers import refine as _moved


def __getattr__(name: str):
    value = getattr(_moved, name)  # an AttributeError names the new module
    warnings.warn(
        f"strategies.refine.{name} is now strategies.helpers.refine.{name}",
        DeprecationWarning,
        stacklevel=2,
    )
    return value
