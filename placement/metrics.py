"""Pose-error metrics (DIP / TransPose evaluators and the IMUOptimize paper; docs/reference.md §4).

All functions take local joint rotations ``(B, T, 24, 3, 3)``.  Each metric is averaged over
frames and joints within a sequence (window), then over sequences.

====================  ======  ==========================================================
name                  unit    definition
====================  ======  ==========================================================
``mse``               --      mean squared error of the 3x3 local rotation matrices
``loc_rot_err``       deg     angle between predicted and true local rotations, 24 joints
``global_rot_err``    deg     angle between global rotations, 24 joints, root included
``sip_err``           deg     global angle over hips and shoulders [1, 2, 16, 17], with the
                              ignored-joint convention (below)
``ang_err``           deg     global angle over all 24 joints, ignored-joint convention
``pos_err``           cm      root-aligned joint position distance, ignored-joint convention
``jitter``            10² m/s³  mean ‖third difference · fps³‖ of predicted joint positions,
                              ignored-joint convention (TransPose's and PIP's evaluators)
====================  ======  ==========================================================

Ignored-joint convention: the local rotations of the root, ankles, feet, wrists and hands
(:data:`IGNORED_JOINTS`) are set to identity in prediction and truth before global rotations
are computed, so the errors are root-relative and ignore the hard-to-see extremities.

Angles are ``atan2(|v|, tr(M) - 1)`` of the relative rotation ``M = P^T T``, ``v`` its
skew part (``2 sin θ``) and ``tr(M) - 1`` its ``2 cos θ``, in float64: identical rotations
score exactly 0 and small angles keep their digits, where ``acos((tr - 1) / 2)`` loses half
of them near 0 (about 0.007° for identical float32 rotations).
"""

from __future__ import annotations

import math
from collections.abc import Collection

import torch

from placement.body.base import BodyModel
from placement.body.skeleton import Skeleton
from placement.compute import metric_dtype
from placement.core.metric_names import METRICS

__all__ = [
    "IGNORED_JOINTS",
    "METRICS",
    "SIP_JOINTS",
    "per_window_errors",
    "pose_errors",
    "truth_kinematics",
]

IGNORED_JOINTS = (0, 7, 8, 10, 11, 20, 21, 22, 23)
SIP_JOINTS = (1, 2, 16, 17)

_DEG = 180.0 / math.pi
#: Frames per metrics block (windows x frames x leading dimensions).
_BLOCK_FRAMES = 8192
#: which metrics need the prediction's kinematics as is, and which under the convention
_KINEMATIC_METRICS = {
    "plain": frozenset({"global_rot_err"}),
    "ignored": frozenset({"sip_err", "ang_err", "pos_err", "jitter"}),
}


def needs_kinematics(metrics: Collection[str] | None = None) -> bool:
    """Whether any of ``metrics`` (default: every metric) needs the prediction's forward
    kinematics; the local-rotation metrics do not."""
    wanted = set(METRICS) if metrics is None else set(metrics)
    return any(names & wanted for names in _KINEMATIC_METRICS.values())


def _check_shape(x: torch.Tensor, name: str) -> None:
    if x.ndim < 5 or x.shape[-3:] != (24, 3, 3):
        raise ValueError(f"{name} must be (B, T, 24, 3, 3) local rotations; got {tuple(x.shape)}")


def _component_major(local: torch.Tensor, dtype: torch.dtype) -> torch.Tensor:
    """(..., 24, 3, 3) -> contiguous (24, 3, 3, F) of ``dtype``, F the flattened frames."""
    flat = local.reshape(-1, 24, 3, 3)
    out = torch.empty((24, 3, 3, flat.shape[0]), dtype=dtype, device=local.device)
    out.copy_(flat.movedim(0, -1))
    return out


def _set_ignored_identity(cm: torch.Tensor, joints=IGNORED_JOINTS) -> torch.Tensor:
    """Set ``joints`` of component-major rotations ``(24, 3, 3, ...)`` to identity."""
    if joints:
        eye = torch.eye(3, dtype=cm.dtype, device=cm.device)
        cm[list(joints)] = eye.reshape(3, 3, *([1] * (cm.ndim - 3)))
    return cm


def _angle_deg(r1: torch.Tensor, r2: torch.Tensor, trace: torch.Tensor | None = None):
    """Geodesic angle in degrees of component-major rotations ``(J, 3, 3, ...)``: reduces
    dims 1 and 2.  ``trace``: ``tr(r1^T r2)`` when the caller has it."""
    if trace is None:
        trace = (r1 * r2).sum(dim=(1, 2))

    def m(i: int, j: int) -> torch.Tensor:  # (r1^T r2)[i, j], summed over the rows
        return (r1[:, :, i] * r2[:, :, j]).sum(dim=1)

    skew = torch.stack((m(2, 1) - m(1, 2), m(0, 2) - m(2, 0), m(1, 0) - m(0, 1)))
    return torch.atan2(skew.square().sum(dim=0).sqrt(), trace - 1.0) * _DEG


