"""``acmpc scenario N``: run closed-loop scenario 1-4 (thesis 5.2.4) and print its metrics.

    acmpc scenario 3 --json --seeds 4
    {"scenario": 3, "plan_cost": 0.0308, "params": {...},
     "controllers": {"replanning": {"cost": ..., "max_plan_error_rad": ..., ...}, ...}}

Controllers: scenario 1 and 4 ``acmpc``; scenario 2 ``acmpc_h1 .. acmpc_h50``; scenario 3
``replanning``, ``acmpc_h10``, ``acmpc_h2``, ``aclqr``, ``pid`` (the plain joint PID) and
``pid_ct`` (the computed-torque tracker). With ``--seeds K > 1`` every metric is
``{"mean", "std"}`` over the seeds ``S .. S+K-1``. ``plan_cost`` is the cost (5.5) of the
plan every controller executes; ``--noise-sigma 0`` shows how close each gets to it.
Between the samples each controller reports ``torque_max_nm``, ``torque_increment_rms_nm``
(``t >= 2``), ``intersample_gap_max_mm`` (planned sliding phase, 1 ms substeps) and
``contact_force_peak_n`` (whole run, substeps); ``--seam exact|smooth`` and
``--seam-weight W`` choose how positions become held torques
(:class:`acmpc_lib.arm.seam.ZeroOrderHoldSeam`).

``--robot`` runs the scenario on another arm (as ``acmpc plan --robot``): the plan and its
cost-to-go are built for that arm's task once and every controller and the simulator use
the same model. Scenario 2's start (1.3, -0.26) is the two-link arm's, so it is refused on
another robot; ``nmpc_h<H>`` builds its CasADi features from the arm's URDF
(:func:`acmpc_lib.mpc.nmpc.casadi_contact_point`). An arm with a 3-D contact point (the
UR5) runs the wipe of chapter 12 (:mod:`acmpc_lib.studies.wipe`): its period, the noise per
joint from its torque ratings, the PIDs' bandwidth for that period, a 0.02 rad band and, in
scenario 3, the push on the tool; ``--noise-sigma``, ``--pid-omega`` and ``--tolerance``
replace them.
"""

from __future__ import annotations

import argparse
import re
from dataclasses import replace
from typing import Any

from acmpc_lib.arm.seam import SMOOTH_WEIGHT, WEIGHT_MAX
from acmpc_lib.cli.validation import (
    BACKEND_CHOICES,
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
    robot_type,
)
from acmpc_lib.errors import ProblemDefinitionError

TABLE_OFFSET_MAX = 1.0  # [m] the arm reaches l1 + l2 = 1 m
TOLERANCE_MAX = 10.0  # [rad or m] wider than any distance in the arm's workspace

SCHEDULER_RE = re.compile(r"^(?:(?P<scheme>[a-z]+)://)?(?P<host>[\w.-]+):(?P<port>\d{1,5})$")
#: schemes the CLI can use, and why the others cannot
SCHEDULER_SCHEMES = {"tcp": "", "ws": "",
                     "tls": "it needs certificates, which the CLI cannot pass",
                     "wss": "it needs certificates, which the CLI cannot pass",
                     "inproc": "it only reaches a scheduler inside the same process",
                     "ucx": "it needs ucx-py and a UCX network"}
#: natural frequency of the PIDs [rad/s]: omega tau = 0.6 at the 10 ms period (scenario 3,
#: measured: both PIDs track better up to 60; the plain PID rings from 70, the
#: computed-torque one diverges from ~100, both from 150)
PID_OMEGA_MAX = 60.0
PID_OMEGA_REASON = ("omega tau = 0.6 at the 10 ms period; above it the discrete PIDs ring "
                    "(the plain one from 70 rad/s) and diverge (from ~100 rad/s)")
#: closed-loop runs (controllers x seeds) of one command
RUNS_MAX = 1200
RUNS_REASON = ("~0.5 s each (an NMPC run several s): 1200 runs, e.g. 200 seeds of scenario "
               "3's six controllers, take ~10 min")
#: deadline of the scheduler's answer (connection, handshake, a worker) [s]; a scheduler
#: on a network answers in milliseconds
SCHEDULER_TIMEOUT_S = 3.0


