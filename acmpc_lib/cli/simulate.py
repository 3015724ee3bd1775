"""``acmpc simulate``: the unforced arm from (q, dq), RK4 at 1 ms, and its energy drift."""

from __future__ import annotations

import argparse

import numpy as np

from acmpc_lib.arm.contact import TableContact
from acmpc_lib.arm.robot import TwoLinkArm
from acmpc_lib.arm.simulator import DQ_MAX, simulate
from acmpc_lib.cli.validation import (
    HEIGHT_MAX,
    HEIGHT_REASON,
    Q_MAX,
    Q_REASON,
    bounded_float,
    finite_float,
    positive_int,
    tau_type,
)
from acmpc_lib.errors import ProblemDefinitionError

NAME = "simulate"
HELP = "simulate the unforced two-link arm (zero torque); table only with --table Y"

RK4_STEPS_MAX = 500_000  # ~15 us per RK4 substep in Python: about 8 s of work
#: initial joint speeds [rad/s]: the links exchange speed, up to 4.5 x the start's largest
#: (measured over every direction and elbow angle), so a start above ~220 rad/s can reach
#: the simulator's bound DQ_MAX = 1000 rad/s and stop as diverged; 200 always runs
DQ0_MAX = 200.0
DQ0_REASON = (f"the links exchange speed, up to 4.5 x the start's, and the simulator stops "
              f"at {DQ_MAX:g} rad/s; 200 rad/s (32 turns per second) always runs")
SUBSTEPS_MAX = 10_000


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags: initial state, duration, optional table height, integration settings."""
    parser.add_argument("--q", nargs=2, type=bounded_float(Q_MAX, Q_REASON), default=[1.0, 0.5],
                        metavar=("Q1", "Q2"), help="initial joint angles [rad]")
    parser.add_argument("--dq", nargs=2, type=bounded_float(DQ0_MAX, DQ0_REASON),
                        default=[0.0, 0.0], metavar=("DQ1", "DQ2"),
                        help=f"initial joint velocities [rad/s], |dq| <= {DQ0_MAX:g}")
    parser.add_argument("--duration", type=finite_float(0.0, lo_open=True), default=2.0,
                        help="simulated time [s], a whole number of control periods")
    parser.add_argument("--table", type=bounded_float(HEIGHT_MAX, HEIGHT_REASON), default=None,
                        metavar="Y",
                        help="table height for the EE centre [m] (default: no table)")
    parser.add_argument("--tau", type=tau_type(), default=0.01,
                        help="control period [s], 1e-4..0.1")
    parser.add_argument("--substeps", type=positive_int(SUBSTEPS_MAX, reason="a 0.1 ms period "
                                                        "in 10000 steps is already 10 ns each"),
                        default=10, help="RK4 steps per period")


def energy_drift(arm: TwoLinkArm, q: np.ndarray, dq: np.ndarray) -> float:
    """Largest ``|E(t) - E(0)|`` relative to the kinetic energy exchanged (``max T - min T``),
    or to ``|E(0)|`` if that is larger; dimensionless."""
    E = arm.energy(q, dq)
    scale = max(float(np.ptp(arm.kinetic_energy(q, dq))), abs(float(E[0])), 1e-12)
    return float(np.max(np.abs(E - E[0])) / scale)


def control_steps(duration: float, tau: float, substeps: int) -> int:
    """Number of control periods of ``duration``; raises unless it is a whole number >= 1
    of periods and the RK4 work stays under :data:`RK4_STEPS_MAX`."""
    ratio = duration / tau
    if not ratio * substeps <= RK4_STEPS_MAX:  # before rounding: 1e308 / tau is inf
        raise ProblemDefinitionError(
            f"--duration {duration:g} s at tau = {tau:g} s with {substeps} substeps is "
            f"{ratio * substeps:.3g} RK4 steps, above the cap {RK4_STEPS_MAX:g} (~15 us each "
            "in Python, i.e. about 8 s of work).", term="duration",
            hint="shorten --duration, or use fewer --substeps or a longer --tau.")
    steps = int(round(ratio))
    if steps < 1 or abs(ratio - steps) > 1e-6 * max(1.0, ratio):
        raise ProblemDefinitionError(
            f"--duration {duration:g} s is not a whole number (>= 1) of control periods "
            f"tau = {tau:g} s.", term="duration",
            hint=f"use a multiple of tau, e.g. --duration {max(1, steps) * tau:g}")
    return steps


def validate(args: argparse.Namespace) -> None:
    """Whole number of periods and the RK4 work cap, before anything is simulated."""
    control_steps(args.duration, args.tau, args.substeps)


def run(args: argparse.Namespace) -> dict:
    """Simulate; returns ``{"energy_drift", "t", "q", "dq", "ee", "contact_force", ...}``."""
    steps = control_steps(args.duration, args.tau, args.substeps)
    arm = TwoLinkArm()
    contact = None if args.table is None else TableContact(height=args.table)
    log = simulate(arm, np.array(args.q), np.array(args.dq), np.zeros((steps, arm.n)),
                   contact=contact, tau=args.tau, substeps=args.substeps)
    return {"energy_drift": energy_drift(arm, log.q, log.dq), "t": log.t, "q": log.q,
            "dq": log.dq, "ee": log.ee, "contact_force": log.contact_force,
            "max_contact_force": float(np.max(log.contact_force)),
            "final_q": log.q[-1], "table": args.table, "duration": steps * args.tau,
            "steps": steps,
            **({"table_reason": "no table: the arm moves freely (--table H adds one)"}
               if args.table is None else {})}
