"""From a chosen placement to a worn system: the deployment model's bundle and its export."""

from placement.deploy.bundle import Bundle, load_bundle, train_bundle

__all__ = ["Bundle", "load_bundle", "train_bundle"]
