"""Optional dependencies: imported when a feature needs them, refused by name otherwise."""

from __future__ import annotations

import importlib
from types import ModuleType

from placement.core.errors import InputError


def require(module: str, extra: str, what: str) -> ModuleType:
    """``module``, or an :class:`InputError` saying that ``what`` needs it and which extra
    installs it (``pip install 'imuoptimize[extra]'``)."""
    try:
        return importlib.import_module(module)
    except ImportError:
        raise InputError(f"{what} needs {module}: pip install 'imuoptimize[{extra}]'") from None
