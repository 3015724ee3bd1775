"""``acmpc shoot``: forward shooting of the sliding task over horizons vs the direct cost."""

from __future__ import annotations

import argparse
from typing import Any

from acmpc_lib.cli.validation import (
    BACKEND_CHOICES,
    Q_MAX,
    Q_REASON,
    RHO_MAX,
    RHO_REASON,
    bounded_float,
    check_horizons,
    finite_float,
    horizon_type,
    nonempty,
    xi_type,
)
from acmpc_lib.errors import ProblemDefinitionError
from acmpc_lib.mpc import LINEARIZATIONS
from acmpc_lib.mpc.cost_to_go import MODES
from acmpc_lib.studies.shooting_task import check_direct_is_lower_bound, shoot_task
from acmpc_lib.tasks.sliding import TaskConfig, generate_trajectory

NAME = "shoot"
HELP = "forward-shoot the sliding task (5.5) with the ACMPC step for several horizons H"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--xi", type=xi_type(), default=0.025,
                        help="pull-to-table weight xi of the plan (default 0.025)")
    parser.add_argument("--rho", type=finite_float(0.0, RHO_MAX, reason=RHO_REASON), default=0.0,
                        help="tube weight rho (default 0, as in the thesis's Fig 5.4)")
    parser.add_argument("--H", type=horizon_type(), nargs="+", default=[1, 2, 5, 10, 20, 50],
                        help="horizons to shoot with (default 1 2 5 10 20 50)")
    parser.add_argument("--backend", choices=[*BACKEND_CHOICES, "qpsolvers"],
                        default="cvxpy",
                        help="the ACMPC step's QP path, as for acmpc scenario: cvxpy "
                             "(default: the QP as a cvxpy problem, the teaching path; each "
                             "step structure compiled once and kept in the folder of "
                             "ACMPC_COMPILED_DIR), clarabel (the same QP straight to "
                             "Clarabel), daqp (the active-set workspace, the fast path), or "
                             "qpsolvers with --solver")
    parser.add_argument("--solver", type=nonempty, default=None,
                        help="qpsolvers solver for --backend qpsolvers (default daqp)")
    parser.add_argument("--cost-to-go", choices=[m for m in MODES if m != "fixed"],
                        default="penalised", help="cost-to-go mode (default penalised)")
    parser.add_argument("--linearization", choices=LINEARIZATIONS, default="plan",
                        help="linearize about the plan or the previous prediction")
    parser.add_argument("--start", type=bounded_float(Q_MAX, Q_REASON), nargs=2,
                        metavar=("Q1", "Q2"), default=None,
                        help="start the shooting at rest at (Q1, Q2) [rad] instead of the "
                        "plan's start; the direct cost is then re-solved from there")


def validate(args: argparse.Namespace) -> None:
    """Horizons within the task; ``--solver`` only with ``--backend qpsolvers`` and known."""
    check_horizons(args.H, TaskConfig().T)
    if args.solver is not None:
        if args.backend != "qpsolvers":
            raise ProblemDefinitionError(
                f"--solver {args.solver} only applies with --backend qpsolvers (the "
                f"{args.backend} back-end has its own solver).", term="solver",
                hint="add --backend qpsolvers, or drop --solver.")
        import qpsolvers

        if args.solver not in qpsolvers.available_solvers:
            raise ProblemDefinitionError(
                f"qpsolvers has no installed solver {args.solver!r}.", term="solver",
                hint=f"choose from {sorted(qpsolvers.available_solvers)}.")


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Shoot for every H; return costs, worst true table violations, direct cost, fallbacks.

    ``backend`` and ``solver`` in the result are the library's (``--backend daqp`` is
    ``backend="qpsolvers"``, ``solver="daqp"``, as in ``acmpc scenario``)."""
    plan_result = generate_trajectory(TaskConfig(xi=args.xi))
    if args.backend == "qpsolvers":
        backend, solver = "qpsolvers", args.solver or "daqp"
    else:
        choice = BACKEND_CHOICES[args.backend]
        backend, solver = choice["backend"], choice["solver"] or "clarabel"
    curve = shoot_task(plan_result, args.H, rho=args.rho, cost_to_go=args.cost_to_go,
                       linearization=args.linearization,
                       start=None if args.start is None else tuple(args.start),
                       backend=backend, solver=solver)
    check = check_direct_is_lower_bound(curve)
    out = curve.as_dict()
    out["solver"] = solver
    out["lower_bound_holds"] = check.holds
    return out


def format_text(result: dict[str, Any]) -> None:
    """Human-readable table."""
    print(f"forward shooting, xi = {result['xi']:g}, rho = {result['rho']:g}, cost-to-go "
          f"{result['cost_to_go']}, linearization {result['linearization']}, backend "
          f"{result['backend']}; direct cost {result['direct_cost']:.8g}")
    print(f"{'H':>3} {'cost':>14} {'rel. excess':>12} {'table viol. [m]':>16} "
          f"{'final err.':>11} {'fallbacks':>9}")
    for row in zip(result["H"], result["cost"], result["relative_excess"],
                   result["max_table_violation"], result["final_violation"],
                   result["fallbacks"], strict=True):
        H, cost, rel, tv, fv, fb = row
        print(f"{H:3d} {cost:14.8g} {rel:12.3e} {tv:16.2e} {fv:11.2e} {fb:9d}")
    print("no feasible run beats the direct optimum:", result["lower_bound_holds"])