def truth_kinematics(
    true: torch.Tensor, body: BodyModel | None = None, *, ignored=IGNORED_JOINTS
) -> dict:
    """The ground-truth side of :func:`per_window_errors`, to compute once and reuse.

    Holds, component-major (``(24, 3, 3, B*T)``, float64; float32 on MPS, on ``true``'s
    device), the local rotations, the global rotations with and without the ignored-joint
    convention (``ignored``: the joints set to identity), and the convention's joint
    positions ``(24, 3, B*T)``.
    """
    body = body or Skeleton()
    _check_shape(true, "true")
    if true.ndim != 5:
        raise ValueError(f"true must be (B, T, 24, 3, 3); got {tuple(true.shape)}")
    local = _component_major(true, metric_dtype(true))
    zero = torch.zeros(3, local.shape[-1], dtype=local.dtype, device=local.device)
    glob, _ = body.forward_kinematics_cm(local, zero)
    glob_i, joints_i = body.forward_kinematics_cm(
        _set_ignored_identity(local.clone(), ignored), zero
    )
    return {
        "ignored": tuple(ignored),
        "local": local,
        "sq": (local * local).sum(dim=(1, 2)),
        "glob": glob,
        "glob_i": glob_i,
        "joints_i": joints_i,
        "shape": tuple(true.shape[:2]),
    }


def _truth_block(truth: dict, start: int, count: int) -> dict:
    """Windows ``start .. start+count`` of a :func:`truth_kinematics` result."""
    t = truth["shape"][1]
    out = {
        k: v.narrow(-1, start * t, count * t)
        for k, v in truth.items()
        if k not in ("shape", "ignored")
    }
    out["shape"], out["ignored"] = (count, t), truth["ignored"]
    return out


