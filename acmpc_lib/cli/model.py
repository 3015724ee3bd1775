"""``acmpc model``: the arm's mass matrix, bias vector, EE position and Jacobian at a state."""

from __future__ import annotations

import argparse

import numpy as np

from acmpc_lib.arm.robot import TwoLinkArm
from acmpc_lib.arm.simulator import DQ_MAX, DQ_REASON
from acmpc_lib.cli.validation import Q_MAX, Q_REASON, bounded_float

NAME = "model"
HELP = "two-link arm model at (q, dq): M(q), F(q, dq), EE position p(q), Jacobian J(q)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags: ``--q Q1 Q2`` [rad], ``--dq DQ1 DQ2`` [rad/s]."""
    parser.add_argument("--q", nargs=2, type=bounded_float(Q_MAX, Q_REASON),
                        default=[0.0, 0.0], metavar=("Q1", "Q2"),
                        help="joint angles [rad] (0 = hanging down, CCW positive)")
    parser.add_argument("--dq", nargs=2, type=bounded_float(DQ_MAX, DQ_REASON),
                        default=[0.0, 0.0],
                        metavar=("DQ1", "DQ2"), help="joint velocities [rad/s]")


def run(args: argparse.Namespace) -> dict:
    """Evaluate the model; returns ``{"M", "F", "p", "J", "q", "dq"}`` (SI units)."""
    arm = TwoLinkArm()
    q, dq = np.array(args.q), np.array(args.dq)
    return {"M": arm.mass_matrix(q), "F": arm.bias(q, dq), "p": arm.forward_kinematics(q),
            "J": arm.jacobian(q), "q": q, "dq": dq}
