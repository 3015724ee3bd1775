"""Benchmark: one ACMPC step per back-end, next to the bare solver on the same matrices.

For each horizon ``H`` every path solves the same sequence of QPs: step ``t`` of the
two-link sliding task (xi = 0.025) from the plan's own prefix ``x*_{t-k:t-1}``, t = 0..T-1.

* ``fast``: ``backend="qpsolvers", solver="daqp"`` -- the controller's persistent
  ``daqp.Model`` per step (only the prefix-dependent vectors updated, active set warm
  started from the plan's), whole ``make_step``; peer ``daqp_bare``: ``daqp.solve`` on the
  same dense matrices and vectors (a fresh solve, what a user would call);
* ``cvxpy``: the teaching path (one DPP cvxpy ``Problem`` per structure, its compiled
  parameter maps driven directly, cvxpy's auxiliary residual variables eliminated exactly,
  one persistent Clarabel solver per step), whole ``make_step``; peer
  ``clarabel_bare_cvxpy``: a fresh Clarabel solve of the matrices that workspace holds;
  ``ratio_to_clarabel_bare_direct``: the step over a bare Clarabel solve of the direct QP;
* ``clarabel``: the direct path (the QP assembled without cvxpy, persistent
  Clarabel solver), whole ``make_step``; peer ``clarabel_bare``: a fresh Clarabel solve of
  those matrices;
* optional ``--solvers osqp,piqp,...``: the generic ``qpsolvers`` path and the bare
  ``qpsolvers.solve_problem`` call.

Reported: medians and p99 [ms], ``ratio_to_bare`` (path / its peer, both measured in this
run), the solver-call time inside the path, ``max |x_path - x_clarabel|`` over all predicted
trajectories, the machine and the load average (``os.getloadavg``) before and after.

    python benchmarks/bench_mpc_step.py [--json] [--horizons 1,10,50] [--repeats 5]
    python benchmarks/bench_mpc_step.py --json --out data/benchmarks/mpc_step.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
from typing import Any

import numpy as np
import qpsolvers

from acmpc_lib.bench.step_timing import PATHS, plan_prefixes, step_scaling, time_calls
from acmpc_lib.mpc import ACMPC, MPCConfig
from acmpc_lib.mpc.backends import DENSE_SOLVERS, default_solver_options, qpsolvers_problem
from acmpc_lib.mpc.cost_to_go import build_cost_to_go

HORIZONS = (1, 2, 5, 10, 20, 50)


def task_plan(config=None):
    """The plan and penalised cost-to-go of the sliding task (xi = 0.025): the thesis's
    two-link task, or ``config`` (a ``TaskConfig`` on another arm, its xi replaced)."""
    from dataclasses import replace

    from acmpc_lib.tasks.sliding import TaskConfig, generate_trajectory

    config = replace(TaskConfig() if config is None else config, xi=0.025)
    plan = generate_trajectory(config).plan
    arm = getattr(config.arm, "name", None) or type(config.arm).__name__
    name = f"sliding task (xi=0.025) on {arm} ({config.arm.n} joints)"
    return plan, build_cost_to_go(plan.problem, plan, mode="penalised"), name


def machine() -> dict[str, Any]:
    """Where the numbers were taken: CPU, cores, Python, load average now."""
    cpu = platform.processor()
    try:
        with open("/proc/cpuinfo") as fh:
            cpu = next(line.split(":", 1)[1].strip() for line in fh
                       if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
            "platform": platform.platform(), "loadavg": list(os.getloadavg())}


def _bare_qpsolvers(ctrl: ACMPC, solver: str) -> list:
    calls = []
    opts = default_solver_options(solver, ctrl.config.tolerance)
    for t, p in enumerate(plan_prefixes(ctrl.plan)):
        structure, values, q_lin, extra = ctrl._prepare(t, p, None)
        parts = structure.assemble(values, q_lin, extra, ctrl.slack_weight,
                                   ctrl.config.slack_quadratic)
        problem = qpsolvers_problem(structure, parts, dense=solver in DENSE_SOLVERS)
        calls.append(lambda problem=problem: qpsolvers.solve_problem(problem, solver=solver,
                                                                     **opts))
    return calls


def _row(row: dict[str, float]) -> dict[str, Any]:
    """The benchmark's field names for a :func:`time_path` row."""
    return {"median_ms": row["step_ms"], "p99_ms": row["p99_ms"],
            "solver_call_median_ms": row["solver_ms"], "bare_median_ms": row["bare_ms"],
            "cpu_median_ms": row["cpu_ms"],
            "ratio_to_bare": row["ratio_to_bare"], "fallbacks": row["fallbacks"],
            "setup_s": row["setup_s"], "agreement": row.get("max_diff")}