def per_window_errors(
    pred: torch.Tensor,
    true: torch.Tensor | None,
    *,
    body: BodyModel | None = None,
    fps: float = 60.0,
    truth: dict | None = None,
    ignored=IGNORED_JOINTS,
    sip=SIP_JOINTS,
    metrics: Collection[str] | None = None,
) -> dict[str, torch.Tensor]:
    """Every metric of :data:`METRICS` (or those named in ``metrics``) per window.

    Parameters
    ----------
    pred : Tensor, shape (..., B, T, 24, 3, 3)
        Predicted local joint rotations; leading dimensions (e.g. one per candidate) are
        scored against the same truth at once.
    true : Tensor, shape (B, T, 24, 3, 3)
        True local rotations; may be ``None`` when ``truth`` is given.
    body : BodyModel, optional
        Skeleton used for global rotations and positions; a 1.70 m :class:`Skeleton` by default.
    fps : float
        Frame rate, for jitter.
    truth : dict, optional
        :func:`truth_kinematics` of ``true`` with the same body, reused across predictions.
    ignored, sip : tuple of int
        The ignored-joint convention's joints (set to identity in both) and the SIP joints;
        TransPose/PIP's by default (:mod:`placement.conventions` names other conventions).
    metrics : collection of str, optional
        Only these metrics (default: all).  The local-rotation metrics (``mse``,
        ``loc_rot_err``) need no forward kinematics, so a search scoring them alone skips
        most of the work; the values are those of the full computation.

    Returns
    -------
    dict of str to Tensor of shape (..., B), float32, on ``pred``'s device
    """
    want = tuple(METRICS) if metrics is None else tuple(metrics)
    unknown = sorted(set(want) - set(METRICS))
    if unknown:
        raise ValueError(f"unknown metrics {unknown}; metrics: {', '.join(METRICS)}")
    body = body or Skeleton()
    _check_shape(pred, "pred")
    if truth is None:
        if true is None:
            raise ValueError("give true rotations or their truth_kinematics")
        truth = truth_kinematics(true.to(pred.device), body, ignored=ignored)
    elif truth["ignored"] != tuple(ignored):
        raise ValueError(
            f"truth_kinematics were computed with ignored joints {truth['ignored']}, not "
            f"{tuple(ignored)}"
        )
    shape = truth["shape"]
    if tuple(pred.shape[-5:-3]) != shape:
        raise ValueError(
            f"pred and true must both be (B, T, 24, 3, 3); got {tuple(pred.shape)} and "
            f"{shape + (24, 3, 3)}"
        )
    # every metric is per window: blocks of windows give the same numbers and keep the float64
    # intermediates in cache
    n, t = shape
    lead = pred.shape[:-5]
    step = max(1, _BLOCK_FRAMES // max(1, t * math.prod(lead)))
    blocks = [
        _errors(
            pred.narrow(-5, i, min(step, n - i)),
            body,
            fps,
            _truth_block(truth, i, min(step, n - i)),
            tuple(sip),
            frozenset(want),
        )
        for i in range(0, n, step)
    ]
    return {k: torch.cat([b[k] for b in blocks], dim=-1).float() for k in want}


def _errors(
    pred: torch.Tensor,
    body: BodyModel,
    fps: float,
    truth: dict,
    sip: tuple = SIP_JOINTS,
    want: frozenset[str] = frozenset(METRICS),
) -> dict[str, torch.Tensor]:
    """The metrics in ``want`` on one block of windows, component-major inside: each 3x3
    reduction runs over the leading axes, vectorised along the frames."""
    lead = pred.shape[:-5]
    b, t = pred.shape[-5:-3]
    c = math.prod(lead)
    frames = c * b * t
    true = truth["local"][..., None, :]  # (24, 3, 3, 1, b*t): broadcast over candidates
    # slot 0: the prediction as is (local metrics; global angles and jitter); slot 1: under the
    # ignored-joint convention (SIP, angle and position errors); one kinematic pass over the
    # slots whose metrics are wanted
    need = [v for v, names in _KINEMATIC_METRICS.items() if names & want]
    both = torch.empty(
        (24, 3, 3, 1 + ("ignored" in need), frames), dtype=truth["local"].dtype, device=pred.device
    )
    both[..., 0, :].copy_(pred.reshape(-1, 24, 3, 3).movedim(0, -1))
    p = both[..., 0, :].view(24, 3, 3, c, b * t)
    slot = {v: i for i, v in enumerate(need)}  # position in the kinematic pass
    if "ignored" in need:
        both[..., 1, :] = both[..., 0, :]
        _set_ignored_identity(both[..., 1, :], truth["ignored"])
    if need:
        rows = both if len(need) == both.shape[3] else both[..., 1:, :].contiguous()
        zero = torch.zeros(3, len(need) * frames, dtype=both.dtype, device=both.device)
        glob, joints = body.forward_kinematics_cm(rows.view(24, 3, 3, -1), zero)
        glob = glob.view(24, 3, 3, len(need), c, b * t)
        joints = joints.view(24, 3, len(need), c, b * t)

    def per_window(v: torch.Tensor) -> torch.Tensor:  # (joints, c, b*t) -> lead + (b,)
        return v.view(v.shape[0], c, b, -1).mean(dim=(0, 3)).reshape(*lead, b)

    out = {}
    if want & {"mse", "loc_rot_err"}:
        trace = (p * true).sum(dim=(1, 2))  # (24, c, b*t)
        if "mse" in want:
            # |P - T|^2 = |P|^2 + |T|^2 - 2 tr(P^T T): the squared error from the same product
            sq = (p * p).sum(dim=(1, 2)) + truth["sq"][:, None, :] - 2.0 * trace
            out["mse"] = per_window(sq / 9.0)
        if "loc_rot_err" in want:
            out["loc_rot_err"] = per_window(_angle_deg(p, true, trace))
    if "global_rot_err" in want:
        g = glob[..., slot["plain"], :, :]
        out["global_rot_err"] = per_window(_angle_deg(g, truth["glob"][..., None, :]))
    if want & {"sip_err", "ang_err"}:
        ang = _angle_deg(glob[..., slot["ignored"], :, :], truth["glob_i"][..., None, :])
        if "sip_err" in want:
            out["sip_err"] = per_window(ang[list(sip)])
        if "ang_err" in want:
            out["ang_err"] = per_window(ang)
    if "pos_err" in want:
        # vector norms over axis 1 by hand: torch's norm over a non-innermost axis measured 30x
        # slower
        d = joints[:, :, slot["ignored"]] - truth["joints_i"][:, :, None, :]
        out["pos_err"] = per_window((d * d).sum(dim=1).sqrt() * 100.0)
    if "jitter" in want and t >= 4:
        # on the filled prediction, as TransPose's and PIP's evaluators measure it
        jp = joints[:, :, slot["ignored"]].reshape(24, 3, c, b, t)
        f = [jp.narrow(-1, i, t - 3) for i in range(4)]
        third = (f[3] - 3 * f[2] + 3 * f[1] - f[0]) * fps**3
        speed = (third * third).sum(dim=1).sqrt()
        out["jitter"] = speed.mean(dim=(0, 3)).reshape(*lead, b) / 100.0
    elif "jitter" in want:
        out["jitter"] = torch.full((*lead, b), float("nan"), dtype=both.dtype, device=both.device)
    return out


def pose_errors(pred: torch.Tensor, true: torch.Tensor | None, **kwargs) -> dict[str, float]:
    """Mean of :func:`per_window_errors` over windows, as plain floats."""
    return {k: float(v.mean()) for k, v in per_window_errors(pred, true, **kwargs).items()}
