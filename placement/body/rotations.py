"""Rotation helpers shared by the pipeline (torch, batched over leading dimensions)."""

from __future__ import annotations

import numpy as np
import torch

from placement.core.errors import InputError

#: How far ``R^T R`` may stray from identity, and ``det R`` from 1, for a rotation matrix.
ROTATION_TOLERANCE = 1e-3


def rotation_6d_to_matrix(d6: torch.Tensor) -> torch.Tensor:
    """Map the 6D representation (Zhou et al. 2019) to rotation matrices.

    Parameters
    ----------
    d6 : Tensor, shape (..., 6)
        Two 3-vectors, the first two columns of the rotation before orthonormalisation.

    Returns
    -------
    Tensor, shape (..., 3, 3)
    """
    # component-major inside, (6, N): each step is a vector operation over contiguous rows of
    # N rotations, 2.5x faster on the CPU than normalising (..., 3) blocks (measured)
    c = d6.reshape(-1, 6).T.contiguous()
    a1, a2 = c[:3], c[3:]
    b1 = a1 / (a1 * a1).sum(0, keepdim=True).sqrt().clamp_min(1e-12)
    u = a2 - (b1 * a2).sum(0, keepdim=True) * b1
    b2 = u / (u * u).sum(0, keepdim=True).sqrt().clamp_min(1e-12)
    b3 = torch.stack(
        (
            b1[1] * b2[2] - b1[2] * b2[1],
            b1[2] * b2[0] - b1[0] * b2[2],
            b1[0] * b2[1] - b1[1] * b2[0],
        )
    )
    # (row, column, N) with column j = b_j, back to (..., 3, 3)
    return torch.stack((b1, b2, b3), dim=1).permute(2, 0, 1).reshape(*d6.shape[:-1], 3, 3)


def rotation_angle(r: torch.Tensor) -> torch.Tensor:
    """Rotation angle in radians of rotation matrices ``(..., 3, 3)`` -> ``(...)``, as
    ``atan2(|v|, tr - 1)`` with ``v`` the skew part (``2 sin θ``): exact at 0, where
    ``acos((tr - 1) / 2)`` loses half its digits."""
    trace = r.diagonal(dim1=-2, dim2=-1).sum(-1)
    skew = torch.stack(
        (r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0], r[..., 1, 0] - r[..., 0, 1]),
        dim=-1,
    )
    return torch.atan2(torch.linalg.vector_norm(skew, dim=-1), trace - 1.0)


def angle_between(r1: torch.Tensor, r2: torch.Tensor) -> torch.Tensor:
    """Geodesic angle in radians between two batches of rotation matrices."""
    return rotation_angle(r1.transpose(-1, -2) @ r2)


def orthonormality_error(r: torch.Tensor) -> torch.Tensor:
    """Largest deviation of ``R^T R`` from identity, per matrix ``(..., 3, 3)`` -> ``(...)``."""
    eye = torch.eye(3, dtype=r.dtype, device=r.device)
    return (r.transpose(-1, -2) @ r - eye).abs().amax(dim=(-1, -2))


def check_rotation_matrices(
    r: np.ndarray,
    label: str,
    axes: tuple[str, ...] = (),
    tol: float = ROTATION_TOLERANCE,
) -> None:
    """Raise :class:`InputError` naming the first (frame, joint) that is not a rotation.

    Parameters
    ----------
    r : ndarray, shape (..., 3, 3)
    label : str
        The array's name in the message (e.g. ``"poses"``).
    axes : tuple of str
        Names of the leading axes (e.g. ``("frame", "joint")``) for the message.
    tol : float
        Allowed ``|R^T R - I|`` and ``|det R - 1|``.
    """
    r = np.asarray(r, dtype=np.float64)
    if r.size == 0:
        return
    err = np.abs(np.matmul(np.swapaxes(r, -1, -2), r) - np.eye(3)).max(axis=(-1, -2))
    bad = err + np.abs(np.linalg.det(r) - 1)
    if bad.max() > tol:
        where = np.unravel_index(np.argmax(bad), bad.shape)
        if len(axes) == len(where):
            at = ", ".join(f"{a} {int(i)}" for a, i in zip(axes, where))
        else:
            at = f"entry {tuple(int(i) for i in where)}"
        raise InputError(
            f"{label} are not all rotation matrices: {at} has "
            f"|R^T R - I| = {err[where]:.3g} and det = {np.linalg.det(r[where]):.3g} "
            f"(tolerance {tol:g}); pass proper rotations (e.g. from "
            f"scipy.spatial.transform.Rotation.as_matrix())"
        )