def scheduler_address(text: str) -> str:
    """``--scheduler``: a Dask scheduler address, ``tcp://host:port``, ``ws://host:port``
    or ``host:port`` (port 1..65535)."""
    m = SCHEDULER_RE.match(text.strip())
    if not m:
        raise argparse.ArgumentTypeError(
            f"--scheduler must be a Dask scheduler address like tcp://127.0.0.1:8786, "
            f"got {text[:80]!r}")
    scheme = m.group("scheme") or "tcp"
    why = SCHEDULER_SCHEMES.get(scheme, f"Dask knows no scheme {scheme!r}")
    if why:
        raise argparse.ArgumentTypeError(
            f"--scheduler {text.strip()[:80]}: the {scheme}:// protocol cannot be used from "
            f"the command line ({why}); use tcp://host:port")
    if not 1 <= int(m.group("port")) <= 65535:
        raise argparse.ArgumentTypeError(
            f"--scheduler {text.strip()}: the port must be 1..65535")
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
                        help="tolerance band for t_b (default 0.05 rad; 0.02 rad on an arm "
                             "with a 3-D contact point)")
    parser.add_argument("--space", choices=["joint", "ee"], default=None,
                        help="where t_b measures the distance to the plan (default joint)")
    parser.add_argument("--controllers", type=csv_words, default=None,
                        help="comma-separated controllers: the scenario's own, any of scenario 3's "
                             "(aclqr, replanning, pid, pid_ct, ...) or acmpc_h<H>")
    parser.add_argument("--noise-sigma", type=finite_float(0.0, 1e4, what="--noise-sigma",
                                                           reason="the arm's torques are a few "
                                                           "kN m; 25 is the thesis's"),
                        default=None, metavar="S",
                        help="std of the torque noise per joint and period [N m] "
                             "(default 25, the thesis's; on an arm with a 3-D contact point "
                             "0.5 %% of each joint's rated torque; 0 = noise-free)")
    parser.add_argument("--pid-omega", type=finite_float(0.0, PID_OMEGA_MAX, lo_open=True,
                                                         what="--pid-omega",
                                                         reason=PID_OMEGA_REASON),
                        default=None, metavar="W",
                        help="natural frequency of the PIDs' error dynamics [rad/s] "
                             "(default 2 pi 5 = 31.4; on an arm with a 3-D contact point "
                             "the thesis's omega tau at the wipe's period)")
    parser.add_argument("--jobs", type=positive_int(cpu_cap(), reason="the number of CPUs of "
                                                    "this machine; more processes only compete"),
                        default=None, help="parallel processes (at most the CPU count)")
    parser.add_argument("--scheduler", type=scheduler_address, default=None, metavar="ADDRESS",
                        help="run the seeds on a Dask cluster (e.g. tcp://host:8786); it must "
                             f"answer within {SCHEDULER_TIMEOUT_S:g} s and have a worker")
    parser.add_argument("--seam", choices=["smooth", "exact"], default="smooth",
                        help="how the controllers turn positions into held torques: smooth "
                             "(default; position and velocity in least squares) or exact "
                             "(samples the plan exactly, torques alternate)")
    parser.add_argument("--seam-weight", type=finite_float(
                            0.0, WEIGHT_MAX, what="--seam-weight",
                            reason="beyond ten periods of velocity weight the position is "
                                   "all but ignored"),
                        default=None, metavar="W",
                        help=f"the smooth seam's velocity weight beta in periods (default "
                             f"{SMOOTH_WEIGHT}); only with --seam smooth")
    parser.add_argument("--backend", choices=list(BACKEND_CHOICES), default="cvxpy",
                        help="the ACMPC step's QP path: cvxpy (default: the QP as a cvxpy "
                             "problem, the teaching path; each step structure compiled once "
                             "and kept in the folder of ACMPC_COMPILED_DIR, default "
                             "~/.cache/acmpc/compiled), clarabel (the same QP straight to "
                             "Clarabel) or daqp (an active-set workspace, the fast path)")
    parser.add_argument("--robot", type=robot_type, default="two-link",
                        help="two-link (default, the exact model), three-link-planar, ur5, or "
                        "the path of a URDF of such an arm (pinocchio)")
    parser.add_argument("--extension", action="store_true",
                        help="scenario 4: also run 'acmpc_extended' (ACMPC + the sliding "
                             "extension of thesis 6.2) beside 'acmpc'")


def validate(args: argparse.Namespace) -> None:
    """Seeds within range, horizons within the task (same rule as every subcommand, for
    ``--H`` and for the horizon in a controller's name), the controller names, and no option
    that the chosen scenario and controllers would ignore; everything before the plan is
    solved."""
    if args.seed + args.seeds - 1 > SEED_MAX:
        raise ProblemDefinitionError(
            f"seeds {args.seed}..{args.seed + args.seeds - 1} go above {SEED_MAX}.",
            term="seed", hint="use a smaller --seed.")
    if args.seam_weight is not None and args.seam != "smooth":
        raise ProblemDefinitionError(
            "--seam-weight is the smooth seam's velocity weight; the exact seam has none.",
            term="seam-weight", hint="drop --seam-weight or use --seam smooth.")
    if args.H:
        check_horizons(args.H, _task_T())
    controllers, _ = _controllers(args)
    args.task_config = None
    if args.robot != "two-link":
        _check_robot(args, controllers)
    if args.scheduler is not None:  # reachable, with a worker, before the plan is solved
        from acmpc_lib.studies.sweep import check_scheduler

        check_scheduler(args.scheduler, SCHEDULER_TIMEOUT_S)


