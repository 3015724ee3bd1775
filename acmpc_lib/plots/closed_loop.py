"""Figure helpers for closed-loop results (chapter 7 and later chapters).

Every helper draws into given matplotlib axes (or makes its own), labels axes with units,
and returns the axes/figure so a notebook can add to it. Inputs are
:class:`~acmpc_lib.studies.scenarios.ClosedLoopResult` objects.
"""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib.pyplot as plt
import numpy as np

from acmpc_lib.studies.scenarios import ClosedLoopResult

#: how every closed-loop figure draws the plan (``plots.wipe`` too)
PLAN_STYLE = {"color": "black", "linestyle": "--", "linewidth": 1.4}


def run_colors(n: int) -> list:
    """``n`` colours of matplotlib's ``tab10`` cycle, one per closed-loop run."""
    cmap = plt.get_cmap("tab10")
    return [cmap(i % 10) for i in range(n)]


def plot_joints_and_torques(results: Sequence[ClosedLoopResult], *, title: str = "",
                            t_max: float | None = None):
    """Fig 5.6(a)/5.8(a): joint angles and torques, plan (dashed) vs closed loop.

    Returns ``(fig, axes)`` with ``axes[0]`` angles [rad], ``axes[1]`` torques [N m].
    The torque panel shows the commanded torques (before noise) and the plan's torques
    ``u*_t`` as steps over each control period.
    """
    fig, axes = plt.subplots(2, 2, figsize=(11, 6), sharex=True)
    ref = results[0]
    plan = ref.plan_at_instants
    for j in range(plan.shape[1]):
        axes[0, j].plot(ref.times, plan[:, j], label="plan", **PLAN_STYLE)
        if ref.plan_u is not None:
            axes[1, j].step(ref.times[:-1], ref.plan_u[:, j], where="post", label="plan",
                            **PLAN_STYLE)
    for res, c in zip(results, run_colors(len(results)), strict=False):
        for j in range(plan.shape[1]):
            axes[0, j].plot(res.times, res.q[:, j], color=c, label=res.controller)
            axes[1, j].step(res.times[:-1], res.u[:, j], where="post", color=c,
                            label=res.controller)
    for j in range(plan.shape[1]):
        axes[0, j].set_ylabel(f"$q_{j + 1}$ [rad]")
        axes[1, j].set_ylabel(f"$u_{j + 1}$ [N m]")
        axes[1, j].set_xlabel("time [s]")
        axes[0, j].set_title(f"joint {j + 1}: angle")
        axes[1, j].set_title(f"joint {j + 1}: torque")
        for ax in axes[:, j]:
            ax.grid(alpha=0.3)
            if t_max is not None:
                ax.set_xlim(0, t_max)
    axes[0, 0].legend(fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig, axes


def plot_end_effector_path(results: Sequence[ClosedLoopResult], table_height: float, *,
                           ax=None, title: str = "", sim_table_height: float | None = None,
                           xlim: tuple[float, float] | None = None,
                           ylim: tuple[float, float] | None = None):
    """Fig 5.6(b)/5.7(b)/5.8(b): end-effector centre paths with the table.

    ``table_height``: the controller's (planned) table [m]; ``sim_table_height``: the
    simulator's table if it differs (scenario 4). Markers: start (circle) of each path.
    """
    if ax is None:
        _, ax = plt.subplots(figsize=(6.5, 5))
    ref = results[0]
    ax.plot(ref.plan_ee[:, 0], ref.plan_ee[:, 1], label="plan", **PLAN_STYLE)
    for res, c in zip(results, run_colors(len(results)), strict=False):
        ax.plot(res.ee_fine[:, 0], res.ee_fine[:, 1], color=c, label=res.controller)
        ax.plot(res.ee[0, 0], res.ee[0, 1], "o", color=c, markersize=5)
    ax.axhline(table_height, color="saddlebrown", linewidth=2, label="table (planned)")
    if sim_table_height is not None and abs(sim_table_height - table_height) > 1e-12:
        ax.axhline(sim_table_height, color="peru", linestyle=":", linewidth=2,
                   label="table (simulator)")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    limited = xlim is not None or ylim is not None
    ax.set_aspect("equal", adjustable="box" if limited else "datalim")
    if xlim is not None:
        ax.set_xlim(*xlim)
    if ylim is not None:
        ax.set_ylim(*ylim)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title or "end-effector centre")
    return ax


def plot_contact_force(results: Sequence[ClosedLoopResult], *, ax=None, title: str = "",
                       sliding_window: tuple[float, float] | None = None):
    """Fig 5.9: normal contact force over time [N], with the planned sliding phase shaded."""
    if ax is None:
        _, ax = plt.subplots(figsize=(9, 4))
    if sliding_window is not None:
        ax.axvspan(*sliding_window, color="grey", alpha=0.15, label="planned sliding phase")
    for res, c in zip(results, run_colors(len(results)), strict=False):
        label = res.info.get("label", res.controller)
        ax.plot(res.times_fine, res.contact_force_fine, color=c, linewidth=1, label=label)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("contact force [N]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title or "contact force on the end-effector")
    return ax


def plot_tracking_error(results: Sequence[ClosedLoopResult], errors: Sequence[np.ndarray], *,
                        tol: float, t_start: float, unit: str = "rad", ax=None,
                        title: str = "", disturbance: tuple[float, float] | None = None):
    """Distance to the plan over time with the tolerance band used for ``t_b``."""
    if ax is None:
        _, ax = plt.subplots(figsize=(9, 4))
    if disturbance is not None:
        ax.axvspan(*disturbance, color="red", alpha=0.15, label="disturbance")
    for res, err, c in zip(results, errors, run_colors(len(results)), strict=False):
        ax.plot(res.times, err, color=c, label=res.controller)
    ax.axhline(tol, color="black", linestyle=":", label=f"tolerance {tol:g} {unit}")
    ax.axvline(t_start, color="grey", linewidth=0.8)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(f"distance to plan [{unit}]")
    ax.set_yscale("log")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    ax.set_title(title or "distance to the plan")
    return ax
