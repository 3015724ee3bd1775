"""``acmpc simulate``: the unforced arm from (q, dq), RK4 at 1 ms, and its energy drift."""

from __future__ import annotations

import argparse

import numpy as np

from acmpc_lib.arm.contact import TableContact
from acmpc_lib.arm.robot import TwoLinkArm
from acmpc_lib.arm.simulator import simulate
from acmpc_lib.errors import ProblemDefinitionError

NAME = "simulate"
HELP = "simulate the unforced two-link arm (zero torque); table only with --table Y"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags: initial state, duration, optional table height, integration settings."""
    parser.add_argument("--q", nargs=2, type=float, default=[1.0, 0.5], metavar=("Q1", "Q2"),
                        help="initial joint angles [rad]")
    parser.add_argument("--dq", nargs=2, type=float, default=[0.0, 0.0],
                        metavar=("DQ1", "DQ2"), help="initial joint velocities [rad/s]")
    parser.add_argument("--duration", type=float, default=2.0, help="simulated time [s]")
    parser.add_argument("--table", type=float, default=None, metavar="Y",
                        help="table height for the EE centre [m] (default: no table)")
    parser.add_argument("--tau", type=float, default=0.01, help="control period [s]")
    parser.add_argument("--substeps", type=int, default=10, help="RK4 steps per period")


def energy_drift(arm: TwoLinkArm, q: np.ndarray, dq: np.ndarray) -> float:
    """Largest ``|E(t) - E(0)|`` relative to the kinetic energy exchanged (``max T - min T``),
    or to ``|E(0)|`` if that is larger; dimensionless."""
    E = arm.energy(q, dq)
    scale = max(float(np.ptp(arm.kinetic_energy(q, dq))), abs(float(E[0])), 1e-12)
    return float(np.max(np.abs(E - E[0])) / scale)


def run(args: argparse.Namespace) -> dict:
    """Simulate; returns ``{"energy_drift", "t", "q", "dq", "ee", "contact_force", ...}``."""
    if not (np.isfinite(args.duration) and args.duration > 0):
        raise ProblemDefinitionError(f"--duration {args.duration} must be positive.",
                                     term="simulate", hint="e.g. --duration 2")
    steps = max(1, int(round(args.duration / args.tau)))
    arm = TwoLinkArm()
    contact = None if args.table is None else TableContact(height=args.table)
    log = simulate(arm, np.array(args.q), np.array(args.dq), np.zeros((steps, 2)),
                   contact=contact, tau=args.tau, substeps=args.substeps)
    return {"energy_drift": energy_drift(arm, log.q, log.dq), "t": log.t, "q": log.q,
            "dq": log.dq, "ee": log.ee, "contact_force": log.contact_force,
            "max_contact_force": float(np.max(log.contact_force)),
            "final_q": log.q[-1], "table": args.table}