def run_benchmark(horizons=HORIZONS, repeats: int = 5, solvers=(),
                  include_cvxpy: bool = True, config=None) -> dict[str, Any]:
    """All measurements as one JSON-able dict (see the module docstring); ``config``: the
    task on another arm (:func:`task_plan`)."""
    plan, ctg, name = task_plan(config)
    solvers = [s for s in solvers if s in qpsolvers.available_solvers]
    if not horizons:
        raise SystemExit("no horizons given")
    out: dict[str, Any] = {"problem": name, "T": plan.problem.T, "repeats": repeats,
                           "machine_before": machine(), "horizons": {}}
    paths = dict(PATHS) if include_cvxpy else {k: v for k, v in PATHS.items() if k != "cvxpy"}
    for H in horizons:
        rows = step_scaling(plan, ctg, [H], repeats, paths)[H]
        row: dict[str, Any] = {label: _row(r) for label, r in rows.items()}
        row["clarabel"]["agreement"] = None
        if "cvxpy" in row:
            row["cvxpy"]["ratio_to_clarabel_bare_direct"] = (
                row["cvxpy"]["median_ms"] / row["clarabel"]["bare_median_ms"])
        row["qpsolvers"] = {}
        ref = None
        for solver in solvers:
            ctrl = ACMPC(plan, ctg, MPCConfig(H=H, backend="qpsolvers", solver=solver)).setup()
            times = [ctrl.make_step(t, p).step_time_s for t, p in enumerate(plan_prefixes(plan))
                     for _ in range(repeats)]
            bare = time_calls(_bare_qpsolvers(ctrl, solver), repeats)
            if ref is None:
                ref_ctrl = ACMPC(plan, ctg, MPCConfig(H=H, backend="clarabel")).setup()
                ref = [ref_ctrl.make_step(t, p).prediction
                       for t, p in enumerate(plan_prefixes(plan))]
            ctrl.reset()
            preds = [ctrl.make_step(t, p).prediction for t, p in enumerate(plan_prefixes(plan))]
            med, b_med = 1e3 * float(np.median(times)), 1e3 * float(np.median(bare))
            row["qpsolvers"][solver] = {
                "median_ms": med, "p99_ms": 1e3 * float(np.percentile(times, 99)),
                "solver_call_median_ms": float("nan"), "bare_median_ms": b_med,
                "ratio_to_bare": med / b_med, "fallbacks": ctrl.stats.fallback_count,
                "agreement": float(max(np.max(np.abs(a - b)) for a, b in zip(preds, ref,
                                                                            strict=True)))}
        out["horizons"][str(H)] = row
    out["machine_after"] = machine()
    return out


