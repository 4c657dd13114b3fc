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


def unit_symbol(metric: str) -> str:
    """Printed unit of a metric (``"°"`` for degrees)."""
    return UNIT_SYMBOLS[METRICS[metric]]
