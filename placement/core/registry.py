"""Plug-in registry: strategies, surrogates, scorers, datasets, bodies, executors,
exporters and robust objectives are found by name through entry points.

The built-in plug-ins are registered in ``pyproject.toml`` exactly as a third party would
register theirs::

    [project.entry-points."imuoptimize.strategies"]
    mine = "my_package.module:MyStrategy"

Entry points are read lazily, the first time a name is asked for, so importing ``placement``
never imports a plug-in.  :mod:`placement.testing` checks that a plug-in keeps its kind's
contract.
"""

from __future__ import annotations

from functools import cache
from importlib.metadata import EntryPoint, entry_points

from placement.core.errors import IncompatibleError

#: plug-in kind -> entry-point group
GROUPS = {
    "strategy": "imuoptimize.strategies",
    "surrogate": "imuoptimize.surrogates",
    "scorer": "imuoptimize.scorers",
    "dataset": "imuoptimize.datasets",
    "body": "imuoptimize.bodies",
    "executor": "imuoptimize.executors",
    "exporter": "imuoptimize.exporters",
    "objective": "imuoptimize.objectives",
}

#: the class attribute that must equal the registered name, per kind (checkpoints and
#: records store that attribute, and reloading looks it up by name)
NAME_ATTRIBUTE = {
    "strategy": "name",
    "surrogate": "arch",
    "scorer": "name",
    "executor": "name",
    "exporter": "name",
    "objective": "name",
}


@cache
def available(kind: str) -> dict[str, EntryPoint]:
    """Registered plug-ins of a kind (a key of :data:`GROUPS`), by name."""
    if kind not in GROUPS:
        raise ValueError(f"unknown plug-in kind {kind!r}; kinds: {', '.join(GROUPS)}")
    return {ep.name: ep for ep in entry_points(group=GROUPS[kind])}


def names(kind: str) -> list[str]:
    return sorted(available(kind))


def load(kind: str, name: str):
    """The object registered as ``name``.

    Raises
    ------
    KeyError
        Naming the registered alternatives; or saying the package is not installed when
        no plug-in at all is registered.
    IncompatibleError
        When the plug-in's own name attribute (``name`` of a strategy or scorer, ``arch`` of
        a surrogate) differs from its entry-point name: what it writes into results and
        checkpoints could not be loaded back by name.
    """
    eps = available(kind)
    if name not in eps:
        if not eps:
            raise KeyError(
                f"no {kind} plug-ins are registered: install the package first "
                f"(pip install -e .) so its entry points exist"
            )
        raise KeyError(f"unknown {kind} {name!r}; registered: {', '.join(sorted(eps))}")
    obj = eps[name].load()
    attr = NAME_ATTRIBUTE.get(kind)
    if attr is not None and getattr(obj, attr, None) != name:
        raise IncompatibleError(
            f"the {kind} plug-in registered as {name!r} ({eps[name].value}) has "
            f"{attr} = {getattr(obj, attr, None)!r}; set {attr} = {name!r} in the class or "
            f"register it under {getattr(obj, attr, None)!r}"
        )
    return obj