def quick_step_benchmark(horizons=(1, 10, 50), repeats: int = 1, config=None
                         ) -> dict[str, Any]:
    """The compact form ``acmpc bench`` prints (medians [ms] per horizon); ``config``: the
    task on another arm (``acmpc bench --robot``)."""
    res = run_benchmark(horizons, repeats, solvers=("osqp", "piqp", "proxqp"), config=config)
    rows = [res["horizons"][str(H)] for H in horizons]
    solvers = sorted(rows[0]["qpsolvers"]) if rows else []
    return {"H": list(horizons), "cvxpy_ms": [r["cvxpy"]["median_ms"] for r in rows],
            "clarabel_bare_ms": [r["clarabel"]["bare_median_ms"] for r in rows],
            "fast_ms": [r["fast"]["median_ms"] for r in rows],
            "fast_bare_ms": [r["fast"]["bare_median_ms"] for r in rows],
            "fast_solver": "daqp",
            # each step against a bare solver call on the very same matrices, same run
            "cvxpy_to_bare_clarabel": [r["cvxpy"]["ratio_to_bare"] for r in rows],
            "cvxpy_to_bare_clarabel_direct": [r["cvxpy"]["ratio_to_clarabel_bare_direct"]
                                              for r in rows],
            "fast_to_bare_daqp": [r["fast"]["ratio_to_bare"] for r in rows],
            "solvers_ms": {"daqp": [r["fast"]["median_ms"] for r in rows],
                           **{s: [r["qpsolvers"][s]["median_ms"] for r in rows]
                              for s in solvers}},
            # steps along the plan whose solver gave no usable answer (the controller's
            # counted fallback answered; its time is in the median above)
            "solvers_fallbacks": {"daqp": [r["fast"]["fallbacks"] for r in rows],
                                  **{s: [r["qpsolvers"][s]["fallbacks"] for r in rows]
                                     for s in solvers}},
            "loadavg": res["machine_after"]["loadavg"]}


def _print_table(res: dict[str, Any]) -> None:
    mb, ma = res["machine_before"], res["machine_after"]
    print(f"{res['problem']}, T={res['T']}, medians over {res['repeats']} replay(s) [ms]; "
          f"{mb['cpu']} ({mb['cores']} cores), load {mb['loadavg'][0]:.2f} -> "
          f"{ma['loadavg'][0]:.2f}")
    print(f"{'H':>3} {'path':>9} {'step':>8} {'p99':>8} {'cpu':>8} {'solver':>8} {'bare':>8} "
          f"{'x bare':>7} {'agree':>8}")
    for H, row in res["horizons"].items():
        for key in ("fast", "cvxpy", "clarabel"):
            if key in row:
                v = row[key]
                agree = "-" if v["agreement"] is None else f"{v['agreement']:.1e}"
                print(f"{H:>3} {key:>9} {v['median_ms']:8.4f} {v['p99_ms']:8.4f} "
                      f"{v['cpu_median_ms']:8.4f} {v['solver_call_median_ms']:8.4f} "
                      f"{v['bare_median_ms']:8.4f} "
                      f"{v['ratio_to_bare']:7.2f} {agree:>8}")
        for s, v in row["qpsolvers"].items():
            print(f"{H:>3} {s:>9} {v['median_ms']:8.4f} {v['p99_ms']:8.4f} {'-':>8} "
                  f"{v['solver_call_median_ms']:8.4f} {v['bare_median_ms']:8.4f} "
                  f"{v['ratio_to_bare']:7.2f} {v['agreement']:8.1e}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--out", default=None, help="also write the JSON to this file")
    parser.add_argument("--horizons", default=",".join(map(str, HORIZONS)))
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--solvers", default="", help="extra qpsolvers solvers, e.g. osqp,piqp")
    parser.add_argument("--no-cvxpy", action="store_true")
    args = parser.parse_args()
    horizons = [int(h) for h in args.horizons.split(",") if h.strip()]
    solvers = [s for s in args.solvers.split(",") if s.strip()]
    res = run_benchmark(horizons, args.repeats, solvers, include_cvxpy=not args.no_cvxpy)
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(res, fh, indent=1)
    if args.json:
        print(json.dumps(res))
    else:
        _print_table(res)


if __name__ == "__main__":
    main()
