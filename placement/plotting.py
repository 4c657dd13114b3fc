"""Figures: stick-figure strips of motion and per-site importance bars."""

from __future__ import annotations

import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import torch

from placement.body.motion import Motion
from placement.body.skeleton import Skeleton
from placement.core.sites import JOINT_NAMES, PARENTS


def new_figure(**kwargs):
    """A figure that belongs to no pyplot window: drawing it never switches the caller's
    matplotlib backend or leaves figures open (it renders with Agg when saved)."""
    from matplotlib.figure import Figure

    return Figure(**kwargs)


def _saved(fig, path: str | Path | None, *, tight: bool = True):
    """``fig`` laid out (unless ``tight`` is off: a figure with hand-placed axes) and written
    to ``path`` when one is given, at the resolution every figure of the library uses."""
    if tight:
        fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig


def stick_figure_strip(
    motion: Motion,
    body: Skeleton | None = None,
    path: str | Path | None = None,
    *,
    n_frames: int = 8,
    views: Sequence[str] = ("front", "side"),
    highlight: Sequence[int] = (),
):
    """Draw evenly spaced frames of a motion as stick figures.

    Parameters
    ----------
    motion : Motion
    body : Skeleton, optional
        Defaults to a 1.70 m skeleton.
    path : path, optional
        Where to save a PNG.  The figure is returned either way.
    n_frames : int
        Frames in the strip (columns).
    views : sequence of {"front", "side"}
        One row per view.  The camera follows the body's heading so the figure always
        faces the viewer in the front view.
    highlight : sequence of int
        Joints to mark with a dot (e.g. chosen sensor sites).
    """
    body = body or Skeleton()
    rot = torch.from_numpy(motion.rotations).double()
    glob, joints = body.forward_kinematics(rot, torch.from_numpy(motion.translation).double())
    joints = joints.numpy()
    frames = np.linspace(0, motion.n_frames - 1, n_frames).round().astype(int)
    fig = new_figure(figsize=(1.6 * n_frames, 2.8 * len(views)))
    axes = fig.subplots(len(views), n_frames, squeeze=False)
    for col, f in enumerate(frames):
        fwd = glob[f, 0, :, 2].numpy()
        heading = np.arctan2(fwd[0], fwd[2])
        for row, view in enumerate(views):
            ax = axes[row, col]
            p = joints[f] - joints[f, 0] * np.array([1, 0, 1])
            c, s = np.cos(heading), np.sin(heading)
            lateral = p[:, 0] * c - p[:, 2] * s  # subject's left
            depth = p[:, 0] * s + p[:, 2] * c  # subject's forward
            # front: facing the viewer, so the subject's left is on the viewer's right
            u = lateral if view == "front" else depth
            for j in range(1, len(PARENTS)):
                colour = "tab:blue" if "left" in _side(j) else "tab:red" if _side(j) else "k"
                ax.plot(u[[PARENTS[j], j]], p[[PARENTS[j], j], 1], color=colour, lw=2)
            if len(highlight):
                ax.plot(u[list(highlight)], p[list(highlight), 1], "o", color="orange", ms=5)
            ax.axhline(0, color="0.7", lw=0.8)
            ax.set_xlim(-1.0, 1.0)
            ax.set_ylim(-0.05, 2.1)
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_yticks([])
            if row == 0:
                ax.set_title(f"{f / motion.fps:.1f} s", fontsize=8)
            if col == 0:
                ax.set_ylabel(view)
    fig.suptitle(f"{motion.activity} ({motion.subject}; blue = left, red = right)", fontsize=10)
    return _saved(fig, path)


def pose_animation(
    rotations: np.ndarray,
    fps: float,
    path: str | Path,
    *,
    body: Skeleton | None = None,
    truth: np.ndarray | None = None,
    every: int = 4,
) -> Path:
    """An animated GIF of local joint rotations (T, 24, 3, 3) as a front-view stick figure,
    the root held in place (``truth``, same shape: drawn in grey behind it).

    ``every``: draw every n-th frame (the GIF runs at ``fps / every`` frames per second, in
    real time)."""
    from matplotlib.animation import FuncAnimation, PillowWriter

    body = body or Skeleton()
    poses = [rotations] + ([truth[: len(rotations)]] if truth is not None else [])
    joints = [
        body.forward_kinematics(torch.from_numpy(np.asarray(r, dtype=np.float64)),
                                torch.zeros(len(r), 3, dtype=torch.float64))[1].numpy()
        for r in poses
    ]  # fmt: skip
    frames = range(0, len(rotations), every)
    fig = new_figure(figsize=(2.6, 3.6))
    ax = fig.add_subplot()

    def draw(f: int):
        ax.clear()
        for k, js in enumerate(reversed(joints)):
            p = js[f] - js[f, 0] + [0, 1.0, 0]  # the pelvis at 1 m, facing the viewer
            for j in range(1, len(PARENTS)):
                side = _side(j)
                colour = "0.75" if k < len(joints) - 1 else (
                    "tab:blue" if side == "left" else "tab:red" if side else "k")  # fmt: skip
                ax.plot(p[[PARENTS[j], j], 0], p[[PARENTS[j], j], 1], color=colour, lw=2)
        ax.set_xlim(-1.0, 1.0)
        ax.set_ylim(-0.05, 2.1)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(f"{f / fps:.2f} s", fontsize=8)

    anim = FuncAnimation(fig, draw, frames=frames)
    path = Path(path)
    anim.save(path, writer=PillowWriter(fps=max(1, round(fps / every))))
    return path


