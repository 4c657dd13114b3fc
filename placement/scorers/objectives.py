"""Robust objectives, ``"NAME:metric"`` (``"cvar:loc_rot_err"``): plug-ins that turn a
metric's per-window errors into the per-window values a search minimises.

An :class:`Objective` says whether it needs the errors with each of the placement's sensors
dropped (:attr:`~Objective.drops`) and combines them in :meth:`~Objective.per_window`; the
scorers do the evaluating (the masked scorer by masking, the retrain and fine-tune scorers by
zeroing the sensor in their own model's inputs), so a new objective works with every built-in
scorer.  Register one under the ``imuoptimize.objectives`` entry-point group;
:func:`placement.testing.check_objective_plugin` checks it.

The per-window values average to the objective, so paired statistics apply to it as to a
plain metric.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import ClassVar

import numpy as np

from placement.core import registry

__all__ = ["CVAR_TAIL", "CVaR", "DropMean", "DropWorst", "Objective", "load", "tail_weights"]

#: share of windows CVaR averages over (the worst ones)
CVAR_TAIL = 0.1


def tail_weights(values: np.ndarray, tail: float = CVAR_TAIL) -> np.ndarray:
    """Per-window values whose mean is the mean of the worst ``tail`` share of ``values`` (the
    empirical CVaR): the worst windows scaled by N / m, the others zero."""
    n = len(values)
    m = max(1, int(np.ceil(tail * n)))
    out = np.zeros_like(values, dtype=np.float64)
    worst = np.argsort(values)[n - m :]
    out[worst] = values[worst] * (n / m)
    return out


class Objective(ABC):
    """A robust form of a metric.

    Class attributes
    ----------------
    name : str
        The registered name, the ``NAME`` of ``"NAME:metric"``.
    summary : str
        One line: what it measures (``imuopt select --help``, error messages).
    drops : bool
        Whether :meth:`per_window` needs the errors with each sensor dropped.
    """

    name: ClassVar[str] = ""
    summary: ClassVar[str] = ""
    drops: ClassVar[bool] = False

    @abstractmethod
    def per_window(self, whole: np.ndarray, dropped: Sequence[np.ndarray]) -> np.ndarray:
        """The objective's per-window values, shape (N,), whose mean is the objective.

        Parameters
        ----------
        whole : ndarray, shape (N,)
            The metric per window with every sensor of the placement.
        dropped : sequence of ndarray, each (N,)
            With :attr:`drops`, the metric per window with each sensor dropped in turn (one
            array per sensor, zero reading); otherwise empty.
        """


class CVaR(Objective):
    """The mean of the worst 10 % of windows (over every error-model draw)."""

    name = "cvar"
    summary = "mean of the worst 10 % of windows (over every error-model draw)"
    tail = CVAR_TAIL

    def per_window(self, whole, dropped):
        return tail_weights(whole, self.tail)


class DropMean(Objective):
    """The mean over the placement's sensors of the error when that one sensor drops."""

    name = "drop_mean"
    summary = "mean over the placement's sensors of the error when that one sensor drops"
    drops = True

    def per_window(self, whole, dropped):
        return np.stack(dropped).mean(axis=0)


class DropWorst(Objective):
    """The error when the placement's most needed sensor drops (the drop that hurts most on
    average, window by window)."""

    name = "drop_worst"
    summary = "the error when the placement's most needed sensor drops"
    drops = True

    def per_window(self, whole, dropped):
        subs = np.stack(dropped)
        return subs[int(np.argmax(subs.mean(axis=1)))]


def load(name: str) -> Objective:
    """The registered objective ``name``, ready to use."""
    return registry.load("objective", name)()
