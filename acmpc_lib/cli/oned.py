"""``acmpc oned``: solve the 1D example (thesis 5.1) and print the plan."""

from __future__ import annotations

import argparse
from typing import Any

from acmpc_lib.cli.validation import (
    bounded_float,
    check_horizons,
    finite_float,
    horizon_type,
    positive_int,
)
from acmpc_lib.errors import ProblemDefinitionError
from acmpc_lib.mpc import ACMPC, MPCConfig
from acmpc_lib.mpc.cost_to_go import build_cost_to_go
from acmpc_lib.solvers import METHODS, solve
from acmpc_lib.studies.shooting import forward_shoot
from acmpc_lib.tasks.oned import oned_problem

DEFAULT_NU = 1e3  # penalty of the penalised cost-to-go when the plan carries none (SQP)
T_MAX = 10_000  # T = 10000 takes ~8 s and ~170 MB; 1e9 would need terabytes
NU_MAX = 1e8  # beyond, nu ||A||^2 swamps the unit cost Hessian in double precision
TOL_RANGE = (1e-14, 1e-2)  # scaled KKT tolerance: below 1e-14 is under float resolution
#: cap of T x H: the forward shooting keeps one QP workspace of ~H stages per step t, so
#: its memory grows with T x H (measured: ~0.7 KB per unit; T = H = 2000 took 2.4 GB and
#: 38 s, T = H = 10000 ran out of memory) and its time with T (0.5 ms + 10 us H) on an
#: idle 2-core machine; at the cap ~500 MB, and at most ~30 s (T = 10000, H = 50)
SHOOT_WORK_MAX = 500_000
SHOOT_KB_PER_UNIT = 0.7
SHOOT_BASE_MB = 150.0



NAME = "oned"
HELP = "solve the 1D example (5.1): rest-to-rest motion minimising squared differences"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--T", type=positive_int(T_MAX, lo=2, reason="T = 10000 takes ~8 s "
                                                 "and ~170 MB; the cost of the solve grows with T"),
                        default=50, help=f"number of time steps, 2..{T_MAX} (default 50)")
    parser.add_argument("--k", type=int, default=2, choices=(1, 2, 3),
                        help="penalised difference: 1 velocity, 2 acceleration, 3 jerk")
    parser.add_argument("--method", choices=sorted(METHODS), default="sqp",
                        help="offline solver: sqp (cvxpy+Clarabel) or al (augmented Lagrangian)")
    parser.add_argument("--target", type=bounded_float(1e3, "the cost grows with target^2; "
                                                        "the example is scale-free"),
                        default=1.0, help="final position x*_{T-1}, |target| <= 1000")
    parser.add_argument("--tol", type=finite_float(*TOL_RANGE, what="--tol",
                                                   reason="a scaled KKT residual; 1e-14 is "
                                                   "float resolution"), default=1e-9,
                        help="scaled KKT tolerance in [1e-14, 1e-2] (default 1e-9)")
    parser.add_argument("--cost-to-go", dest="cost_to_go", default="penalised",
                        choices=("penalised", "exact"),
                        help="cost-to-go: fixed augmented Lagrangian (penalty nu) or exact "
                        "(equalities kept as constraints)")
    parser.add_argument("--H", type=horizon_type(), default=None,
                        help="horizon of the forward shooting (5.3), 1..T with T x H <= "
                        f"{SHOOT_WORK_MAX} (memory; default min(5, T); 1 = thesis)")
    parser.add_argument("--nu", type=finite_float(0.0, NU_MAX, lo_open=True,
                                                  reason="a larger penalty swamps the cost "
                                                  "in double precision"), default=None,
                        help="equality penalty of the penalised cost-to-go (default: the AL "
                        f"plan's final nu, or {DEFAULT_NU:g} for an SQP plan)")


def validate(args: argparse.Namespace) -> None:
    """The forward-shooting horizon cannot exceed the task (same rule in every subcommand)."""
    if args.H is None:
        args.H = min(5, args.T)
    check_horizons(args.H, args.T)
    check_shooting_work(args.T, args.H)


def check_shooting_work(T: int, H: int) -> None:
    """Refuse a forward shooting whose memory and time (both ~ T x H) exceed the cap
    :data:`SHOOT_WORK_MAX`, with the estimate and the reason, before any work starts."""
    units = T * H
    if units > SHOOT_WORK_MAX:
        mb = SHOOT_BASE_MB + SHOOT_KB_PER_UNIT * units / 1024
        raise ProblemDefinitionError(
            f"--T {T} with --H {H}: T x H = {units:,} is above the cap {SHOOT_WORK_MAX:,} "
            f"(the forward shooting keeps a QP workspace of ~H stages for each of the T "
            f"steps: ~{mb:,.0f} MB and ~{T * (5e-4 + 1e-5 * H):,.0f} s, against "
            f"~{SHOOT_BASE_MB + SHOOT_KB_PER_UNIT * SHOOT_WORK_MAX / 1024:.0f} MB at the "
            "cap).", term="H",
            hint=f"use --H <= {max(1, SHOOT_WORK_MAX // T)} for T = {T}, or a smaller --T.")


NO_PENALTY = ("an SQP plan has no augmented-Lagrangian penalties (they exist for "
              "--method al)")
EXACT_NU = "the exact cost-to-go keeps the equalities as constraints: no penalty nu"


def run(args: argparse.Namespace) -> dict[str, Any]:
    problem = oned_problem(T=args.T, k=args.k, target=args.target)
    plan = solve(problem, args.method, tol=args.tol)
    nu = args.nu if args.nu is not None else (plan.nu if plan.nu is not None else DEFAULT_NU)
    ctg = build_cost_to_go(problem, plan, mode=args.cost_to_go, nu=nu)
    H = args.H if args.H is not None else min(5, problem.T)
    shot = forward_shoot(ACMPC(plan, ctg, MPCConfig(H=H, rho=0.0, backend="clarabel",
                                                    tolerance=1e-12)))
    reasons = {f"{name}_reason": NO_PENALTY for name in ("mu", "nu")
               if getattr(plan, name) is None}
    if ctg.nu is None:
        reasons["cost_to_go_nu_reason"] = EXACT_NU
    return reasons | {
        "T": problem.T,
        "k": problem.k,
        "method": plan.method,
        "cost": plan.cost,
        "x": plan.x[:, 0],
        "kkt_residual": plan.kkt.max,
        "kkt": plan.kkt.as_dict(),
        "kkt_scaled": plan.kkt.scaled,
        "converged": bool(plan.info.get("converged", False)),
        "kappa": {name: plan.multipliers(name).ravel() for name in
                  ("final_position", "final_velocity")},
        "iterations": plan.iterations,
        "mu": plan.mu,
        "nu": plan.nu,
        "solve_time_s": plan.solve_time_s,
        "direct_cost": plan.cost,
        "H": H,
        "shooting_cost": shot.cost,
        "shooting_constraint_violation": shot.max_constraint_violation,
        "shooting_max_deviation": float(abs(shot.x - plan.x).max()),
        "cost_to_go": ctg.mode,
        "cost_to_go_nu": ctg.nu,
        "V_eigmax": ctg.eigmax(),
    }