def body_outline(ax, body, rest: np.ndarray, sign: float = 1.0) -> None:
    """The body at rest as its segment capsules (:mod:`placement.body.surface`): each bone a
    light line as wide as its capsule, with the bone itself on top.  Call it once the axes'
    size and limits are fixed (the width is converted from metres to points).  ``sign``
    -1 mirrors it (a view from behind)."""
    from placement.body.surface import SEGMENT_OF_JOINT

    (_, y0), (_, y1) = ax.transData.transform([(0, 0), (0, 1)])
    pt_per_m = abs(y1 - y0) * 72 / ax.figure.dpi
    for k in range(1, 24):
        radius = SEGMENT_OF_JOINT[PARENTS[k]].radius * body.height
        xs, ys = sign * rest[[PARENTS[k], k], 0], rest[[PARENTS[k], k], 1]
        ax.plot(xs, ys, color="0.88", lw=2 * radius * pt_per_m, solid_capstyle="round", zorder=1)
        ax.plot(xs, ys, color="0.6", lw=1, zorder=1.5)


def _side(j: int) -> str:
    name = JOINT_NAMES[j]
    return "left" if name.startswith("left") else "right" if name.startswith("right") else ""


def _fit(label: str, width: int = 30) -> str:
    """An axis label in lines that fit a 3.6-inch-high chart's side at 8 pt."""
    return textwrap.fill(label, width)


def importance_bars(
    importances: Mapping[str, float],
    selected: Sequence[str] = (),
    path: str | Path | None = None,
    *,
    title: str = "Per-site importance",
    ylabel: str = "importance (loss increase when removed)",
    selected_label: str = "selected",
):
    """Bar chart of per-site importances, sorted, chosen sites highlighted (paper figs 1-10)."""
    items = sorted(importances.items(), key=lambda kv: kv[1], reverse=True)
    names = [k for k, _ in items]
    values = [v for _, v in items]
    colours = ["tab:orange" if n in selected else "tab:gray" for n in names]
    fig = new_figure(figsize=(max(6, 0.35 * len(names)), 3.6))
    ax = fig.subplots()
    ax.bar(range(len(names)), values, color=colours)
    ax.set_xticks(range(len(names)))
    ax.set_xticklabels(names, rotation=70, ha="right", fontsize=8)
    ax.set_ylabel(_fit(ylabel), fontsize=8)
    ax.set_title(title + (f" (orange = {selected_label})" if selected else ""), fontsize=10)
    return _saved(fig, path)


def near_best_figure(
    shares: Mapping[str, float],
    core: Sequence[str],
    interchangeable: Sequence[str],
    alternatives: Sequence[str],
    path: str | Path | None = None,
    *,
    title: str = "Sites of the near-best placements",
    ylabel: str = "share of near-best placements",
):
    """Each site's share of the near-best placements, sorted, coloured by its part: core
    (in every near-best placement), interchangeable (chosen, but not in every one), an
    alternative to those (in another near-best placement), or none."""
    from matplotlib.patches import Patch

    parts = [
        ("core", core, "tab:blue"),
        ("interchangeable (chosen)", interchangeable, "tab:orange"),
        ("alternative", alternatives, "navajowhite"),
    ]
    colour_of = {s: colour for _, sites, colour in parts for s in sites}
    items = sorted(shares.items(), key=lambda kv: (-kv[1], kv[0] not in colour_of))
    items = [(s, v) for s, v in items if v > 0 or s in colour_of]
    names = [s for s, _ in items]
    fig = new_figure(figsize=(max(6, 0.35 * len(names) + 2), 3.6))
    ax = fig.subplots()
    ax.bar(range(len(names)), [v for _, v in items],
           color=[colour_of.get(n, "tab:gray") for n in names])  # fmt: skip
    ax.set_xticks(range(len(names)))
    ax.set_xticklabels(names, rotation=70, ha="right", fontsize=8)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel(_fit(ylabel), fontsize=8)
    ax.set_title(title, fontsize=10)
    handles = [Patch(color=c, label=label) for label, sites, c in parts if sites]
    ax.legend(handles=handles, fontsize=7, loc="upper right")
    return _saved(fig, path)


