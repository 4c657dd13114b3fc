"""Plug-in registry: strategies and surrogates are found by name through entry points.

The built-in plug-ins are registered in ``pyproject.toml`` exactly as a third party would
register theirs::

    [project.entry-points."imuoptimize.strategies"]
    mine = "my_package.module:MyStrategy"

Entry points are read lazily, the first time a name is asked for, so importing ``placement``
never imports a plug-in.
"""

from __future__ import annotations

from functools import cache
from importlib.metadata import EntryPoint, entry_points

GROUPS = {
    "strategy": "imuoptimize.strategies",
    "surrogate": "imuoptimize.surrogates",
}


@cache
def available(kind: str) -> dict[str, EntryPoint]:
    """Registered plug-ins of a kind (``"strategy"`` or ``"surrogate"``), by name."""
    if kind not in GROUPS:
        raise ValueError(f"unknown plug-in kind {kind!r}; kinds: {', '.join(GROUPS)}")
    return {ep.name: ep for ep in entry_points(group=GROUPS[kind])}


def names(kind: str) -> list[str]:
    return sorted(available(kind))


def load(kind: str, name: str):
    """The class registered as ``name``.

    Raises
    ------
    KeyError
        Naming the registered alternatives; or saying the package is not installed when
        no plug-in at all is registered.
    """
    eps = available(kind)
    if name not in eps:
        if not eps:
            raise KeyError(
                f"no {kind} plug-ins are registered: install the package first "
                f"(pip install -e .) so its entry points exist"
            )
        raise KeyError(f"unknown {kind} {name!r}; registered: {', '.join(sorted(eps))}")
    return eps[name].load()