def _check_robot(args: argparse.Namespace, controllers: dict[str, int | None]) -> None:
    """Build the robot and its task (``args.task_config``); refuse what only the two-link
    arm has."""
    from acmpc_lib.arm.robots import robot_model
    from acmpc_lib.tasks.three_link import course_task

    config = course_task(robot_model(args.robot))
    if args.number == 2 and int(config.arm.n) != 2:
        raise ProblemDefinitionError(
            f"scenario 2 starts the simulator at the two-link pose (1.3, -0.26) rad; --robot "
            f"{args.robot} has {config.arm.n} joints.", term="robot",
            hint="run scenario 1, 3 or 4 on this robot.")
    args.task_config = config


def _task_T() -> int:
    from acmpc_lib.tasks.sliding import TaskConfig

    return TaskConfig().T


def _controllers(args: argparse.Namespace) -> tuple[dict[str, int | None], dict[str, Any]]:
    """The controllers to run and the horizon override (raises on a bad selection and on
    an option the selection would ignore)."""
    from acmpc_lib.studies.scenarios import (
        PID_SCHEDULES,
        is_horizon_controller,
        scenario_controllers,
    )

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
        twice = sorted({c[:40] for c in wanted if wanted.count(c) > 1})
        if twice:
            raise ProblemDefinitionError(
                f"--controllers names {twice} more than once; each runs once.",
                term="controllers", hint="list every controller once.")
        # any scenario runs any named controller (scenario 3 has them all), e.g. the PIDs
        # noise-free in scenario 1
        named = {**scenario_controllers(3), **controllers}
        unknown = [c[:40] for c in wanted if c not in named and not is_horizon_controller(c)]
        if unknown:
            raise ProblemDefinitionError(
                f"scenario {n} has no controller {unknown}.", term="controllers",
                hint=f"choose from {sorted(named)} or acmpc_h<H>, acmpc_exact_h<H>, "
                     "nmpc_h<H>.")
        if "acmpc_extended" in controllers and "acmpc_extended" not in wanted:
            raise ProblemDefinitionError(
                f"--extension adds the controller 'acmpc_extended', but --controllers "
                f"{','.join(wanted)} leaves it out, so --extension would be ignored.",
                term="extension", hint="add acmpc_extended to --controllers, or drop "
                "--extension.")
        controllers = {c: named.get(c) for c in wanted}
    _check_used(args, controllers, overrides, PID_SCHEDULES)
    return controllers, overrides


def _check_used(args: argparse.Namespace, controllers: dict[str, int | None],
                overrides: dict[str, Any], pids: Any) -> None:
    """Every horizon within the task; no option the selected controllers would ignore."""
    from acmpc_lib.studies.scenarios import check_horizon, horizon_of

    T = _task_T()
    mpcs = [c for c in controllers if c not in pids]
    runs = len(controllers) * args.seeds
    if runs > RUNS_MAX:
        raise ProblemDefinitionError(
            f"{len(controllers)} controllers x {args.seeds} seeds = {runs} closed-loop runs, "
            f"above the cap {RUNS_MAX} ({RUNS_REASON}).", term="seeds",
            hint=f"use at most {max(1, RUNS_MAX // len(controllers))} seeds for "
                 f"{len(controllers)} controllers.")
    for name, h in controllers.items():
        H = h if h is not None else horizon_of(name, overrides.get("H", 5), T)
        if H is not None:
            check_horizon(name, H, T)
    names = ",".join(c[:40] for c in controllers)
    if args.pid_omega is not None and len(mpcs) == len(controllers):
        raise ProblemDefinitionError(
            f"--pid-omega sets the PIDs' gains, but scenario {args.number} runs no PID here "
            f"({names}), so it would be ignored.", term="pid_omega",
            hint="drop --pid-omega, or run scenario 3 (--controllers pid or pid_ct).")
    if args.rho is not None and not mpcs:
        raise ProblemDefinitionError(
            f"--rho is the MPC's tube weight, but only PIDs run here ({names}), so it would "
            "be ignored.", term="rho", hint="drop --rho, or add an MPC controller.")
    if args.H and args.controllers:
        if args.number in (1, 4):  # --H is the horizon of 'acmpc' (and its extension)
            used = any(c in controllers for c in ("acmpc", "acmpc_extended"))
            unused = [] if used else list(args.H)
        else:  # --H lists the acmpc_h<H> to compare
            unused = [h for h in args.H if f"acmpc_h{h}" not in controllers]
        if unused:
            what = ("the horizon of 'acmpc'" if args.number in (1, 4)
                    else "the horizons acmpc_h<H> to compare")
            raise ProblemDefinitionError(
                f"--H {' '.join(map(str, unused))} sets {what}, but --controllers {names} "
                "runs no such controller, so --H would be ignored.", term="H",
                hint="drop --H (the horizon is in the controller's name), or select the "
                     "controller it sets.")
    if args.scheduler is not None and args.jobs is not None:
        raise ProblemDefinitionError(
            "--jobs sets local processes, but --scheduler runs on the Dask cluster, so --jobs "
            "would be ignored.", term="jobs", hint="drop one of them.")


