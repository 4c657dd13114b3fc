"""Where imuoptimize keeps what it computed: trained surrogates, synthesised IMUs, metrics."""

from __future__ import annotations

import os
from pathlib import Path

from placement.core.errors import InputError


def default_cache_dir() -> Path:
    """``$IMUOPT_CACHE`` or ``~/.cache/imuoptimize``."""
    return Path(os.environ.get("IMUOPT_CACHE", Path.home() / ".cache" / "imuoptimize"))


def resolve_cache_dir(cache_dir: str | Path | None) -> Path | None:
    """The cache folder to use: ``None`` -> the default, ``""`` -> no cache (``None``).

    Raises
    ------
    InputError
        When the path exists but is not a folder (checked before any work is done).
    """
    if cache_dir == "":
        return None
    path = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    if path.exists() and not path.is_dir():
        source = "IMUOPT_CACHE" if cache_dir is None and "IMUOPT_CACHE" in os.environ else "cache"
        raise InputError(
            f"the {source} path {str(path)!r} is a file, not a folder; point it at a folder "
            f"(--cache-dir DIR or IMUOPT_CACHE=DIR) or '' to disable caching"
        )
    return path
