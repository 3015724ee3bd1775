"""Drawings of the arm: a single pose (Figure 5.2), a strobe plot, and an inline animation.

In JupyterLab show an animation with ``HTML(animate_arm(...).to_jshtml())``; keep it small
(``max_frames`` of a few dozen, a low ``dpi``) so the notebook stays light.

The table is drawn twice: the physical table top (``table_y - r_ee``, where the sphere
touches it) as a filled band, and the constraint line for the EE *centre* (``table_y``) dashed.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.animation import FuncAnimation
from matplotlib.axes import Axes
from matplotlib.patches import Circle, Rectangle

from acmpc_lib.arm.robot import TwoLinkArm

LINK_COLOR = "#4a6fa5"
EE_COLOR = "#e07a1f"
TABLE_COLOR = "#8c6d46"


def _points(arm: TwoLinkArm, q: np.ndarray) -> np.ndarray:
    """Shoulder, elbow, EE centre of one pose, ``(3, 2)`` [m]."""
    return np.stack([np.zeros(2), arm.elbow_position(q), arm.forward_kinematics(q)])


def draw_table(ax: Axes, arm: TwoLinkArm, table_y: float, x_range: tuple[float, float] = (-1.1,
               1.1)) -> None:
    """Table top (where the sphere touches, ``table_y - r_ee``) and the EE-centre line."""
    top = table_y - arm.params.r_ee
    ax.add_patch(Rectangle((x_range[0], top - 0.08), x_range[1] - x_range[0], 0.08,
                           color=TABLE_COLOR, alpha=0.5, zorder=0, label="table"))
    ax.axhline(table_y, color=TABLE_COLOR, ls="--", lw=1, zorder=0,
               label=f"EE-centre constraint y = {table_y:.2f} m")


def draw_arm(ax: Axes, arm: TwoLinkArm, q: np.ndarray, alpha: float = 1.0,
             label: bool = False) -> list:
    """Draw one pose ``q`` ``(2,)`` [rad]: links, joints, EE sphere. Returns the artists."""
    pts = _points(arm, np.asarray(q, dtype=float))
    width = 2 * arm.params.link_radius * 72 / 0.0254 / 40  # thick line, roughly to scale
    (links,) = ax.plot(pts[:, 0], pts[:, 1], "-", color=LINK_COLOR, lw=max(width, 3),
                       alpha=alpha, solid_capstyle="round", zorder=2,
                       label="links" if label else None)
    (joints,) = ax.plot(pts[:2, 0], pts[:2, 1], "o", color="k", ms=6, alpha=alpha, zorder=3,
                        label="joints" if label else None)
    ee = Circle(pts[2], arm.params.r_ee, color=EE_COLOR, alpha=0.8 * alpha, zorder=3,
                label="end-effector sphere" if label else None)
    ax.add_patch(ee)
    return [links, joints, ee]


def _frame_axes(ax: Axes, arm: TwoLinkArm) -> None:
    reach = arm.params.l1 + arm.params.l2 + arm.params.r_ee
    ax.set_xlim(-reach - 0.05, reach + 0.05)
    ax.set_ylim(-reach - 0.15, reach * 0.6)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(alpha=0.3)


def strobe_plot(arm: TwoLinkArm, q: np.ndarray, table_y: float | None = None,
                every: int = 5, trace: bool = True, ax: Axes | None = None,
                title: str | None = None) -> Axes:
    """Still "strobe" image of a motion ``q`` ``(K, 2)``: every ``every``-th pose, fading in,
    with the EE-centre trace. Returns the axes."""
    q = np.asarray(q, dtype=float)
    if ax is None:
        _, ax = plt.subplots(figsize=(6, 5))
    _frame_axes(ax, arm)
    if table_y is not None:
        draw_table(ax, arm, table_y)
    idx = np.unique(np.r_[np.arange(0, len(q), max(every, 1)), len(q) - 1])
    for j, i in enumerate(idx):
        draw_arm(ax, arm, q[i], alpha=0.15 + 0.85 * (j + 1) / len(idx), label=(i == idx[-1]))
    if trace:
        p = arm.forward_kinematics(q)
        ax.plot(p[:, 0], p[:, 1], "-", color="crimson", lw=1.5, label="EE-centre trace")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(title or "Strobe plot of the motion (later poses darker)")
    return ax


def animate_arm(arm: TwoLinkArm, t: np.ndarray, q: np.ndarray, table_y: float | None = None,
                trace: bool = True, max_frames: int = 25, interval_ms: float | None = None,
                dpi: int = 50, title: str = "Two-link arm") -> FuncAnimation:
    """Animation of ``q`` ``(K, 2)`` over times ``t`` ``(K,)`` [s], subsampled to at most
    ``max_frames`` frames; played in real time unless ``interval_ms`` is given."""
    t, q = np.asarray(t, dtype=float), np.asarray(q, dtype=float)
    idx = np.unique(np.linspace(0, len(q) - 1, min(max_frames, len(q))).round().astype(int))
    fig, ax = plt.subplots(figsize=(4, 3.2), dpi=dpi)
    _frame_axes(ax, arm)
    if table_y is not None:
        draw_table(ax, arm, table_y)
    pts = _points(arm, q[0])
    (links,) = ax.plot(pts[:, 0], pts[:, 1], "-o", color=LINK_COLOR, lw=6, ms=6)
    ee = Circle(pts[2], arm.params.r_ee, color=EE_COLOR, alpha=0.8)
    ax.add_patch(ee)
    p = arm.forward_kinematics(q)
    (path,) = ax.plot([], [], "-", color="crimson", lw=1.5, label="EE-centre trace")
    label = ax.set_title(title)
    if trace:
        ax.legend(loc="upper right", fontsize=8)

    def update(frame: int):
        i = idx[frame]
        pts = _points(arm, q[i])
        links.set_data(pts[:, 0], pts[:, 1])
        ee.center = (pts[2, 0], pts[2, 1])
        if trace:
            path.set_data(p[: i + 1, 0], p[: i + 1, 1])
        label.set_text(f"{title}: t = {t[i]:.2f} s")
        return links, ee, path, label

    if interval_ms is None:
        interval_ms = 1000 * float(t[-1] - t[0]) / max(len(idx) - 1, 1)
    anim = FuncAnimation(fig, update, frames=len(idx), interval=interval_ms, blit=False)
    plt.close(fig)
    return anim
