"""Metric conventions: the evaluation choices papers differ in, as named presets.

Published pose errors are comparable only under the same convention, and the field uses
several.  A :class:`MetricConvention` fixes three choices:

- **SIP joints**: the joints the SIP error averages over; hips and shoulders [1, 2, 16, 17]
  in DIP-IMU's, TransPose's and PIP's evaluators.
- **ignored joints and how they are filled**: the root, ankles, feet, wrists and hands
  [0, 7, 8, 10, 11, 20, 21, 22, 23] are not estimated from sparse IMUs.  TransPose and PIP set
  their local rotation to identity in both the prediction and the ground truth before
  forward kinematics (``"identity"``); copying the ground truth into the prediction
  (``"truth"``) instead makes those joints' local errors zero and moves the hands and feet to
  their true places; no ignored joints at all scores every joint as predicted.
- **averaging**: TransPose and PIP average each metric over the frames of a sequence, then
  over sequences (``"sequence"``: every sequence weighs the same, however long); averaging
  over windows (``"window"``) weighs sequences by their length, as this library's search
  objectives and paired statistics do (equal-length windows are their unit).

The default, ``"transpose"``, is TransPose's and PIP's evaluator convention.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from placement.body.base import BodyModel
from placement.compute import metric_dtype
from placement.core.errors import InputError
from placement.metrics import IGNORED_JOINTS, SIP_JOINTS, per_window_errors


@dataclass(frozen=True)
class MetricConvention:
    """How pose errors are computed and averaged (module docstring).

    Parameters
    ----------
    name : str
    sip_joints : tuple of int
    ignored_joints : tuple of int
    ignored_fill : {"identity", "truth"}
    average : {"sequence", "window"}
    """

    name: str
    sip_joints: tuple[int, ...] = SIP_JOINTS
    ignored_joints: tuple[int, ...] = IGNORED_JOINTS
    ignored_fill: str = "identity"
    average: str = "sequence"

    def __post_init__(self) -> None:
        if self.ignored_fill not in ("identity", "truth"):
            raise InputError(f"ignored_fill must be identity or truth; got {self.ignored_fill!r}")
        if self.average not in ("sequence", "window"):
            raise InputError(f"average must be sequence or window; got {self.average!r}")
        for j in (*self.sip_joints, *self.ignored_joints):
            if not 0 <= j < 24:
                raise InputError(f"joint indices must be in 0..23; got {j}")

    def describe(self) -> str:
        """One line for reports."""
        ignored = (
            "no ignored joints"
            if not self.ignored_joints
            else f"ignored joints {list(self.ignored_joints)} filled with {self.ignored_fill}"
        )
        return (
            f"metric convention {self.name!r}: SIP joints {list(self.sip_joints)}; {ignored}; "
            f"averaged per {self.average}"
            + (" then over sequences" if self.average == "sequence" else "")
        )


#: Named conventions; ``"transpose"`` (= ``"pip"``) is the default.
CONVENTIONS: dict[str, MetricConvention] = {
    "transpose": MetricConvention("transpose"),
    "pip": MetricConvention("pip"),
    "truth_fill": MetricConvention("truth_fill", ignored_fill="truth"),
    "all_joints": MetricConvention("all_joints", ignored_joints=()),
    "per_window": MetricConvention("per_window", average="window"),
}
DEFAULT_CONVENTION = "transpose"


def get_convention(convention: str | MetricConvention) -> MetricConvention:
    """A convention by name, or the one given."""
    if isinstance(convention, MetricConvention):
        return convention
    if convention not in CONVENTIONS:
        raise InputError(
            f"unknown metric convention {convention!r}; conventions: {', '.join(CONVENTIONS)}"
        )
    return CONVENTIONS[convention]


def convention_errors(
    pred: torch.Tensor,
    true: torch.Tensor,
    convention: str | MetricConvention = DEFAULT_CONVENTION,
    *,
    sequences: Sequence[str] | np.ndarray | None = None,
    body: BodyModel | None = None,
    fps: float = 60.0,
) -> dict[str, float]:
    """Every metric under ``convention``, averaged as it says.

    Parameters
    ----------
    pred, true : Tensor, shape (B, T, 24, 3, 3)
        Predicted and true local rotations of B windows.
    convention : str or MetricConvention
    sequences : array of str, shape (B,), optional
        The sequence each window belongs to (``Windows.sequences``), for ``"sequence"``
        averaging; every window its own sequence when omitted.
    body, fps
        As for :func:`placement.metrics.per_window_errors`.

    Returns
    -------
    dict of str to float
    """
    conv = get_convention(convention)
    ignored = conv.ignored_joints
    if conv.ignored_fill == "truth" and ignored:
        pred = pred.clone()
        pred[..., list(ignored), :, :] = true.to(pred.device)[..., list(ignored), :, :]
        ignored = ()
    per = per_window_errors(pred, true, body=body, fps=fps, ignored=ignored, sip=conv.sip_joints)
    if conv.average == "window" or sequences is None:
        return {k: float(v.mean()) for k, v in per.items()}
    seqs = np.asarray(sequences)
    if len(seqs) != pred.shape[-5]:
        raise InputError(
            f"sequences needs one label per window ({pred.shape[-5]}); got {len(seqs)}"
        )
    _, inverse = np.unique(seqs, return_inverse=True)
    index = torch.as_tensor(inverse, device=pred.device)
    dtype = metric_dtype(pred)  # float64 but on MPS
    counts = torch.bincount(index).to(dtype)
    out = {}
    for k, v in per.items():
        sums = torch.zeros(len(counts), dtype=dtype, device=v.device)
        sums.index_add_(0, index, v.to(dtype))
        out[k] = float((sums / counts).mean())
    return out
