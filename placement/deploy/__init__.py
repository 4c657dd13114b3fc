"""From a chosen placement to a worn system: the deployment model's bundle and its export
(the names below are imported on first use: :mod:`placement.core.lazy`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from placement.core.lazy import lazy_attributes

if TYPE_CHECKING:
    from placement.deploy.bundle import Bundle, load_bundle, train_bundle

__all__ = ["Bundle", "load_bundle", "train_bundle"]

__getattr__ = lazy_attributes(__name__, dict.fromkeys(__all__, "bundle"))
