"""``acmpc oned``: solve the 1D example (thesis 5.1) and print the plan."""

from __future__ import annotations

import argparse
from typing import Any

from acmpc_lib.mpc import ACMPC, MPCConfig
from acmpc_lib.mpc.cost_to_go import build_cost_to_go
from acmpc_lib.solvers import METHODS, solve
from acmpc_lib.studies.shooting import forward_shoot
from acmpc_lib.tasks.oned import oned_problem

DEFAULT_NU = 1e3  # penalty of the penalised cost-to-go when the plan carries none (SQP)
TOL_RANGE = (1e-14, 1e-2)  # scaled KKT tolerance: below 1e-14 is under float resolution


def _tol(text: str) -> float:
    """``--tol``: a finite number in :data:`TOL_RANGE` (scaled KKT residual)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--tol must be a number, got '{text}'") from None
    lo, hi = TOL_RANGE
    if not (lo <= value <= hi):  # also rejects nan and inf
        raise argparse.ArgumentTypeError(
            f"--tol must be in [{lo:g}, {hi:g}] (a scaled KKT residual), got {text}")
    return value

NAME = "oned"
HELP = "solve the 1D example (5.1): rest-to-rest motion minimising squared differences"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--T", type=int, default=50, help="number of time steps (default 50)")
    parser.add_argument("--k", type=int, default=2, choices=(1, 2, 3),
                        help="penalised difference: 1 velocity, 2 acceleration, 3 jerk")
    parser.add_argument("--method", choices=sorted(METHODS), default="sqp",
                        help="offline solver: sqp (cvxpy+Clarabel) or al (augmented Lagrangian)")
    parser.add_argument("--target", type=float, default=1.0, help="final position x*_{T-1}")
    parser.add_argument("--tol", type=_tol, default=1e-9,
                        help="scaled KKT tolerance in [1e-14, 1e-2] (default 1e-9)")
    parser.add_argument("--cost-to-go", dest="cost_to_go", default="penalised",
                        choices=("penalised", "exact"),
                        help="cost-to-go: fixed augmented Lagrangian (penalty nu) or exact "
                        "(equalities kept as constraints)")
    parser.add_argument("--H", type=int, default=5,
                        help="horizon of the forward shooting (5.3) (default 5; 1 = thesis)")
    parser.add_argument("--nu", type=float, default=None,
                        help="equality penalty of the penalised cost-to-go (default: the AL "
                        f"plan's final nu, or {DEFAULT_NU:g} for an SQP plan)")


def run(args: argparse.Namespace) -> dict[str, Any]:
    problem = oned_problem(T=args.T, k=args.k, target=args.target)
    plan = solve(problem, args.method, tol=args.tol)
    nu = args.nu if args.nu is not None else (plan.nu if plan.nu is not None else DEFAULT_NU)
    ctg = build_cost_to_go(problem, plan, mode=args.cost_to_go, nu=nu)
    shot = forward_shoot(ACMPC(plan, ctg, MPCConfig(H=args.H, rho=0.0, backend="clarabel",
                                                    tolerance=1e-12)))
    return {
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
        "H": args.H,
        "shooting_cost": shot.cost,
        "shooting_constraint_violation": shot.max_constraint_violation,
        "shooting_max_deviation": float(abs(shot.x - plan.x).max()),
        "cost_to_go": ctg.mode,
        "cost_to_go_nu": ctg.nu,
        "V_eigmax": ctg.eigmax(),
    }
