"""Where imuoptimize keeps what it computed: trained surrogates, synthesised IMUs, metrics."""

from __future__ import annotations

import os
from pathlib import Path


def default_cache_dir() -> Path:
    """``$IMUOPT_CACHE`` or ``~/.cache/imuoptimize``."""
    return Path(os.environ.get("IMUOPT_CACHE", Path.home() / ".cache" / "imuoptimize"))