def nested_path_figure(steps: Sequence[Mapping], objective: str, path: str | Path | None = None):
    """Error of the nested upgrade path against the best placement of each size, with the
    paired interval of the difference as error bars on the nested line."""
    import numpy as np

    ks = [s["k"] for s in steps]
    nested = np.array([s["score"][objective] for s in steps])
    best = np.array([s["best_score"][objective] if s["best_score"] else np.nan for s in steps])
    lo = np.array([s["loss"].get("low", 0.0) if s["loss"] else np.nan for s in steps])
    hi = np.array([s["loss"].get("high", 0.0) if s["loss"] else np.nan for s in steps])
    loss = nested - best
    fig = new_figure(figsize=(5.5, 3.6))
    ax = fig.subplots()
    ax.plot(ks, best, marker="s", label="best placement of each size")
    err = np.nan_to_num(np.vstack([loss - lo, hi - loss]).clip(min=0))
    ax.errorbar(ks, nested, yerr=err, marker="o", capsize=3, label="nested (one added per step)")
    for k, s in zip(ks, steps):
        ax.annotate(f"+{s['added']}", (k, s["score"][objective]), fontsize=6, rotation=30)
    ax.set_xlabel("sensors")
    ax.set_ylabel(objective)
    ax.set_title("Upgrade path (bars: 95 % CI of nested - best)", fontsize=10)
    ax.legend(fontsize=7)
    return _saved(fig, path)


def body_heat_map(
    values: Mapping[str, float],
    pool,
    path: str | Path | None = None,
    *,
    title: str = "Per-site importance",
    label: str = "importance",
    selected: Sequence[str] = (),
):
    """Per-site values painted on the body, front and back views (the default skeleton at
    rest, arms out): every site of ``pool`` at its mounting point, coloured by its value;
    ``selected`` sites ringed.  Surface sites facing forward show in the front view, those
    facing back in the back view, side-facing and joint sites in both."""
    import numpy as np

    from placement.body.skeleton import Skeleton

    body = Skeleton()
    rest = body.rest_joints()
    points = rest[list(pool.joints)] + body.site_offsets(pool)
    facing = np.array([0.0 if s.surface is None else s.surface[3] for s in pool])
    vals = np.array([values.get(s.name, np.nan) for s in pool], dtype=float)
    finite = vals[np.isfinite(vals)]
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    fig = new_figure(figsize=(7.5, 4.6))
    axes = fig.subplots(1, 2)
    chosen = set(selected)
    low, high = rest[:, 1].min() - 0.12, rest[:, 1].max() + 0.2
    for ax in axes:
        ax.set_aspect("equal")
        ax.set_xlim(-1.05, 1.05)
        ax.set_ylim(low, high)
    fig.tight_layout(rect=(0, 0, 0.86, 0.94))
    for ax, view, keep in ((axes[0], "front", facing >= 0), (axes[1], "back", facing <= 0)):
        # the front view looks at the subject (their left on the right); the back from behind
        body_outline(ax, body, rest, 1.0 if view == "front" else -1.0)
        pu = points[:, 0] if view == "front" else -points[:, 0]
        idx = np.flatnonzero(keep)
        sc = ax.scatter(
            pu[idx], points[idx, 1], c=vals[idx], cmap="viridis", vmin=lo, vmax=hi,
            s=26, edgecolor="none", zorder=2,
        )  # fmt: skip
        ring = [i for i in idx if pool[i].name in chosen]
        if ring:
            ax.scatter(pu[ring], points[ring, 1], s=90, facecolor="none", edgecolor="tab:red",
                       lw=1.5, zorder=3)  # fmt: skip
            for i in ring:  # the chosen sites named: above an arm, else away from the body
                if abs(pu[i]) > 0.45:
                    offset, ha = (0, 9), "center"
                else:
                    offset, ha = ((7, 5), "left") if pu[i] >= 0 else ((-7, 5), "right")
                ax.annotate(pool[i].name, (pu[i], points[i, 1]), xytext=offset, ha=ha,
                            textcoords="offset points", fontsize=6, zorder=4)  # fmt: skip
        ax.set_title(view, fontsize=9)
        ax.axis("off")
    # its own axes: taking space from the panels would change the outline's scale
    fig.colorbar(sc, cax=fig.add_axes((0.88, 0.2, 0.02, 0.6)), label=label)
    fig.suptitle(title + (" (red rings: selected)" if chosen else ""), fontsize=10)
    return _saved(fig, path, tight=False)
