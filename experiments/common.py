"""What two experiments share: a benchmark config's dataset entry, loaded and split, and
per-window errors as JSON.  Configs are looked up here (experiments/configs) first."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from benchmarks.config import load_config
from benchmarks.harness import entry_windows

#: The experiments' own benchmark configs (not shipped with the package).
CONFIG_DIR = Path(__file__).parent / "configs"


def experiment_config(name_or_path: str):
    """A benchmark config: ``experiments/configs/NAME.toml``, else a path or a shipped name."""
    own = CONFIG_DIR / f"{name_or_path}.toml"
    return load_config(own if own.exists() else name_or_path)


def load_entry(config: str, entry: str, extra: str | None = None):
    """``(config, entry, dataset, (train, val, test) windows)`` of a benchmark config's
    dataset entry named ``entry``: its data split by :func:`benchmarks.harness.entry_windows`.
    ``extra`` requires the entry's ``train_extra`` to be that dataset spec."""
    cfg = experiment_config(config)
    fits = [d for d in cfg.datasets if extra is None or _extra_source(d) == extra]
    ds = next((d for d in fits if d.name == entry), None)
    if ds is None:
        names = ", ".join(d.name for d in fits)
        which = f" with {extra} training data" if extra else ""
        raise SystemExit(f"no entry {entry!r}{which} in {config}; entries: {names}")
    return cfg, ds, *entry_windows(cfg, ds)


def _extra_source(entry) -> str | None:
    return None if entry.train_extra is None else entry.train_extra.source


def errors_json(errors: dict) -> dict:
    """Nested ``{key: {group: {metric: array}}}`` errors as JSON-ready lists (5 decimals)."""
    return {
        str(k): {
            g: {m: np.asarray(x).round(5).tolist() for m, x in gm.items()} for g, gm in ge.items()
        }
        for k, ge in errors.items()
    }
