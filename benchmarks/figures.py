"""Figures of the harness: body diagrams, error against k, cost against quality."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import torch
from matplotlib.ticker import MaxNLocator
from scipy.spatial.transform import Rotation

from placement.body.skeleton import Skeleton
from placement.core.sites import JOINT_NAMES, PARENTS
from placement.plotting import new_figure


def _front_pose() -> np.ndarray:
    """Joint positions of a standing body, arms slightly out, front view (24, 3)."""
    rot = np.tile(np.eye(3), (1, 24, 1, 1))
    rot[0, 16] = Rotation.from_euler("z", -70, degrees=True).as_matrix()
    rot[0, 17] = Rotation.from_euler("z", 70, degrees=True).as_matrix()
    _, joints = Skeleton().forward_kinematics(
        torch.tensor(rot), torch.zeros(1, 3, dtype=torch.float64)
    )
    return joints[0].numpy()


def body_diagram(panels: Mapping[str, Sequence[str]], path: str | Path, title: str = "") -> Path:
    """Front view of the skeleton with each panel's chosen sites marked (one panel each).

    ``panels`` maps a panel title (e.g. a strategy) to SMPL joint names.
    """
    j = _front_pose()
    u, v = j[:, 0], j[:, 1]  # the subject faces the viewer: their left (+x) is on the right
    fig = new_figure(figsize=(2.2 * len(panels), 3.6))
    axes = fig.subplots(1, len(panels), squeeze=False)
    for ax, (name, sites) in zip(axes[0], panels.items()):
        for k in range(1, 24):
            ax.plot(u[[PARENTS[k], k]], v[[PARENTS[k], k]], color="0.6", lw=2)
        idx = [JOINT_NAMES.index(s) for s in sites if s in JOINT_NAMES]
        ax.scatter(u[idx], v[idx], s=70, color="tab:orange", edgecolor="k", zorder=3)
        ax.set_title(name, fontsize=9)
        ax.set_aspect("equal")
        ax.axis("off")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    return Path(path)


def _finish(fig, ax, path, xlabel: str, ylabel: str, title: str) -> Path:
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    return Path(path)


def error_vs_k(
    curves: Mapping[str, Sequence[tuple[int, float, float]]],
    references: Mapping[str, float],
    path: str | Path,
    ylabel: str,
    title: str = "",
) -> Path:
    """One line per strategy: (k, mean, CI half-width); references as horizontal lines."""
    fig = new_figure(figsize=(5.5, 3.6))
    ax = fig.subplots()
    for name, pts in sorted(curves.items()):
        pts = sorted(pts)
        k = [p[0] for p in pts]
        m = np.array([p[1] for p in pts])
        h = np.nan_to_num(np.array([p[2] for p in pts]))
        ax.errorbar(k, m, yerr=h, marker="o", capsize=3, label=name)
    for i, (name, value) in enumerate(sorted(references.items())):
        ax.axhline(value, ls="--", lw=1, color=f"C{(i + 5) % 10}", label=name)
    return _finish(fig, ax, path, "sensors k", ylabel, title)


def cost_vs_quality(
    points: Mapping[str, Sequence[tuple[float, float]]],
    path: str | Path,
    xlabel: str,
    ylabel: str,
    title: str = "",
) -> Path:
    """Scatter of (search cost, retrained error) per strategy."""
    fig = new_figure(figsize=(5.5, 3.6))
    ax = fig.subplots()
    for name, pts in sorted(points.items()):
        ax.scatter([p[0] for p in pts], [p[1] for p in pts], label=name, s=40)
    ax.set_xscale("symlog")
    return _finish(fig, ax, path, xlabel, ylabel, title)


def learning_curves(
    curves: Mapping[str, Sequence[float]], path: str | Path, title: str = ""
) -> Path:
    """Validation loss per epoch, one line per retrained placement: a curve still falling at
    its last epoch says the retraining budget was too small for it."""
    fig = new_figure(figsize=(6.5, 3.8))
    ax = fig.subplots()
    for name, losses in sorted(curves.items()):
        ax.plot(range(1, len(losses) + 1), losses, marker=".", label=name)
    ax.set_yscale("log")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    return _finish(fig, ax, path, "epoch", "validation loss (MSE)", title)
