"""Registered plug-ins by name, and a dataset spec's loader and path (``NAME[:PATH]``)."""

from __future__ import annotations

import inspect
import os
from typing import Any

from placement.core import registry
from placement.core.errors import InputError


def plugin(kind: str, name: str, spec: str | None = None, hint: str = "") -> Any:
    """A registered plug-in, or an :class:`InputError` naming the registered ones."""
    try:
        return registry.load(kind, name)
    except KeyError as exc:
        raise InputError(
            f"unknown {kind} {spec or name!r}; registered: {', '.join(registry.names(kind))}"
            + (f" ({hint})" if hint else "")
        ) from exc


def dataset_source(spec: str) -> tuple[Any, str]:
    """The registered loader for ``spec`` and its PATH part (``""`` when none).

    Raises
    ------
    InputError
        For an unknown source, or a PATH missing where the loader needs one (or given where
        it takes none).
    """
    if not isinstance(spec, str):
        raise InputError(f"a dataset is a spec string or a PoseDataset; got {type(spec).__name__}")
    kind, _, path = spec.partition(":")
    loader = plugin("dataset", kind, spec, "as NAME or NAME:PATH, or pass a PoseDataset")
    first = next(iter(inspect.signature(loader).parameters.values()), None)
    needs_path = (
        first is not None
        and first.default is inspect.Parameter.empty
        and first.kind
        in (
            inspect.Parameter.POSITIONAL_ONLY,
            inspect.Parameter.POSITIONAL_OR_KEYWORD,
        )
    )
    if needs_path and not path:
        raise InputError(f"dataset {kind!r} needs a path: use '{kind}:PATH'")
    if path and not needs_path:
        raise InputError(f"dataset {kind!r} takes no path; use '{kind}'")
    # a shell leaves "~" after "amass:" unexpanded
    return loader, os.path.expanduser(path) if path else path
