"""``acmpc bench``: a quick version of benchmarks 1-3 (offline solve, one MPC step, sweep and
closed loop), medians measured side by side in one run, in under a minute.

    acmpc bench --json                  # everything, one JSON object
    acmpc bench --only ocp --repeats 3  # one section
    acmpc bench --robot three-link-planar --only step   # another arm (or a URDF path)

``--robot`` (as ``acmpc plan --robot``) times the same sections on another arm's sliding task:
the offline solve (beside IPOPT; rai KOMO is posed for the two-link arm only), the step, the
sweep, the closed loop and the NMPC step (shot from the plan's own start; on the two-link arm
from scenario 2's).

Layout of the JSON object (times are medians; ``null`` for anything that did not run, with
a ``<name>_reason`` beside it and the reason under ``"skipped"``)::

    {"ocp": {"sqp_s", "al_s", "al_sqp_s", "ipopt_s", "komo_s", "costs": {...}, ...},
     "ocp_scaling": {"T": [50, 100, 200], "sqp_s": [...], "al_s": [...], "al_sqp_s": [...],
                     "ipopt_s": [...], "komo_s": [...], "ratio_to_ipopt": {...},
                     "auto": [...], "auto_to_ipopt": [...], "best_to_ipopt": [...],
                     "iterations": {...}, "kkt_scaled": {...}, ...},  # null: not installed
     "step": {"H": [...], "cvxpy_ms": [...], "clarabel_bare_ms": [...], "fast_ms": [...],
              "fast_solver": str, "solvers_ms": {NAME: [...]},
              "solvers_fallbacks": {NAME: [...]},  # steps the solver did not answer
              "cvxpy_to_bare_clarabel": [...], "fast_to_bare_daqp": [...], ...},  # ratios
     "sweep_s": float,                      # shooting sweep H = 1..50 at one xi
     "sweep_backends": {"clarabel_s", "cvxpy_s", "cvxpy_folder_s", "cvxpy_to_clarabel",
                        "cvxpy_folder_to_clarabel", "rounds", ...},  # the sweep on each path
     "closed_loop_realtime_factor": float,  # scenario 1, H = 10: 0.5 s / wall time
     "closed_loop_backends": {...},         # scenario 3, 8 seeds, the same three paths
                                            # (set-up, and compiling or reading, included)
     "nmpc_step_ms": {"H": [...], "median": [...], "p99": [...], "acmpc_median": [...]},
     "robot": str, "n_joints": int, "skipped": {what: why}, "machine": {...}}

The peers (CasADi + IPOPT, rai KOMO) are optional: ``pip install -r
benchmarks/requirements.txt``. The MPC-step and closed-loop numbers come from the functions
of ``benchmarks/bench_mpc_step.py`` and ``benchmarks/bench_closed_loop.py`` (loaded from the
repository), the sweep from ``benchmarks/bench_sweep.py``. The full benchmarks are those
scripts; see ``benchmarks/README.md``.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import platform
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

from acmpc_lib.cli.validation import (
    REPEATS_MAX,
    REPEATS_REASON,
    check_horizons,
    csv_list,
    horizon_type,
    positive_int,
    robot_type,
    xi_type,
)

NAME = "bench"
HELP = "quick benchmarks: offline solve vs IPOPT/KOMO, one MPC step per QP solver, sweep, loop"

SECTIONS = ("ocp", "step", "sweep", "closed_loop", "nmpc")
QUICK_HORIZONS = (1, 2, 5, 10, 20, 50)
QUICK_SWEEP_HMAX = 50


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--only", choices=SECTIONS, action="append",
                        help="run only this section (repeatable); default: all")
    parser.add_argument("--repeats", type=positive_int(REPEATS_MAX, reason=REPEATS_REASON),
                        default=3,
                        help="timed repeats per figure (median reported); default 3")
    parser.add_argument("--step-repeats", type=positive_int(REPEATS_MAX, reason=REPEATS_REASON),
                        default=1,
                        help="replays of the whole task per horizon in the step timing "
                             "(each replay is T = 50 steps); default 1")
    parser.add_argument("--xi", type=xi_type(), default=0.025,
                        help="pull-to-table weight of the offline task; default 0.025")
    parser.add_argument("--horizons", type=csv_list(horizon_type(), what="horizon"),
                        default=list(QUICK_HORIZONS),
                        help="MPC horizons of the step timing, comma separated")
    parser.add_argument("--no-peers", action="store_true",
                        help="skip CasADi+IPOPT and rai KOMO even when installed")
    parser.add_argument("--robot", type=robot_type, default="two-link",
                        help="two-link (default, the exact model), three-link-planar, ur5, or "
                        "the path of a URDF of such an arm (pinocchio): the "
                        "sections on that arm's sliding task (no peers, no NMPC)")


def benchmarks_dir() -> Path:
    """``benchmarks/`` of the repository this library was installed from (editable)."""
    return Path(__file__).resolve().parents[2] / "benchmarks"


def load_benchmark(name: str) -> ModuleType | None:
    """Import ``benchmarks/<name>.py`` as a module, ``None`` when the file is missing."""
    path = benchmarks_dir() / f"{name}.py"
    if not path.exists():
        return None
    spec = importlib.util.spec_from_file_location(f"acmpc_benchmarks_{name}", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def _machine() -> dict[str, Any]:
    return {"python": platform.python_version(), "platform": platform.platform(),
            "cpus": os.cpu_count()}


def _ocp(args: argparse.Namespace, skipped: dict[str, str]) -> dict[str, Any]:
    from acmpc_lib.bench.ocp import PEERS, compare_ocp

    peers = () if args.no_peers else PEERS
    cmp = compare_ocp(args.xi, repeats=args.repeats, peers=peers,
                      config=getattr(args, "task_config", None))
    out = cmp.as_dict()
    for name in PEERS:
        if args.no_peers:
            skipped[f"ocp.{name}"] = "skipped: --no-peers"
        elif name in out["skipped"]:
            skipped[f"ocp.{name}"] = out["skipped"][name]
        out.setdefault(f"{name}_s", None)
        out["costs"].setdefault(name, None)
    return out


def _ocp_scaling(args: argparse.Namespace, skipped: dict[str, str]) -> dict[str, Any]:
    from acmpc_lib.bench.ocp import PEERS, ocp_scaling

    out = ocp_scaling(xi=args.xi, repeats=args.repeats, peers=() if args.no_peers else PEERS,
                      config=getattr(args, "task_config", None))
    for name, why in out["skipped"].items():
        skipped[f"ocp_scaling.{name}"] = "skipped: --no-peers" if args.no_peers else why
    return out


def validate(args: argparse.Namespace) -> None:
    """The step-timing horizons lie within the task (same rule as every subcommand); another
    ``--robot``: its arm and task are built (a URDF is read) before anything is timed."""
    from acmpc_lib.tasks.sliding import TaskConfig

    args.task_config = None
    if getattr(args, "robot", "two-link") != "two-link":
        from acmpc_lib.arm.robots import robot_model
        from acmpc_lib.tasks.three_link import course_task

        args.task_config = course_task(robot_model(args.robot), xi=args.xi)
    task = args.task_config or TaskConfig()
    check_horizons(args.horizons, task.T, option="--horizons")


def _step(args: argparse.Namespace, skipped: dict[str, str]) -> dict[str, Any] | None:
    horizons = list(args.horizons)
    mod = load_benchmark("bench_mpc_step")
    fn = getattr(mod, "quick_step_benchmark", None) if mod is not None else None
    if fn is None:
        skipped["step"] = ("skipped: benchmarks/bench_mpc_step.py with quick_step_benchmark("
                           "horizons, repeats) not available")
        return None
    return fn(horizons=horizons, repeats=args.step_repeats,
              config=getattr(args, "task_config", None))


def _sweep(args: argparse.Namespace, skipped: dict[str, str]) -> float | None:
    mod = load_benchmark("bench_sweep")
    fn = getattr(mod, "quick_sweep_seconds", None) if mod is not None else None
    if fn is None:
        skipped["sweep_s"] = "skipped: benchmarks/bench_sweep.py not available"
        return None
    try:
        return float(fn(xi=args.xi, hmax=QUICK_SWEEP_HMAX,
                        config=getattr(args, "task_config", None)))
    except ImportError as exc:
        skipped["sweep_s"] = f"skipped: {exc}"
        return None


def _planned(config: Any = None) -> Any:
    """The planned sliding task (xi = 0.025) of the two-link arm, or of ``config`` (a
    ``TaskConfig`` on another arm, its xi replaced)."""
    from dataclasses import replace

    from acmpc_lib.studies.scenarios import plan_task, planned_task

    return planned_task(0.025) if config is None else plan_task(replace(config, xi=0.025))


def closed_loop_realtime_factor(H: int = 10, repeats: int = 1, config: Any = None) -> float:
    """``duration / wall time`` of scenario 1 (ACMPC, direct Clarabel back-end), median.

    Uses the public scenario API (``acmpc_lib.studies.scenarios``) the same way as
    ``benchmarks/bench_closed_loop.py``; one untimed warm-up run first. ``config``: the task
    on another arm (``acmpc bench --robot``; on one with a 3-D contact point the wipe's
    scenario 1, :func:`acmpc_lib.studies.wipe.wipe_config`).
    """
    from acmpc_lib.bench.timing import measure
    from acmpc_lib.studies.scenarios import (
        make_controller,
        make_simulator,
        run_closed_loop,
    )
    from acmpc_lib.studies.wipe import scenario_config_for

    planned = _planned(config)
    cfg = scenario_config_for(planned, 1, H=H, backend="clarabel")
    plan = planned.plan
    ctrl = make_controller("acmpc", planned, cfg)
    duration = plan.problem.T * planned.task.config.tau

    def once():
        return run_closed_loop(ctrl, make_simulator(planned, cfg, 0), plan.x,
                               plan.problem.prefix)

    return duration / measure(once, repeats=repeats, warmup=1).median_s


def _backends(run: Any, rounds: int = 3) -> dict[str, Any]:
    """Wall times [s] of ``run(backend, compiled)`` on the direct Clarabel back-end, on cvxpy
    compiling every structure in this process, and on cvxpy reading them from a folder of
    compiled steps that an untimed run filled first (what every run after the first pays).

    The direct and the folder runs take turns for ``rounds`` rounds and report medians: a
    study takes a few seconds, and on a shared machine one run of each had put a 1.5x burst
    of load into the ratio (1.49 once, 0.88-1.16 in the runs around it). The compiling run
    (``cvxpy_s``) is timed once: it is there to show what the folder saves.
    """
    import tempfile
    import time

    import numpy as np

    from acmpc_lib.mpc import CompiledSteps

    def timed(backend: str, compiled: Any) -> float:
        t0 = time.perf_counter()
        run(backend, compiled)
        return time.perf_counter() - t0

    samples: dict[str, list[float]] = {"clarabel": [], "cvxpy_folder": []}
    with tempfile.TemporaryDirectory() as folder:
        run("cvxpy", CompiledSteps(directory=folder))  # fills the folder (untimed)
        cvxpy_s = timed("cvxpy", CompiledSteps())
        for _ in range(int(rounds)):
            samples["clarabel"].append(timed("clarabel", None))
            samples["cvxpy_folder"].append(timed("cvxpy", CompiledSteps(directory=folder)))
    out: dict[str, Any] = {"clarabel_s": float(np.median(samples["clarabel"])),
                           "cvxpy_s": cvxpy_s,
                           "cvxpy_folder_s": float(np.median(samples["cvxpy_folder"])),
                           "rounds": int(rounds)}
    out["cvxpy_to_clarabel"] = out["cvxpy_s"] / out["clarabel_s"]
    out["cvxpy_folder_to_clarabel"] = out["cvxpy_folder_s"] / out["clarabel_s"]
    return out


def closed_loop_backends(seeds: int = 8, config: Any = None, rounds: int = 3) -> dict[str, Any]:
    """Scenario 3 (its six controllers, ``seeds`` seeds, one process) on the three paths of
    :func:`_backends`, set-up included: what a study pays. The plan is made once, outside the
    timing. ``config``: the task on another arm (with a 3-D contact point: the wipe's scenario
    3, chapter 12)."""
    from acmpc_lib.studies.scenarios import run_scenario, scenario_controllers
    from acmpc_lib.studies.wipe import scenario_config_for

    planned = _planned(config)

    def run(backend: str, compiled: Any) -> None:
        run_scenario(3, scenario_controllers(3), scenario_config_for(planned, 3, backend=backend),
                     seed=0, seeds=int(seeds), n_jobs=1, planned=planned, compiled=compiled)

    return {"scenario": 3, "seeds": int(seeds), "n_jobs": 1, **_backends(run, rounds)}


def sweep_backends(hmax: int = 50, config: Any = None, rounds: int = 3) -> dict[str, Any]:
    """The forward-shooting sweep of Fig 5.4 (``H = 1 .. hmax``, one process) on the three
    paths of :func:`_backends`; the plan and its cost-to-go are made once, outside."""
    from acmpc_lib.mpc.cost_to_go import build_cost_to_go
    from acmpc_lib.studies.shooting import shooting_sweep

    planned = _planned(config)
    ctg = build_cost_to_go(planned.problem, planned.plan)

    def run(backend: str, compiled: Any) -> None:
        shooting_sweep(planned.plan, ctg, range(1, int(hmax) + 1), backend=backend,
                       compiled=compiled)

    return {"H": [1, int(hmax)], **_backends(run, rounds)}


def _closed_loop(args: argparse.Namespace, skipped: dict[str, str]) -> float | None:
    config = getattr(args, "task_config", None)
    mod = load_benchmark("bench_closed_loop")
    fn = getattr(mod, "realtime_factor", None) if mod is not None else None
    try:
        return float(fn() if fn is not None and config is None else closed_loop_realtime_factor(
            repeats=args.repeats, config=config))
    except ImportError as exc:
        skipped["closed_loop_realtime_factor"] = f"skipped: {exc}"
        return None


def _nmpc(args: argparse.Namespace) -> dict[str, Any]:
    """NMPC (CasADi + IPOPT) step times beside ACMPC's, see acmpc_lib.bench.nmpc_timing."""
    from acmpc_lib.bench.nmpc_timing import nmpc_step_timing

    horizons = list(args.horizons)
    return nmpc_step_timing(horizons, xi=args.xi,
                            config=getattr(args, "task_config", None)).as_dict()


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Run the selected sections; see the module docstring for the layout."""
    sections = set(args.only or SECTIONS)
    skipped: dict[str, str] = {}
    result: dict[str, Any] = {"ocp": None, "ocp_scaling": None, "step": None, "sweep_s": None,
                              "sweep_backends": None, "closed_loop_realtime_factor": None,
                              "closed_loop_backends": None, "nmpc_step_ms": None}
    if "ocp" in sections:
        result["ocp"] = _ocp(args, skipped)
        result["ocp_scaling"] = _ocp_scaling(args, skipped)
    if "step" in sections:
        result["step"] = _step(args, skipped)
    config = getattr(args, "task_config", None)
    if "sweep" in sections:
        result["sweep_s"] = _sweep(args, skipped)
        result["sweep_backends"] = sweep_backends(config=config, rounds=args.repeats)
    if "closed_loop" in sections:
        result["closed_loop_realtime_factor"] = _closed_loop(args, skipped)
        result["closed_loop_backends"] = closed_loop_backends(config=config,
                                                              rounds=args.repeats)
    if "nmpc" in sections:
        result["nmpc_step_ms"] = _nmpc(args)
    explain_nulls(result, lambda path: _why_null(path, sections, skipped))
    result["robot"] = getattr(args, "robot", "two-link")
    result["n_joints"] = 2 if config is None else int(config.arm.n)
    result["skipped"] = skipped
    result["machine"] = _machine()
    return result


#: the section of each top-level key of the result
_SECTION_OF = {"ocp": "ocp", "ocp_scaling": "ocp", "step": "step", "sweep_s": "sweep",
               "sweep_backends": "sweep",
               "closed_loop_realtime_factor": "closed_loop",
               "closed_loop_backends": "closed_loop", "nmpc_step_ms": "nmpc"}


def _why_null(path: str, sections: set[str], skipped: dict[str, str]) -> str:
    """Why the value at ``path`` (``ocp.costs.komo``) is ``null``: its section was not
    selected, or the skipped peer or section it belongs to, with the reason recorded."""
    parts = path.split(".")
    section = _SECTION_OF.get(parts[0], parts[0])
    if section not in sections:
        return f"not run: section {section!r} not selected (--only {' '.join(sorted(sections))})"
    names = {q.removesuffix("_s").split("@")[0] for q in parts[1:]}
    for key, why in skipped.items():
        top, _, name = key.partition(".")
        if top == parts[0] and (not name or name.split("@")[0] in names):
            return f"{name or top} {why}" if name else why
    peers = sorted(k.partition(".")[2] for k in skipped if k.startswith(parts[0] + "."))
    if peers:
        return f"needs a peer that did not run ({', '.join(peers)}; see \"skipped\")"
    return "not measured in this run (see \"skipped\")"


def explain_nulls(obj: Any, why: Any, path: str = "") -> None:
    """Give every ``null`` of ``obj`` a ``<key>_reason`` string beside it (a list holding
    nulls: beside the list), ``why(path)`` saying what it is."""
    if isinstance(obj, dict):
        for key in list(obj):
            value = obj[key]
            sub = f"{path}.{key}" if path else str(key)
            holes = value is None or (isinstance(value, list) and None in value)
            if holes and not str(key).endswith("_reason") and f"{key}_reason" not in obj:
                obj[f"{key}_reason"] = why(sub)
            if isinstance(value, dict | list):
                explain_nulls(value, why, sub)
    elif isinstance(obj, list):
        for value in obj:
            if isinstance(value, dict | list):
                explain_nulls(value, why, path)


def format_text(result: dict[str, Any]) -> None:
    """A short human-readable summary of :func:`run`'s result."""
    if result.get("robot", "two-link") != "two-link":
        print(f"robot: {result['robot']} ({result['n_joints']} joints)")
    ocp = result.get("ocp")
    if ocp:
        print(f"offline solve of task (5.5), xi = {ocp['xi']}, from '{ocp['guess']}':")
        for name in ("sqp", "al", "al_sqp", "ipopt", "komo"):
            t, c = ocp.get(f"{name}_s"), ocp["costs"].get(name)
            if t is None:
                print(f"  {name:6s} not run")
            else:
                print(f"  {name:6s} {1e3 * t:8.1f} ms   cost {c:.12f}")
        if ocp.get("time_ratio") is not None:
            print(f"  our faster / fastest peer ({ocp['fastest_peer']}): "
                  f"{ocp['time_ratio']:.2f} x; cost gap {ocp['cost_gap_rel']:+.1e} relative")
    scaling = result.get("ocp_scaling")
    if scaling:
        print("offline solve vs T [ms] (interleaved medians; ratio to IPOPT):")
        for i, T in enumerate(scaling["T"]):
            row = []
            for name in ("sqp", "al", "al_sqp", "ipopt", "komo"):
                t = scaling[f"{name}_s"][i]
                row.append(f"{name} " + ("n/a" if t is None else f"{1e3 * t:.1f}"))
            best, auto = scaling["best_to_ipopt"][i], scaling["auto_to_ipopt"][i]
            print(f"  T {T:4d}: " + ", ".join(row)
                  + ("" if best is None else f"; fastest of ours / IPOPT {best:.2f} x")
                  + ("" if auto is None else
                     f"; auto ({scaling['auto'][i]}) / IPOPT {auto:.2f} x"))
    step = result.get("step")
    if step:
        print("one ACMPC step [ms]:")
        print("  H        " + " ".join(f"{h:>7d}" for h in step["H"]))
        rows = {"cvxpy": step.get("cvxpy_ms"), "clarabel": step.get("clarabel_bare_ms"),
                **{k: v for k, v in step.get("solvers_ms", {}).items()}}
        for name, vals in rows.items():
            if vals:
                print(f"  {name:8s} " + " ".join("    n/a" if v is None else f"{v:7.2f}"
                                                 for v in vals))
        for name, counts in step.get("solvers_fallbacks", {}).items():
            if any(counts):
                print(f"  {name}: no usable answer at " + ", ".join(
                    f"{c} of the steps at H = {h}" for h, c in zip(step["H"], counts,
                                                                   strict=True) if c)
                      + " (the controller's fallback answered; its time is in the row)")
        for key, label in (("cvxpy_to_bare_clarabel", "cvxpy step / bare Clarabel"),
                           ("fast_to_bare_daqp", "DAQP step / bare daqp.solve")):
            if step.get(key):
                print(f"  {label}: " + ", ".join(f"{v:.2f}" for v in step[key]))
    if result.get("sweep_s") is not None:
        print(f"shooting sweep: {result['sweep_s']:.2f} s")
    if result.get("closed_loop_realtime_factor") is not None:
        print(f"closed loop: {result['closed_loop_realtime_factor']:.2f} x real time")
    for key in ("sweep_backends", "closed_loop_backends"):
        cb = result.get(key)
        if cb:
            what = (f"shooting sweep H = {cb['H'][0]}..{cb['H'][1]}" if key == "sweep_backends"
                    else f"scenario {cb['scenario']}, {cb['seeds']} seeds")
            print(f"{what}, set-up included: clarabel {cb['clarabel_s']:.2f} s, cvxpy "
                  f"{cb['cvxpy_s']:.2f} s ({cb['cvxpy_to_clarabel']:.2f} x), cvxpy from a filled "
                  f"folder {cb['cvxpy_folder_s']:.2f} s ({cb['cvxpy_folder_to_clarabel']:.2f} x)")
    nm = result.get("nmpc_step_ms")
    if nm:
        print("one NMPC step (CasADi + IPOPT) vs ACMPC (Clarabel) [ms, median]:")
        print("  H        " + " ".join(f"{h:>7d}" for h in nm["H"]))
        print("  nmpc     " + " ".join(f"{v:7.2f}" for v in nm["median"]))
        print("  acmpc    " + " ".join(f"{v:7.2f}" for v in nm["acmpc_median"]))
    for what, why in result.get("skipped", {}).items():
        print(f"{what}: {why}")
