"""Benchmark: one ACMPC step per back-end and QP solver, side by side in one run.

For each horizon ``H`` every path solves the same sequence of QPs: step ``t`` of the
two-link sliding task (xi = 0.025) from the plan's own prefix ``x*_{t-k:t-1}``.

* ``cvxpy``: the teaching path (DPP cvxpy problem, Clarabel), whole ``make_step``;
* ``clarabel``: the direct path (matrices assembled from the cached structure, persistent
  Clarabel solver updated in place), whole ``make_step``;
* ``clarabel_bare``: Clarabel alone on prebuilt matrices (set-up + solve, no assembly);
* for each qpsolvers solver: the ``qpsolvers`` path (whole ``make_step``) and the bare
  ``qpsolvers.solve_problem`` call on prebuilt matrices in the solver's preferred format.

Reported: median and p99 step times [ms], ratios path / bare solver, and the agreement
``max |x_path - x_clarabel|`` over all predicted trajectories. Falls back to the 1D example
when the task module is not available.

    python benchmarks/bench_mpc_step.py [--json] [--horizons 1,2,5,10,20,50] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import clarabel
import numpy as np
import qpsolvers

from acmpc_lib.mpc import ACMPC, MPCConfig
from acmpc_lib.mpc.backends import DENSE_SOLVERS, default_solver_options, qpsolvers_problem
from acmpc_lib.mpc.cost_to_go import build_cost_to_go

HORIZONS = (1, 2, 5, 10, 20, 50)
SOLVERS = ("daqp", "osqp", "proxqp", "piqp", "clarabel")


def task_plan():
    """The plan and penalised cost-to-go of the sliding task (or the 1D example)."""
    try:
        from acmpc_lib.tasks.sliding import TaskConfig, generate_trajectory

        plan = generate_trajectory(TaskConfig(xi=0.025)).plan
        name = "two-link sliding task (xi=0.025)"
    except ImportError:  # pragma: no cover - before the task existed
        from acmpc_lib.solvers import solve
        from acmpc_lib.tasks.oned import oned_problem

        plan = solve(oned_problem(T=50), "al")
        name = "1D example"
    return plan, build_cost_to_go(plan.problem, plan, mode="penalised"), name


def _prefixes(plan) -> list[np.ndarray]:
    ext = plan.problem.extended(plan.x)
    k = plan.problem.k
    return [ext[t:t + k] for t in range(plan.problem.T)]


def _replay(plan, ctg, config: MPCConfig, repeats: int) -> tuple[list, list[np.ndarray]]:
    """(wall, CPU) step times [s] (all repeats) and the predictions of the last repeat.

    The CPU time of the thread is reported next to the wall time because on a shared
    machine the wall time also counts time slices given to other processes.
    """
    ctrl = ACMPC(plan, ctg, config).setup()
    prefixes = _prefixes(plan)
    for t, p in enumerate(prefixes):  # warm-up: build and cache every structure
        ctrl.make_step(t, p)
    times, preds = [], []
    for _ in range(repeats):
        ctrl.reset()
        preds = []
        for t, p in enumerate(prefixes):
            c0 = time.thread_time()
            r = ctrl.make_step(t, p)
            times.append((r.step_time_s, time.thread_time() - c0))
            preds.append(r.prediction)
    return times, preds


def _bare(plan, ctg, H: int, repeats: int, solver: str | None) -> list[float]:
    """Times [s] of the bare solver call on prebuilt matrices (``None``: Clarabel direct)."""
    ctrl = ACMPC(plan, ctg, MPCConfig(H=H)).setup()
    tol = ctrl.config.tolerance
    times = []
    for t, p in enumerate(_prefixes(plan)):
        structure, values, q_lin, extra = ctrl._prepare(t, p, None)
        parts = structure.assemble(values, q_lin, extra, ctrl.slack_weight,
                                   ctrl.config.slack_quadratic)
        if solver is None:
            s = structure
            P = s.P_triu.matrix(parts["P_entries"][s._P_upper])
            K = s.K.matrix(np.concatenate([parts["A_entries"], parts["G_entries"]]))
            rhs = np.concatenate([parts["b"], parts["h"]])
            cones = ([clarabel.ZeroConeT(s.m["eq"])] if s.m["eq"] else []) + (
                [clarabel.NonnegativeConeT(s.m["ineq"] + s.n_slack)] if s.n_slack else [])
            settings = clarabel.DefaultSettings()
            settings.verbose = False
            for key, value in default_solver_options("clarabel", tol).items():
                setattr(settings, key, value)

            def call(P=P, q=parts["q"], K=K, rhs=rhs, cones=cones, settings=settings):
                return clarabel.DefaultSolver(P, q, K, rhs, cones, settings).solve()
        else:
            problem = qpsolvers_problem(structure, parts, dense=solver in DENSE_SOLVERS)
            opts = default_solver_options(solver, tol)

            def call(problem=problem, opts=opts):
                return qpsolvers.solve_problem(problem, solver=solver, **opts)
        call()
        for _ in range(repeats):
            t0, c0 = time.perf_counter(), time.thread_time()
            call()
            times.append((time.perf_counter() - t0, time.thread_time() - c0))
    return times


def _stats(times: list) -> dict[str, float]:
    a = 1e3 * np.asarray(times)  # (steps, 2): wall, CPU
    return {"median_ms": float(np.median(a[:, 0])), "p99_ms": float(np.percentile(a[:, 0], 99)),
            "cpu_median_ms": float(np.median(a[:, 1]))}


def _agreement(a: list[np.ndarray], b: list[np.ndarray]) -> float:
    return float(max(np.max(np.abs(x - y)) for x, y in zip(a, b, strict=True)))


def run_benchmark(horizons=HORIZONS, repeats: int = 3, solvers=SOLVERS,
                  include_cvxpy: bool = True) -> dict[str, Any]:
    """All measurements as one JSON-able dict (see the module docstring)."""
    plan, ctg, name = task_plan()
    solvers = [s for s in solvers if s in qpsolvers.available_solvers]
    out: dict[str, Any] = {"problem": name, "T": plan.problem.T, "repeats": repeats,
                           "horizons": {}}
    for H in horizons:
        row: dict[str, Any] = {}
        ref_t, ref_pred = _replay(plan, ctg, MPCConfig(H=H, backend="clarabel"), repeats)
        bare = _stats(_bare(plan, ctg, H, repeats, None))
        row["clarabel"] = {**_stats(ref_t), "ratio_to_bare": None}
        row["clarabel_bare"] = bare
        row["clarabel"]["ratio_to_bare"] = row["clarabel"]["median_ms"] / bare["median_ms"]
        if include_cvxpy:
            t_cv, p_cv = _replay(plan, ctg, MPCConfig(H=H, backend="cvxpy"), repeats)
            cv = _stats(t_cv)
            row["cvxpy"] = {**cv, "ratio_to_bare": cv["median_ms"] / bare["median_ms"],
                            "agreement": _agreement(p_cv, ref_pred)}
        row["qpsolvers"] = {}
        for solver in solvers:
            t_q, p_q = _replay(plan, ctg, MPCConfig(H=H, backend="qpsolvers", solver=solver),
                               repeats)
            b = _stats(_bare(plan, ctg, H, repeats, solver))
            path = _stats(t_q)
            row["qpsolvers"][solver] = {**path, "bare_median_ms": b["median_ms"],
                                        "ratio_to_bare": path["median_ms"] / b["median_ms"],
                                        "agreement": _agreement(p_q, ref_pred)}
        agreeing = {s: v for s, v in row["qpsolvers"].items() if v["agreement"] < 1e-6}
        row["fastest_agreeing_solver"] = (min(agreeing, key=lambda s: agreeing[s]["median_ms"])
                                          if agreeing else None)
        out["horizons"][str(H)] = row
    return out


def quick_step_benchmark(horizons=(1, 10, 50), repeats: int = 1) -> dict[str, Any]:
    """The compact form ``acmpc bench`` prints (medians [ms] per horizon)."""
    res = run_benchmark(horizons, repeats)
    rows = [res["horizons"][str(H)] for H in horizons]
    solvers = sorted(rows[0]["qpsolvers"]) if rows else []
    fast = [r["fastest_agreeing_solver"] for r in rows]
    return {"H": list(horizons), "cvxpy_ms": [r["cvxpy"]["median_ms"] for r in rows],
            "clarabel_bare_ms": [r["clarabel_bare"]["median_ms"] for r in rows],
            "fast_ms": [r["qpsolvers"][f]["median_ms"] if f else None
                        for r, f in zip(rows, fast, strict=True)],
            "fast_solver": ",".join(sorted({f for f in fast if f})) or None,
            "solvers_ms": {s: [r["qpsolvers"][s]["median_ms"] for r in rows] for s in solvers}}


def _print_table(res: dict[str, Any]) -> None:
    print(f"{res['problem']}, T={res['T']}, medians over {res['repeats']} replay(s) [ms]")
    for H, row in res["horizons"].items():
        cv = row.get("cvxpy")
        cl = row["clarabel"]
        line = (f"H={H:>3}: clarabel-bare {row['clarabel_bare']['median_ms']:.3f}  "
                f"clarabel {cl['median_ms']:.3f} (x{cl['ratio_to_bare']:.2f})")
        if cv:
            line += (f"  cvxpy {cv['median_ms']:.3f} (cpu {cv['cpu_median_ms']:.3f}, "
                     f"x{cv['ratio_to_bare']:.2f}, agree {cv['agreement']:.1e})")
        print(line)
        for s, v in row["qpsolvers"].items():
            print(f"        {s:>8}: path {v['median_ms']:.3f} (cpu {v['cpu_median_ms']:.3f}) "
                  f"p99 {v['p99_ms']:.3f} bare "
                  f"{v['bare_median_ms']:.3f} (x{v['ratio_to_bare']:.2f}) agree "
                  f"{v['agreement']:.1e}")
        print(f"        fastest agreeing (1e-6): {row['fastest_agreeing_solver']}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--horizons", default=",".join(map(str, HORIZONS)))
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--no-cvxpy", action="store_true")
    args = parser.parse_args()
    horizons = [int(h) for h in args.horizons.split(",") if h.strip()]
    res = run_benchmark(horizons, args.repeats, include_cvxpy=not args.no_cvxpy)
    if args.json:
        print(json.dumps(res))
    else:
        _print_table(res)


if __name__ == "__main__":
    main()
