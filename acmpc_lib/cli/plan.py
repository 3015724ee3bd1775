"""``acmpc plan``: trajectory generation for the sliding task (5.5) with multistart.

``--robot`` picks the arm: ``two-link`` (default, the exact model of the thesis),
``three-link-planar`` (the course's URDF, with the task of
:func:`acmpc_lib.tasks.three_link.three_link_task`), ``ur5`` (the wipe of
:func:`acmpc_lib.tasks.ur5.ur5_wipe_task`) or the path of a URDF of a planar arm of 2 or 3
joints or of a six-joint arm (:func:`acmpc_lib.arm.robots.urdf_robot`,
:func:`~acmpc_lib.tasks.three_link.course_task`). The file is read, and the task checked,
before any solve.
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from acmpc_lib.arm.transcription import trajectory_torques
from acmpc_lib.cli.validation import (
    HEIGHT_MAX,
    HEIGHT_REASON,
    finite_float,
    positive_int,
    robot_type,
    tau_type,
    xi_type,
)
from acmpc_lib.tasks.sliding import TaskConfig, generate_trajectory

NAME = "plan"
HELP = ("solve the sliding task (5.5) for a pull-to-table weight xi (multistart) on the "
        "two-link arm or --robot")

T_MAX = 200  # the multistart solve grows steeply with T: T = 200 ~10 s, T = 500 ~35 s
T_REASON = "the multistart solve grows steeply with T: T = 200 takes ~10 s, T = 500 ~35 s"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--xi", type=xi_type(), default=0.025,
                        help="pull-to-table weight xi (default 0.025)")
    parser.add_argument("--T", type=positive_int(T_MAX, lo=3, reason=T_REASON), default=50,
                        help=f"number of time steps, 3..{T_MAX} (default 50)")
    parser.add_argument("--tau", type=tau_type(), default=None,
                        help="time step [s] (default: the robot's task, 0.01 for the two- and "
                        "three-link arms, 0.025 for ur5): sets the times and the plan's "
                        "torques u (the positions x do not depend on it)")
    parser.add_argument("--table-height", type=finite_float(-HEIGHT_MAX, HEIGHT_MAX,
                                                            reason=HEIGHT_REASON),
                        default=None,
                        help="table height for the end-effector centre [m] (default: the "
                        "robot's task, -0.65 for the two- and three-link arms, 0.05 for ur5)")
    parser.add_argument("--method", choices=("al", "sqp", "al_sqp", "auto"), default="al",
                        help="offline solver (default al, the thesis's; al_sqp: two AL outer "
                        "iterations, then SQP; auto: the library's pick for the problem)")
    parser.add_argument("--robot", type=robot_type, default="two-link",
                        help="two-link (default, the exact model), three-link-planar, ur5, or "
                        "the path of a URDF of such an arm (pinocchio)")


def _task_fields(args: argparse.Namespace) -> dict[str, Any]:
    """The task fields the options set; ``--table-height`` and ``--tau`` only when given (the
    robot's task has its own table and period otherwise)."""
    given = {"table_height": args.table_height, "tau": args.tau}
    return {"xi": args.xi, "T": args.T, **{k: v for k, v in given.items() if v is not None}}


def validate(args: argparse.Namespace) -> None:
    """Build the arm (reads a URDF) and its task before any solve: a broken file, an arm
    without a task, or a start/target below the table is one line and exit 2."""
    from acmpc_lib.arm.robots import robot_model
    from acmpc_lib.tasks.three_link import course_task

    args.task_config = course_task(robot_model(args.robot), **_task_fields(args))


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Solve and return the plan: x (T x n) [rad], its torques u (T x n) [N m] at the time
    step tau, lambda_table (T), contact, KKT residual (n: the robot's joints)."""
    config: TaskConfig = getattr(args, "task_config", None) or TaskConfig(**_task_fields(args))
    result = generate_trajectory(config, method=args.method)
    plan, contact = result.plan, result.contact
    u = trajectory_torques(config.arm, plan.problem.prefix, plan.x, config.tau)
    no_contact = ({"first_contact_step_reason": "the plan never touches the table"}
                  if contact.first_contact_step is None else {})
    return {
        "robot": getattr(args, "robot", "two-link"),
        "n_joints": int(config.arm.n),
        "xi": config.xi,
        "T": config.T,
        "tau": config.tau,
        "cost": plan.cost,
        "x": plan.x,
        "times_s": config.times_s,
        "u": u,
        "max_abs_torque": float(np.max(np.abs(u))),
        "lambda_table": contact.multiplier,
        "kkt_residual": plan.kkt.max,
        "kkt_scaled_residual": plan.kkt.scaled_max,
        "converged": bool(plan.info.get("converged", False)),
        "active_steps": contact.active_steps,
        "first_contact_step": contact.first_contact_step,
        **no_contact,
        "sliding_steps": contact.sliding_steps,
        "sliding_time_s": contact.sliding_time_s,
        "solve_time_s": sum(c.plan.solve_time_s for c in result.candidates if c.plan),
        "method": plan.method,
        "optimum": result.optimum,
        "best_guess": result.best,
        "candidates": [{k: v for k, v in row.items()} for row in result.table()],
    }


def format_text(result: dict[str, Any]) -> None:
    """Human-readable summary."""
    print(f"sliding task on {result['robot']} ({result['n_joints']} joints), xi = "
          f"{result['xi']:g} ({result['method']}): cost {result['cost']:.6g}, "
          f"KKT residual {result['kkt_residual']:.1e}, optimum {result['optimum']} "
          f"(from guess '{result['best_guess']}')")
    steps = result["active_steps"]
    print(f"table contact at {len(steps)} steps, first contact step "
          f"{result['first_contact_step']}, sliding phase {result['sliding_steps']} steps "
          f"({result['sliding_time_s']:g} s at tau = {result['tau']:g} s); largest torque "
          f"{result['max_abs_torque']:.4g} N m")
    for row in result["candidates"]:
        print(f"  guess {row['guess']:<14} -> {row['optimum']:<10} cost {row['cost']:.6g} "
              f"KKT {row['kkt_residual']:.1e}{'  (best)' if row['best'] else ''}")
    print(f"total solve time {result['solve_time_s']:.2f} s")
