"""``acmpc scenario N``: run closed-loop scenario 1-4 (thesis 5.2.4) and print its metrics.

    acmpc scenario 3 --json --seeds 4
    {"scenario": 3, "plan_cost": 0.0308, "params": {...},
     "controllers": {"replanning": {"cost": ..., "max_plan_error_rad": ..., ...}, ...}}

Controllers: scenario 1 and 4 ``acmpc``; scenario 2 ``acmpc_h1 .. acmpc_h50``; scenario 3
``replanning``, ``acmpc_h10``, ``acmpc_h2``, ``aclqr``, ``pid`` (the plain joint PID) and
``pid_ct`` (the computed-torque tracker). With ``--seeds K > 1`` every metric is
``{"mean", "std"}`` over the seeds ``S .. S+K-1``. ``plan_cost`` is the cost (5.5) of the
plan every controller executes; ``--noise-sigma 0`` shows how close each gets to it.
"""

from __future__ import annotations

import argparse
from typing import Any

from acmpc_lib.errors import ProblemDefinitionError

NAME = "scenario"
HELP = "run closed-loop scenario 1-4 (plan vs closed loop, compliance, contact) and report metrics"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("number", type=int, choices=[1, 2, 3, 4], help="scenario 1..4")
    parser.add_argument("--seed", type=int, default=0, help="first noise seed (default 0)")
    parser.add_argument("--seeds", type=int, default=1, help="number of seeds (default 1)")
    parser.add_argument("--H", type=int, nargs="+", default=None,
                        help="ACMPC horizon(s): scenario 1/4 the horizon (default 5); "
                             "scenario 2/3 the list of horizons to compare")
    parser.add_argument("--table-offset", type=float, default=None,
                        help="move the simulator's table up by D metres (default 0; "
                             "scenario 4: 0.05)")
    parser.add_argument("--rho", type=float, default=None, help="tube weight (default 1)")
    parser.add_argument("--tolerance", type=float, default=None,
                        help="tolerance band for t_b (default 0.05 rad)")
    parser.add_argument("--space", choices=["joint", "ee"], default=None,
                        help="where t_b measures the distance to the plan (default joint)")
    parser.add_argument("--controllers", type=str, default=None,
                        help="comma-separated subset of the scenario's controllers")
    parser.add_argument("--noise-sigma", type=float, default=25.0, metavar="S",
                        help="std of the torque noise per joint and period [N m] "
                             "(default 25, the thesis's; 0 = noise-free)")
    parser.add_argument("--pid-omega", type=float, default=None, metavar="W",
                        help="natural frequency of the PIDs' error dynamics [rad/s] "
                             "(default 2 pi 5 = 31.4)")
    parser.add_argument("--jobs", type=int, default=None, help="parallel processes")
    parser.add_argument("--scheduler", type=str, default=None, metavar="ADDRESS",
                        help="run the seeds on a Dask cluster (e.g. tcp://host:8786)")
    parser.add_argument("--extension", action="store_true",
                        help="scenario 4: also run 'acmpc_extended' (ACMPC + the sliding "
                             "extension of thesis 6.2) beside 'acmpc'")


def run(args: argparse.Namespace) -> dict[str, Any]:
    from acmpc_lib.studies.scenarios import (
        is_horizon_controller,
        run_scenario,
        scenario_config,
        scenario_controllers,
    )

    n = args.number
    overrides: dict[str, Any] = {"rho": args.rho, "tolerance": args.tolerance,
                                 "tolerance_space": args.space,
                                 "table_offset": args.table_offset,
                                 "noise_sigma": args.noise_sigma, "pid_omega": args.pid_omega}
    if not (args.noise_sigma >= 0 and args.noise_sigma < float("inf")):
        raise ProblemDefinitionError(f"--noise-sigma must be a finite number >= 0, got "
                                     f"{args.noise_sigma}.", term="noise_sigma",
                                     hint="e.g. --noise-sigma 0 (noise-free) or 25.")
    if args.pid_omega is not None and not (0 < args.pid_omega < float("inf")):
        raise ProblemDefinitionError(f"--pid-omega must be a finite number > 0, got "
                                     f"{args.pid_omega}.", term="pid_omega",
                                     hint="e.g. --pid-omega 31.4 (rad/s).")
    horizons = args.H
    if n in (1, 4) and horizons:
        if len(horizons) != 1:
            raise ProblemDefinitionError(f"scenario {n} takes one horizon, got {horizons}.",
                                         term="H", hint="e.g. --H 10")
        overrides["H"] = horizons[0]
        horizons = None
    controllers = scenario_controllers(n, horizons)
    if getattr(args, "extension", False):
        if n != 4:
            raise ProblemDefinitionError("--extension belongs to scenario 4 (moved table).",
                                         term="extension", hint="use: acmpc scenario 4 "
                                         "--extension --table-offset D")
        controllers["acmpc_extended"] = controllers.get("acmpc")
    if args.controllers:
        wanted = [c.strip() for c in args.controllers.split(",") if c.strip()]
        unknown = [c for c in wanted if c not in controllers and not is_horizon_controller(c)]
        if unknown:
            raise ProblemDefinitionError(
                f"scenario {n} has no controller {unknown}.", term="controllers",
                hint=f"choose from {sorted(controllers)} or acmpc_h<H>, acmpc_exact_h<H>, "
                     "nmpc_h<H>.")
        controllers = {c: controllers.get(c) for c in wanted}
    config = scenario_config(n, **overrides)
    result = run_scenario(n, controllers, config, seed=args.seed, seeds=args.seeds,
                          n_jobs=args.jobs, scheduler=args.scheduler)
    return result.to_json()


def format_text(result: dict[str, Any]) -> None:
    """A small table: one line per controller."""
    print(f"scenario {result['scenario']}  (seeds {result['params']['seeds']}, "
          f"plan cost {result['plan_cost']:.6g})")
    keys = ["cost", "max_plan_error_rad", "eta_c", "t_b", "first_contact_time",
            "sliding_fraction", "contact_force_mean", "contact_force_max", "fallbacks",
            "max_step_time_s"]
    print("controller".ljust(12) + "".join(k[:12].rjust(14) for k in keys))
    for name, metrics in result["controllers"].items():
        cells = []
        for k in keys:
            v = metrics[k]
            if isinstance(v, dict):
                v = v["mean"]
            cells.append("-".rjust(14) if v is None else f"{v:14.4g}")
        print(name.ljust(12) + "".join(cells))
