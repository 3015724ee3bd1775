"""Figures of trajectory generation for the sliding task (thesis Fig 5.3 and around it).

Each function draws on a given matplotlib ``Axes`` (or makes one) and returns it, with
labels in physical units: joint angles [rad], positions [m], time [s].
"""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib.pyplot as plt
import numpy as np

from acmpc_lib.tasks.sliding import TrajectoryResult


def _axes(ax):
    return plt.subplots(figsize=(6, 4))[1] if ax is None else ax


def _colors(n: int) -> list:
    return list(plt.cm.viridis(np.linspace(0.0, 0.85, max(n, 1))))


def _with_prefix(res: TrajectoryResult) -> tuple[np.ndarray, np.ndarray]:
    """Times [s] and angles ``(T+1, 2)`` including ``x_{-1}`` at 0 s."""
    c = res.config
    t = np.concatenate([[0.0], c.times_s])
    return t, np.vstack([c.prefix[-1:], res.plan.x])


def plot_joint_trajectories(results: Sequence[TrajectoryResult], *, ax=None,
                            title: str = "Plans in joint space"):
    """``q1`` (solid) and ``q2`` (dashed) [rad] over time [s], one colour per ``xi``."""
    ax = _axes(ax)
    for res, col in zip(results, _colors(len(results)), strict=True):
        t, q = _with_prefix(res)
        ax.plot(t, q[:, 0], "-", color=col, label=rf"$\xi$ = {res.config.xi:g}")
        ax.plot(t, q[:, 1], "--", color=col)
    ax.plot([], [], "k-", label="$q_1$")
    ax.plot([], [], "k--", label="$q_2$")
    ax.set(xlabel="time [s]", ylabel="joint angle [rad]", title=title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncol=2)
    return ax


def plot_end_effector_paths(results: Sequence[TrajectoryResult], *, ax=None,
                            labels: Sequence[str] | None = None,
                            title: str = "End-effector paths and the table"):
    """End-effector centre paths ``(x, y)`` [m], the table line and the arm at both ends."""
    ax = _axes(ax)
    c0 = results[0].config
    arm = c0.arm
    for i, (res, col) in enumerate(zip(results, _colors(len(results)), strict=True)):
        _, q = _with_prefix(res)
        p = arm.forward_kinematics(q)
        label = labels[i] if labels is not None else rf"$\xi$ = {res.config.xi:g}"
        ax.plot(p[:, 0], p[:, 1], ".-", ms=3, color=col, label=label)
    for q, name in ((c0.start, "start"), (c0.target, "target")):
        q = np.asarray(q, float)
        pts = arm.skeleton(q)  # the joints and the end-effector, in the plot's plane
        ax.plot(pts[:, 0], pts[:, 1], "o-", color="0.55", lw=2, ms=4)
        ax.annotate(name, pts[-1], textcoords="offset points", xytext=(4, 6), fontsize=8)
    ax.axhline(c0.table_height, color="saddlebrown", lw=2,
               label=f"table, y = {c0.table_height:g} m")
    ax.set(xlabel="x [m]", ylabel="y [m]", title=title, aspect="equal")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    return ax


def plot_table_multipliers(results: Sequence[TrajectoryResult], *, ax=None,
                           title: str = r"Table multipliers $\lambda_s$"):
    """The multiplier of ``-D_c(x_s) <= 0`` over the time of ``x_s`` [s], one line per xi."""
    ax = _axes(ax)
    for res, col in zip(results, _colors(len(results)), strict=True):
        ax.plot(res.config.times_s, res.contact.multiplier, ".-", color=col,
                label=rf"$\xi$ = {res.config.xi:g}")
    ax.set(xlabel="time [s]", ylabel=r"$\lambda_s$ [cost / m]", title=title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return ax


def plot_sliding_vs_xi(results: Sequence[TrajectoryResult], *, ax=None,
                       title: str = r"Sliding phase vs $\xi$"):
    """Sliding-phase length and steps in contact [s] against ``xi`` (log-x for xi > 0)."""
    ax = _axes(ax)
    xi = np.array([r.config.xi for r in results])
    tau = np.array([r.config.tau for r in results])
    phase = np.array([r.contact.sliding_time_s for r in results])
    active = np.array([r.contact.num_active for r in results]) * tau
    first = np.array([r.contact.first_contact_time_s or np.nan for r in results])
    ax.plot(xi, phase, "o-", label="sliding phase (first to last contact)")
    ax.plot(xi, active, "s--", label="time in contact (active steps x tau)")
    ax.plot(xi, first, "^:", label="first contact")
    ax.set(xlabel=r"pull-to-table weight $\xi$", ylabel="time [s]", title=title)
    if np.all(xi > 0):
        ax.set_xscale("log")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return ax
