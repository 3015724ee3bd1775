"""Figures of forward shooting on the sliding task (thesis Figs 5.4, 5.5 and around them).

Each function draws on a given matplotlib ``Axes`` (or makes one) and returns it; axes carry
physical units: costs are the task's objective (rad^2 and xi-weighted m^2), violations in
mm, angles in rad, positions in m, time in s.
"""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib.pyplot as plt
import numpy as np

from acmpc_lib.studies.shooting import ShootingResult
from acmpc_lib.studies.shooting_task import FEASIBILITY_TOL, ShootingCurve, table_penetration
from acmpc_lib.tasks.sliding import TrajectoryResult


def _axes(ax):
    return plt.subplots(figsize=(6, 4))[1] if ax is None else ax


def _colors(n: int) -> list:
    return list(plt.cm.viridis(np.linspace(0.0, 0.85, max(n, 1))))


def plot_cost_vs_horizon(curves: Sequence[ShootingCurve], *, ax=None, relative: bool = True,
                         title: str = "Forward shooting cost vs horizon"):
    """Shooting cost against ``H`` for each curve, the direct cost as the reference.

    ``relative=True`` plots ``(J_shoot - J_direct) / J_direct`` on a symmetric-log axis
    (0 = the direct optimum; negative = cheaper than it); ``False`` the costs themselves
    with each curve's direct cost dashed. Runs that violate a true constraint by more than
    :data:`FEASIBILITY_TOL` are marked with a red ring.
    """
    ax = _axes(ax)
    for curve, col in zip(curves, _colors(len(curves)), strict=True):
        y = curve.relative_excess if relative else curve.cost
        ax.plot(curve.Hs, y, ".-", color=col, label=curve.label)
        bad = ~curve.feasible()
        if np.any(bad):
            ax.plot(curve.Hs[bad], y[bad], "o", mfc="none", mec="red", ms=8)
        if not relative:
            ax.axhline(curve.direct_cost, color=col, ls="--", lw=1)
    if any(np.any(~c.feasible()) for c in curves):
        ax.plot([], [], "o", mfc="none", mec="red",
                label=f"violates a true constraint by > {FEASIBILITY_TOL:g}")
    if relative:
        ax.axhline(0.0, color="k", lw=1, label="direct optimum")
        ax.set_yscale("symlog", linthresh=1e-8)
        if min(float(np.min(c.relative_excess)) for c in curves) >= 0:
            ax.set_ylim(bottom=0.0)
        ax.set_ylabel(r"$(J_\mathrm{shoot} - J_\mathrm{direct}) / J_\mathrm{direct}$")
    else:
        ax.plot([], [], "k--", lw=1, label="direct optimum")
        ax.set_ylabel("cost of (5.5) [rad$^2$]")
    ax.set(xlabel="prediction horizon $H$ [steps]", title=title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return ax


def plot_violation_vs_horizon(curves: Sequence[ShootingCurve], *, ax=None,
                              title: str = "Worst true constraint violation",
                              floor: float = 1e-16):
    """Worst true table penetration [m] (solid) and final-state error [rad] (dotted) vs H.

    Log axis; zeros (and anything below ``floor``) are drawn at ``floor``.
    """
    ax = _axes(ax)
    for curve, col in zip(curves, _colors(len(curves)), strict=True):
        ax.plot(curve.Hs, np.maximum(curve.table_violation, floor), ".-", color=col,
                label=curve.label)
        ax.plot(curve.Hs, np.maximum(curve.final_violation, floor), ":", color=col)
    ax.plot([], [], "k-", label="table penetration [m]")
    ax.plot([], [], "k:", label="final position/velocity error [rad]")
    ax.axhline(FEASIBILITY_TOL, color="red", lw=1, ls="--",
               label=f"feasibility tolerance {FEASIBILITY_TOL:g}")
    ax.set_yscale("log")
    ax.set_ylim(floor / 3, None)
    ax.set(xlabel="prediction horizon $H$ [steps]",
           ylabel=f"violation [m] / [rad] (0 drawn at {floor:g})", title=title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return ax


def plot_shot_trajectory(run: ShootingResult, plan_result: TrajectoryResult,
                         direct: TrajectoryResult | None = None, *, axs=None):
    """One shooting run next to the plan: joint angles over time and the end-effector path.

    ``axs``: two axes (joint space, Cartesian); made if ``None``. ``direct``: the direct
    solution from the run's start (drawn if it differs from the plan).
    """
    if axs is None:
        axs = plt.subplots(1, 2, figsize=(12, 4.2))[1]
    config = plan_result.config
    t = np.concatenate([[0.0], config.times_s])
    arm = config.arm
    series = [("plan (direct, nominal start)", plan_result.plan.x,
               plan_result.config.prefix[-1], "0.5", "--")]
    if direct is not None and direct is not plan_result:
        series.append(("direct from this start", direct.plan.x, direct.config.prefix[-1],
                       "tab:green", "-."))
    series.append((f"shooting, H = {run.H}, $\\rho$ = {run.rho:g}", run.x, run.prefix[-1],
                   "tab:blue", "-"))
    for name, x, x_prev, col, ls in series:
        q = np.vstack([x_prev, x])
        axs[0].plot(t, q[:, 0], ls, color=col, label=f"{name}: $q_1$")
        axs[0].plot(t, q[:, 1], ls, color=col, alpha=0.6, label=f"{name}: $q_2$")
        p = arm.forward_kinematics(q)
        axs[1].plot(p[:, 0], p[:, 1], ls, color=col, marker=".", ms=3, label=name)
    axs[0].set(xlabel="time [s]", ylabel="joint angle [rad]", title="Joint trajectories")
    axs[0].grid(alpha=0.3)
    axs[0].legend(fontsize=7, ncol=1)
    axs[1].axhline(config.table_height, color="saddlebrown", lw=2,
                   label=f"table, y = {config.table_height:g} m")
    pen = table_penetration(config, run.x).max()
    axs[1].set(xlabel="x [m]", ylabel="y [m]", aspect="equal",
               title=f"End-effector centre (worst penetration {1e3 * max(pen, 0.0):.2g} mm)")
    axs[1].grid(alpha=0.3)
    axs[1].legend(fontsize=7, loc="upper left")
    return axs
