"""Shipped contract checks for exporter plug-ins (the other kinds': :mod:`placement.testing`).

An exporter registered in the ``imuoptimize.exporters`` entry-point group is checked on a
small untrained bundle built here (no training, a few seconds)::

    from placement.deploy.checks import check_exporter_plugin
    check_exporter_plugin("mine")       # raises AssertionError naming the broken rule
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from placement.core import registry
from placement.core.errors import InputError
from placement.core.sites import SMPL_SITES
from placement.deploy.bundle import WEIGHTS, Bundle, mounting

#: the check bundle's sites
SITES = ("pelvis", "left_wrist", "right_knee")


def check_bundle(folder: str | Path) -> Bundle:
    """A small untrained Transformer bundle over :data:`SITES`, saved in ``folder`` (its
    check windows are random features; the checks compare files, not accuracy)."""
    from surrogates.model import build_surrogate

    model = build_surrogate("transformer", len(SITES), seed=0, d_model=16, layers=1, heads=2,
                            ff=32).eval()  # fmt: skip
    x = np.random.default_rng(0).standard_normal((4, 16, len(SITES) * 12)).astype(np.float32)
    bundle = Bundle(
        model=model, sites=SITES, mounting=mounting(SMPL_SITES, SITES), normalization="global",
        fps=60.0, window=16, convention="per_window", test={}, run={}, train={}, check=x,
    )  # fmt: skip
    bundle.save(folder)
    bundle.folder = Path(folder)
    return bundle


def check_exporter_describes_itself(name: str, params: dict | None = None) -> None:
    """The registered class is an :class:`~placement.deploy.export.Exporter` named ``name``,
    with a file suffix."""
    from placement.deploy.export import Exporter

    cls = registry.load("exporter", name)
    assert isinstance(cls, type) and issubclass(cls, Exporter), f"{name}: not an Exporter"
    assert cls.name == name and cls.suffix.startswith("."), f"{name}: suffix {cls.suffix!r}"


def check_exporter_matches_pytorch(name: str, params: dict | None = None) -> None:
    """The written file exists where the default output says and computes what PyTorch does
    on the check windows (within the export tolerance)."""
    from placement.deploy.export import TOLERANCE, export

    with tempfile.TemporaryDirectory() as tmp:
        bundle = check_bundle(tmp)
        done = export(bundle, name)
        path = Path(done["path"])
        assert path == Path(tmp) / f"model{registry.load('exporter', name).suffix}", path
        assert path.is_file() and done["max_abs_diff"] <= TOLERANCE, done


def check_exporter_spares_the_bundle(name: str, params: dict | None = None) -> None:
    """An export over one of the bundle's own files is refused and leaves it as it was."""
    from placement.deploy.export import export

    with tempfile.TemporaryDirectory() as tmp:
        bundle = check_bundle(tmp)
        before = (Path(tmp) / WEIGHTS).read_bytes()
        try:
            export(bundle, name, Path(tmp) / WEIGHTS)
        except InputError:
            pass
        else:
            raise AssertionError(f"{name}: an export over the bundle's weights was written")
        assert (Path(tmp) / WEIGHTS).read_bytes() == before


def exporter_checks() -> list[Callable]:
    return [
        check_exporter_describes_itself,
        check_exporter_matches_pytorch,
        check_exporter_spares_the_bundle,
    ]


def check_exporter_plugin(name: str, params: dict | None = None) -> None:
    """Run every exporter check on the registered exporter ``name``."""
    for check in exporter_checks():
        check(name, params)
