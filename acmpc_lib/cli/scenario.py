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
import re
from typing import Any

from acmpc_lib.cli.validation import (
    RHO_MAX,
    RHO_REASON,
    SEED_MAX,
    SEEDS_MAX,
    SEEDS_REASON,
    check_horizons,
    cpu_cap,
    csv_words,
    finite_float,
    horizon_type,
    integer,
    positive_int,
)
from acmpc_lib.errors import ProblemDefinitionError

TABLE_OFFSET_MAX = 1.0  # [m] the arm reaches l1 + l2 = 1 m
TOLERANCE_MAX = 10.0  # [rad or m] wider than any distance in the arm's workspace

SCHEDULER_RE = re.compile(r"^(tcp|tls|inproc|ucx|ws|wss)://\S+$|^[\w.-]+:\d+$")


def scheduler_address(text: str) -> str:
    """``--scheduler``: a Dask scheduler address, ``tcp://host:port`` or ``host:port``."""
    if not SCHEDULER_RE.match(text.strip()):
        raise argparse.ArgumentTypeError(
            f"--scheduler must be a Dask scheduler address like tcp://127.0.0.1:8786, "
            f"got {text!r}")
    return text.strip()


NAME = "scenario"
HELP = "run closed-loop scenario 1-4 (plan vs closed loop, compliance, contact) and report metrics"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("number", type=int, choices=[1, 2, 3, 4], help="scenario 1..4")
    parser.add_argument("--seed", type=integer(0, SEED_MAX, reason="the seed range every NumPy "
                                               "generator accepts"),
                        default=0, help="first noise seed (default 0)")
    parser.add_argument("--seeds", type=positive_int(SEEDS_MAX, reason=SEEDS_REASON), default=1,
                        help=f"number of seeds, 1..{SEEDS_MAX} (default 1)")
    parser.add_argument("--H", type=horizon_type(), nargs="+", default=None,
                        help="ACMPC horizon(s): scenario 1/4 the horizon (default 5); "
                             "scenario 2/3 the list of horizons to compare")
    parser.add_argument("--table-offset", type=finite_float(
                            -TABLE_OFFSET_MAX, TABLE_OFFSET_MAX,
                            reason="the arm reaches l1 + l2 = 1 m"), default=None,
                        help="move the simulator's table up by D metres (default 0; "
                             "scenario 4: 0.05)")
    parser.add_argument("--rho", type=finite_float(0.0, RHO_MAX, reason=RHO_REASON),
                        default=None, help="tube weight (default 1)")
    parser.add_argument("--tolerance", type=finite_float(
                            0.0, TOLERANCE_MAX, lo_open=True,
                            reason="wider than any distance in the arm's workspace"),
                        default=None,
                        help="tolerance band for t_b (default 0.05 rad)")
    parser.add_argument("--space", choices=["joint", "ee"], default=None,
                        help="where t_b measures the distance to the plan (default joint)")
    parser.add_argument("--controllers", type=csv_words, default=None,
                        help="comma-separated subset of the scenario's controllers")
    parser.add_argument("--noise-sigma", type=finite_float(0.0, 1e4, what="--noise-sigma",
                                                           reason="the arm's torques are a few "
                                                           "kN m; 25 is the thesis's"),
                        default=25.0, metavar="S",
                        help="std of the torque noise per joint and period [N m] "
                             "(default 25, the thesis's; 0 = noise-free)")
    parser.add_argument("--pid-omega", type=finite_float(0.0, 1e3, lo_open=True,
                                                         what="--pid-omega",
                                                         reason="above 1000 rad/s the error "
                                                         "dynamics outrun the 10 ms period"),
                        default=None, metavar="W",
                        help="natural frequency of the PIDs' error dynamics [rad/s] "
                             "(default 2 pi 5 = 31.4)")
    parser.add_argument("--jobs", type=positive_int(cpu_cap(), reason="the number of CPUs of "
                                                    "this machine; more processes only compete"),
                        default=None, help="parallel processes (at most the CPU count)")
    parser.add_argument("--scheduler", type=scheduler_address, default=None, metavar="ADDRESS",
                        help="run the seeds on a Dask cluster (e.g. tcp://host:8786)")
    parser.add_argument("--extension", action="store_true",
                        help="scenario 4: also run 'acmpc_extended' (ACMPC + the sliding "
                             "extension of thesis 6.2) beside 'acmpc'")


def validate(args: argparse.Namespace) -> None:
    """Seeds within range, horizons within the task (same rule as every subcommand), the
    controller names; everything before the plan is solved."""
    if args.seed + args.seeds - 1 > SEED_MAX:
        raise ProblemDefinitionError(
            f"seeds {args.seed}..{args.seed + args.seeds - 1} go above {SEED_MAX}.",
            term="seed", hint="use a smaller --seed.")
    if args.H:
        from acmpc_lib.tasks.sliding import TaskConfig

        check_horizons(args.H, TaskConfig().T)
    _controllers(args)


def _controllers(args: argparse.Namespace) -> tuple[dict[str, int | None], dict[str, Any]]:
    """The controllers to run and the horizon override (raises on a bad selection)."""
    from acmpc_lib.studies.scenarios import is_horizon_controller, scenario_controllers

    n = args.number
    overrides: dict[str, Any] = {}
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
        wanted = args.controllers
        unknown = [c for c in wanted if c not in controllers and not is_horizon_controller(c)]
        if unknown:
            raise ProblemDefinitionError(
                f"scenario {n} has no controller {unknown}.", term="controllers",
                hint=f"choose from {sorted(controllers)} or acmpc_h<H>, acmpc_exact_h<H>, "
                     "nmpc_h<H>.")
        controllers = {c: controllers.get(c) for c in wanted}
    return controllers, overrides


def run(args: argparse.Namespace) -> dict[str, Any]:
    from acmpc_lib.studies.scenarios import run_scenario, scenario_config

    n = args.number
    overrides: dict[str, Any] = {"rho": args.rho, "tolerance": args.tolerance,
                                 "tolerance_space": args.space,
                                 "table_offset": args.table_offset,
                                 "noise_sigma": args.noise_sigma, "pid_omega": args.pid_omega}
    controllers, h_override = _controllers(args)
    overrides.update(h_override)
    config = scenario_config(n, **overrides)
    result = run_scenario(n, controllers, config, seed=args.seed, seeds=args.seeds,
                          n_jobs=args.jobs, scheduler=args.scheduler)
    out = result.to_json()
    params = out["params"]
    for name, why in PARAM_REASONS.items():
        if params.get(name, 0) is None:
            params[f"{name}_reason"] = why
    return out


#: why a scenario parameter can be ``null`` (``<name>_reason`` beside it in ``params``)
PARAM_REASONS = {
    "q0_sim": "the simulator starts at the plan's start",
    "disturbance_force": "this scenario has no push on the end-effector",
}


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
