"""What a run settles once at its entry point and every layer below reads, instead of a
parameter threaded through each call: whether progress bars are shown.

``placement.api.run`` and ``prepare`` set it from the run's ``compute`` section; the public
entry points that take ``progress=`` (a strategy's ``select``, ``train_surrogate``, ``fit``,
``verify``, ``selection_stability``, ``nested_path``, ``train_bundle``) set it for their own
call.  Anything else, a dataset loader called on its own for instance, follows the setting
around it::

    from placement import runtime

    with runtime.settings(progress=True):
        dataset = bvh_dataset("captures/")

The setting is a :class:`contextvars.ContextVar`, so it holds per thread and per task; work
sent to other processes (executors) runs with the defaults, without bars.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from contextvars import ContextVar
from dataclasses import dataclass, fields, replace

__all__ = ["Runtime", "bars", "current", "settings"]


@dataclass(frozen=True)
class Runtime:
    """The settings in force.

    Parameters
    ----------
    progress : bool
        Show progress bars (tqdm) for long loops: data synthesis, training epochs, searches,
        verification rungs, resamples.
    """

    progress: bool = False


_DEFAULT = Runtime()
_CURRENT: ContextVar[Runtime | None] = ContextVar("imuoptimize_runtime", default=None)


def current() -> Runtime:
    """The settings in force here."""
    return _CURRENT.get() or _DEFAULT


@contextlib.contextmanager
def settings(**changes) -> Iterator[Runtime]:
    """Change settings for the block; a value of ``None`` keeps the one in force.

    Raises
    ------
    TypeError
        For a name that is not a :class:`Runtime` field.
    """
    known = {f.name for f in fields(Runtime)}
    unknown = sorted(set(changes) - known)
    if unknown:
        raise TypeError(f"unknown runtime settings {unknown}; known: {', '.join(sorted(known))}")
    token = _CURRENT.set(replace(current(), **{k: v for k, v in changes.items() if v is not None}))
    try:
        yield current()
    finally:
        _CURRENT.reset(token)


def bars(progress: bool | None = None) -> bool:
    """Whether to show progress bars: ``progress`` where an entry point was given one, else
    the setting in force."""
    return current().progress if progress is None else bool(progress)
