"""Names and units of the pose metrics: the one table reports, scorers and the CLI read.

The definitions are in :mod:`placement.metrics` and docs/reference.md §4.
"""

from __future__ import annotations

#: metric name -> unit, in the order reports show them.
METRICS: dict[str, str] = {
    "mse": "",
    "loc_rot_err": "deg",
    "global_rot_err": "deg",
    "sip_err": "deg",
    "ang_err": "deg",
    "pos_err": "cm",
    "jitter": "10^2 m/s^3",
}

#: how each unit is printed in tables and figures
UNIT_SYMBOLS: dict[str, str] = {"": "", "deg": "°", "cm": "cm", "10^2 m/s^3": "10² m/s³"}

#: the metrics a summary table shows (the CLI and :meth:`Selection.summary` alike)
SUMMARY_METRICS: tuple[str, ...] = (
    "loc_rot_err",
    "global_rot_err",
    "sip_err",
    "ang_err",
    "pos_err",
)


#: a scorer's ``robust`` when it drives every registered robust objective
EVERY_ROBUST = "all"


def robust_kinds() -> dict[str, str]:
    """The robust forms of an objective, written ``"KIND:metric"`` (``"cvar:loc_rot_err"``):
    the objectives registered under ``imuoptimize.objectives``
    (:mod:`placement.scorers.objectives`), name -> summary."""
    from placement.core import registry

    return {n: registry.load("objective", n).summary for n in registry.names("objective")}


def split_objective(objective: str) -> tuple[str | None, str]:
    """``"cvar:loc_rot_err"`` -> ``("cvar", "loc_rot_err")``; a plain metric -> ``(None, it)``."""
    kind, sep, metric = objective.rpartition(":")
    return (kind if sep else None), metric


def check_objective(objective: str, robust: frozenset[str] | set[str] | str = frozenset()) -> None:
    """Refuse an objective that is neither a metric nor a robust form this scorer supports
    (``robust``: the forms it computes, or :data:`EVERY_ROBUST`)."""
    from placement.core.errors import InputError

    kind, metric = split_objective(objective)
    kinds = robust_kinds() if kind is not None else {}
    if metric not in METRICS or (kind is not None and kind not in kinds):
        forms = ", ".join(f"{k}:METRIC" for k in (kinds or robust_kinds()))
        raise InputError(
            f"unknown objective {objective!r}; metrics: {', '.join(METRICS)}; robust forms: {forms}"
        )
    if kind is not None and robust != EVERY_ROBUST and kind not in robust:
        can = f"it computes {', '.join(sorted(robust))}" if robust else "it computes none"
        raise InputError(
            f"this scorer cannot compute the robust objective {objective!r} ({can}); the "
            f"built-in masked, fine-tune and retrain scorers compute every robust form"
        )


def unit_symbol(metric: str) -> str:
    """Printed unit of a metric or robust objective (``"°"`` for degrees)."""
    return UNIT_SYMBOLS[METRICS[split_objective(metric)[1]]]
