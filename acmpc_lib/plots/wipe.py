"""Figures of an arm with any number of joints and a 3-D contact point (chapter 12).

* :func:`plot_arm_3d`: the tool's paths over the table with the arm drawn at a few instants
  (matplotlib's 3-D axes; no viewer needed).
* :func:`plot_joints`: every joint's angle over time, plan (dashed) against closed loops,
  one panel per joint, with the joint limits when they are in view.
* :func:`plot_tool_height_and_force`: the tool's height above the table [mm] and the
  contact force [N] at every RK4 substep, the planned sliding phase shaded.

Inputs are :class:`~acmpc_lib.studies.scenarios.ClosedLoopResult` objects and joint arrays;
every helper returns its figure or axes for the notebook to add to.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from acmpc_lib.plots.closed_loop import PLAN_STYLE, run_colors
from acmpc_lib.studies.scenarios import ClosedLoopResult


def plot_arm_3d(arm: Any, poses: np.ndarray, table_height: float, *,
                paths: Mapping[str, np.ndarray] | None = None, times: Sequence[float] | None
                = None, ax=None, title: str = "", view: tuple[float, float] = (28.0, -35.0),
                arm_label: str = "arm"):
    """The arm's skeleton at each of ``poses`` ``(m, n)`` [rad] (light to dark blue in time,
    labelled ``"<arm_label> at <t> s"`` with ``times`` [s] if given) over the table plane
    ``z = table_height`` [m], with tool ``paths`` ``{label: (N, 3)}`` [m] (``"plan"`` dashed
    black).

    ``arm`` needs :meth:`~acmpc_lib.arm.pinocchio_arm.PinocchioArm.joint_origins`. The
    table is drawn under the paths with a 0.1 m margin; ``view``: (elevation, azimuth) [deg].
    Returns the 3-D axes."""
    poses = np.atleast_2d(np.asarray(poses, float))
    skeletons = np.asarray(arm.joint_origins(poses))  # (m, n + 1, 3)
    if ax is None:
        fig = plt.figure(figsize=(8, 6.5))
        ax = fig.add_subplot(projection="3d")
    paths = dict(paths or {})
    pts = np.vstack([skeletons.reshape(-1, 3), *paths.values()]) if paths else \
        skeletons.reshape(-1, 3)
    tool = np.vstack(list(paths.values())) if paths else skeletons[:, -1]
    lo, hi = tool[:, :2].min(axis=0) - 0.1, tool[:, :2].max(axis=0) + 0.1
    xx, yy = np.meshgrid([lo[0], hi[0]], [lo[1], hi[1]])
    ax.plot_surface(xx, yy, np.full_like(xx, table_height), color="saddlebrown", alpha=0.2,
                    linewidth=0)
    shades = plt.get_cmap("Blues")(np.linspace(0.4, 0.95, len(skeletons)))
    for k, (sk, c) in enumerate(zip(skeletons, shades, strict=True)):
        label = (f"{arm_label} at {times[k]:.2f} s" if times is not None else
                 (arm_label if k == 0 else None))
        ax.plot(sk[:, 0], sk[:, 1], sk[:, 2], "-o", color=c, markersize=3, linewidth=2.5,
                label=label)
    for (label, p), c in zip(paths.items(), run_colors(len(paths)), strict=True):
        p = np.asarray(p, float)
        style = PLAN_STYLE if label == "plan" else {"color": c, "linewidth": 1.3}
        ax.plot(p[:, 0], p[:, 1], p[:, 2], label=label, **style)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    span = (pts.max(axis=0) - pts.min(axis=0)).max()
    centre = 0.5 * (pts.max(axis=0) + pts.min(axis=0))
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre, strict=True):
        setter(c - 0.55 * span, c + 0.55 * span)  # equal scales: the arm is not distorted
    ax.view_init(*view)
    ax.legend(fontsize=8, loc="upper left")
    ax.set_title(title or "tool paths over the table")
    return ax


def plot_joints(results: Sequence[ClosedLoopResult], *, limits: Any = None, ncols: int = 3,
                title: str = ""):
    """Every joint's angle [rad] over time [s]: the plan (dashed) and each closed loop, one
    panel per joint; ``limits`` (a :class:`~acmpc_lib.arm.model.JointLimits`) adds its
    bounds where they lie within twice the plotted range. Returns ``(fig, axes)``."""
    ref = results[0]
    plan = ref.plan_at_instants
    n = plan.shape[1]
    rows = -(-n // ncols)
    fig, axes = plt.subplots(rows, ncols, figsize=(4.2 * ncols, 2.9 * rows), sharex=True,
                             squeeze=False)
    for j, ax in enumerate(axes.flat):
        if j >= n:
            ax.set_visible(False)
            continue
        ax.plot(ref.times, plan[:, j], label="plan", **PLAN_STYLE)
        for res, c in zip(results, run_colors(len(results)), strict=False):
            ax.plot(res.times, res.q[:, j], color=c, linewidth=1.1, label=res.controller)
        lo, hi = ax.get_ylim()
        if limits is not None:
            for bound in (limits.lower[j], limits.upper[j]):
                if lo - (hi - lo) <= bound <= hi + (hi - lo):
                    ax.axhline(bound, color="red", linestyle=":", linewidth=1.2)
        ax.set_title(f"joint {j + 1}")
        ax.set_ylabel(f"$q_{j + 1}$ [rad]")
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    axes.flat[0].legend(fontsize=7)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig, axes


def plot_tool_height_and_force(results: Sequence[ClosedLoopResult], *,
                               sliding_window: tuple[float, float] | None = None,
                               push_window: tuple[float, float] | None = None,
                               title: str = ""):
    """The tool's height above the simulator's table [mm] and the normal contact force [N]
    at every RK4 substep, the planned sliding phase (grey) and the push (red) shaded.
    Returns ``(fig, (ax_height, ax_force))``."""
    fig, (ah, af) = plt.subplots(1, 2, figsize=(13, 4))
    for ax in (ah, af):
        if sliding_window is not None:
            ax.axvspan(*sliding_window, color="grey", alpha=0.15, label="planned sliding")
        if push_window is not None:
            ax.axvspan(*push_window, color="red", alpha=0.2, label="push")
    for res, c in zip(results, run_colors(len(results)), strict=False):
        ah.plot(res.times_fine, 1e3 * res.gap_fine, color=c, linewidth=1, label=res.controller)
        af.plot(res.times_fine, res.contact_force_fine, color=c, linewidth=1,
                label=res.controller)
    ah.axhline(0.0, color="saddlebrown", linewidth=2)
    ah.set(xlabel="time [s]", ylabel="tool height above the table [mm]",
           title="tool height (every 1 ms substep)")
    af.set(xlabel="time [s]", ylabel="contact force [N]", title="contact force")
    for ax in (ah, af):
        ax.grid(alpha=0.3)
    ah.legend(fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig, (ah, af)
