"""Forward kinematics over a kinematic tree, shared by every body model.

Batched over frames.  Inside, rotations are laid out component-major, ``(J, 3, 3, N)``, and each
3x3 product is three fused multiply-adds over contiguous rows of N frames: on the CPU this
measured 2.5x faster than ``torch.matmul`` on ``(N, 3, 3)`` blocks, whose per-matrix overhead
dominates at this size (``python -m benchmarks.perf`` reports the synthesis rate).
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache

import torch


@lru_cache(maxsize=8)
def _ancestors(parents: tuple[int, ...]) -> torch.Tensor:
    """``A[j, k] = 1`` when bone ``k`` (k >= 1) lies on the chain from the root to joint ``j``."""
    n = len(parents)
    a = torch.zeros(n, n, dtype=torch.float64)
    for j in range(n):
        k = j
        while k > 0:
            a[j, k] = 1.0
            k = parents[k]
    return a


@lru_cache(maxsize=8)
def _runs(parents: tuple[int, ...]) -> tuple[tuple[int, int, slice | list[int]], ...]:
    """Joints 1.. in runs ``(start, stop, parents)`` whose parents all precede ``start``;
    the parents as a slice where they are one joint or consecutive joints, else a list."""
    runs, start = [], 1
    while start < len(parents):
        stop = start + 1
        while stop < len(parents) and parents[stop] < start:
            stop += 1
        par = list(parents[start:stop])
        if len(set(par)) == 1:
            idx: slice | list[int] = slice(par[0], par[0] + 1)  # broadcast over the run
        elif par == list(range(par[0], par[0] + len(par))):
            idx = slice(par[0], par[0] + len(par))
        else:
            idx = par
        runs.append((start, stop, idx))
        start = stop
    return tuple(runs)


def forward_kinematics(
    rotations: torch.Tensor,
    offsets: torch.Tensor,
    parents: Sequence[int],
    root: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Global rotations and joint positions from local rotations.

    Parameters
    ----------
    rotations : Tensor, shape (N, J, 3, 3)
        Local joint rotations; joint 0 is the root and ``parents[j] < j``.
    offsets : Tensor, shape (J, 3)
        Each joint's offset from its parent in the parent's frame at rest, metres (row 0 unused).
    parents : sequence of int
        Parent index per joint (``parents[0]`` is ignored).
    root : Tensor, shape (N, 3)
        Root joint position, metres.

    Returns
    -------
    global_rotations : Tensor, shape (N, J, 3, 3)
    joints : Tensor, shape (N, J, 3)
    """
    glob, joints = chain(to_component_major(rotations), offsets, parents, root.T)
    return from_component_major(glob), from_component_major(joints)


def to_component_major(x: torch.Tensor) -> torch.Tensor:
    """(N, J, ...) -> contiguous (J, ..., N)."""
    return x.movedim(0, -1).contiguous()


def from_component_major(x: torch.Tensor) -> torch.Tensor:
    """(J, ..., N) -> (N, J, ...) (a view)."""
    return x.movedim(-1, 0)


def matmul_cm(a: torch.Tensor, b: torch.Tensor, out: torch.Tensor | None = None) -> torch.Tensor:
    """Product of component-major 3x3 matrices ``(..., 3, 3, N)``."""
    if out is None:
        out = torch.empty(torch.broadcast_shapes(a.shape, b.shape), dtype=a.dtype, device=a.device)
    torch.mul(a[..., :, 0:1, :], b[..., 0:1, :, :], out=out)
    out.addcmul_(a[..., :, 1:2, :], b[..., 1:2, :, :])
    out.addcmul_(a[..., :, 2:3, :], b[..., 2:3, :, :])
    return out


def apply_cm(r: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Component-major rotation ``(..., 3, 3, N)`` applied to vectors ``(..., 3, N)``."""
    out = r[..., :, 0, :] * v[..., None, 0, :]
    out.addcmul_(r[..., :, 1, :], v[..., None, 1, :])
    return out.addcmul_(r[..., :, 2, :], v[..., None, 2, :])


def chain(
    local: torch.Tensor, offsets: torch.Tensor, parents: Sequence[int], root: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """:func:`forward_kinematics` in the component-major layout: ``local`` (J, 3, 3, N) and
    ``root`` (3, N) -> global rotations (J, 3, 3, N) and joints (J, 3, N)."""
    parents = tuple(int(p) for p in parents)
    glob = torch.empty_like(local)
    glob[0] = local[0]
    # a run of consecutive joints whose parents precede it is one batched product: SMPL's
    # order gives 8 runs for 23 joints, and each op's overhead, not its arithmetic, dominates
    # at a thousand frames (the same products as joint by joint, so bit-identical)
    for start, stop, par in _runs(parents):
        matmul_cm(glob[par], local[start:stop], out=glob[start:stop])
    parent_of = torch.tensor((0,) + parents[1:], device=local.device)
    # each bone's offset rotated into the world by its parent, then summed down the chains
    step = apply_cm(glob[parent_of], offsets.to(local)[..., None])  # (J, 3, N)
    anc = _ancestors(parents).to(device=local.device, dtype=local.dtype)
    joints = root[None] + torch.einsum("jk,kan->jan", anc, step)
    return glob, joints