def run(args: argparse.Namespace) -> dict[str, Any]:
    from acmpc_lib.studies.scenarios import (
        horizon_of,
        plan_task,
        run_scenario,
        scenario_config,
    )

    n = args.number
    overrides: dict[str, Any] = {"rho": args.rho, "tolerance": args.tolerance,
                                 "tolerance_space": args.space,
                                 "table_offset": args.table_offset,
                                 "noise_sigma": args.noise_sigma, "pid_omega": args.pid_omega,
                                 "seam": args.seam, "seam_weight": args.seam_weight,
                                 **BACKEND_CHOICES[args.backend]}
    controllers, h_override = _controllers(args)
    overrides.update(h_override)
    task = getattr(args, "task_config", None)  # another robot (validate built its task)
    if task is None:
        config, planned = scenario_config(n, **overrides), None
    else:  # a 3-D arm runs the wipe's scenario (acmpc_lib.studies.wipe), a planar one the thesis's
        from acmpc_lib.studies.wipe import scenario_config_for

        planned = plan_task(replace(task, xi=scenario_config(n).xi))
        config = scenario_config_for(planned, n, **overrides)
    result = run_scenario(n, controllers, config, seed=args.seed, seeds=args.seeds,
                          n_jobs=args.jobs, scheduler=args.scheduler,
                          connect_timeout_s=SCHEDULER_TIMEOUT_S, planned=planned).to_json()
    # params says what ran: the horizon of every MPC controller; config.H only if used
    T = _task_T()
    params = result["params"]
    params["robot"] = getattr(args, "robot", "two-link")
    params["horizons"] = {c: (h if h is not None else horizon_of(c, config.H, T))
                          for c, h in controllers.items() if horizon_of(c, config.H, T)}
    if not any(c in controllers for c in ("acmpc", "acmpc_extended")):
        params["H"] = None
        params["H_reason"] = ("no controller named 'acmpc' ran; the horizon of each one is "
                              "in params.horizons")
    if config.seam == "exact":  # the exact seam has no weight: say so, do not report 0.8
        params["seam_weight"] = None
    for name, why in PARAM_REASONS.items():
        if params.get(name, 0) is None:
            params[f"{name}_reason"] = why
    return result


#: ``--backend`` -> the ScenarioConfig fields it sets
#: why a scenario parameter can be ``null`` (``<name>_reason`` beside it in ``params``)
PARAM_REASONS = {
    "solver": "the clarabel and cvxpy back-ends have their own solver (Clarabel)",
    "q0_sim": "the simulator starts at the plan's start",
    "disturbance_force": "this scenario has no push on the end-effector",
    "seam_weight": "the exact seam matches the next position only; it has no velocity weight",
}


def format_text(result: dict[str, Any]) -> None:
    """A small table: one line per controller."""
    print(f"scenario {result['scenario']}  (seeds {result['params']['seeds']}, "
          f"plan cost {result['plan_cost']:.6g})")
    keys = ["cost", "max_plan_error_rad", "eta_c", "t_b", "first_contact_time",
            "sliding_fraction", "contact_force_mean", "contact_force_max", "torque_max_nm",
            "torque_increment_rms_nm", "intersample_gap_max_mm", "contact_force_peak_n",
            "fallbacks", "max_step_time_s"]
    print("controller".ljust(12) + "".join(k[:12].rjust(14) for k in keys))
    for name, metrics in result["controllers"].items():
        cells = []
        for k in keys:
            v = metrics[k]
            if isinstance(v, dict):
                v = v["mean"]
            cells.append("-".rjust(14) if v is None else f"{v:14.4g}")
        print(name.ljust(12) + "".join(cells))
