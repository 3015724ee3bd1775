"""Benchmark: the studies on the cvxpy + Clarabel step (the default) against the direct back-end.

Two study-sized workloads, each run on ``backend="cvxpy"`` and on ``backend="clarabel"``
side by side in one process (alternating, so both see the same machine load), every
figure the median over ``--repeats`` rounds:

* ``scenario3``: scenario 3 (Table 5.1: replanning, ACMPC H = 10 and 2, ACLQR, the two
  PIDs) for ``--seeds`` seeds (default 8) through :func:`acmpc_lib.studies.scenarios.run_scenario`
  (``--n-jobs`` processes, default one per core), after one untimed run that starts the
  worker processes and plans the task in each (both back-ends then find it planned);
* ``sweep``: the forward-shooting sweep of Fig 5.4 (H = 1 .. 50, rho = 0, xi = 0.025)
  through :func:`acmpc_lib.studies.shooting.shooting_sweep`.

Reported: wall time of each [s] and ``ratio`` = cvxpy / clarabel (the issue's target is
at most 1.3), plus the load average before and after.

    python benchmarks/bench_default_path.py [--repeats 3] [--seeds 8] [--n-jobs 2] [--json]
    python benchmarks/bench_default_path.py --only sweep
"""

from __future__ import annotations

import argparse
import json
import os
import time
from typing import Any

import numpy as np

BACKENDS = ("cvxpy", "clarabel")
WORKLOADS = ("scenario3", "sweep")


def _scenario3(backend: str, seeds: int, n_jobs: int | None) -> float:
    from acmpc_lib.studies.scenarios import run_scenario, scenario_config, scenario_controllers

    cfg = scenario_config(3, backend=backend)
    t0 = time.perf_counter()
    run = run_scenario(3, scenario_controllers(3), cfg, seed=0, seeds=seeds, n_jobs=n_jobs)
    wall = time.perf_counter() - t0
    if run.failures:
        raise SystemExit(f"scenario 3 on {backend}: runs failed: {run.failures}")
    return wall


def _sweep(backend: str, plan, ctg, hmax: int) -> float:
    from acmpc_lib.studies.shooting import shooting_sweep

    t0 = time.perf_counter()
    shooting_sweep(plan, ctg, range(1, hmax + 1), rho=0.0, backend=backend)
    return time.perf_counter() - t0


def run_benchmark(repeats: int = 3, seeds: int = 8, n_jobs: int | None = None,
                  hmax: int = 50, only: tuple[str, ...] = WORKLOADS) -> dict[str, Any]:
    """Wall times [s] per workload and back-end (medians) and the cvxpy / clarabel ratios."""
    from acmpc_lib.mpc.cost_to_go import build_cost_to_go
    from acmpc_lib.tasks.sliding import TaskConfig, generate_trajectory

    out: dict[str, Any] = {"repeats": repeats, "seeds": seeds, "n_jobs": n_jobs, "hmax": hmax,
                           "loadavg_before": list(os.getloadavg())}
    task = generate_trajectory(TaskConfig(xi=0.025))
    ctg = build_cost_to_go(task.problem, task.plan)
    if "scenario3" in only:  # untimed: start the worker processes and plan there once
        from acmpc_lib.studies.scenarios import run_scenario, scenario_config

        run_scenario(3, {"pid": None}, scenario_config(3), seeds=max(2, n_jobs or 2),
                     n_jobs=n_jobs)
    for name in only:
        times: dict[str, list[float]] = {b: [] for b in BACKENDS}
        for r in range(repeats):
            order = BACKENDS if r % 2 == 0 else BACKENDS[::-1]
            for backend in order:
                times[backend].append(_scenario3(backend, seeds, n_jobs) if name == "scenario3"
                                      else _sweep(backend, task.plan, ctg, hmax))
        med = {b: float(np.median(v)) for b, v in times.items()}
        ratios = [c / d for c, d in zip(times["cvxpy"], times["clarabel"], strict=True)]
        out[name] = {"cvxpy_s": med["cvxpy"], "clarabel_s": med["clarabel"],
                     "ratio": med["cvxpy"] / med["clarabel"],
                     "ratio_per_round": ratios, "all_s": times}
    out["loadavg_after"] = list(os.getloadavg())
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seeds", type=int, default=8)
    parser.add_argument("--n-jobs", type=int, default=None)
    parser.add_argument("--hmax", type=int, default=50)
    parser.add_argument("--only", choices=WORKLOADS, action="append")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    res = run_benchmark(args.repeats, args.seeds, args.n_jobs, args.hmax,
                        tuple(args.only or WORKLOADS))
    if args.json:
        print(json.dumps(res))
        return
    print(f"median of {args.repeats} alternating rounds; load {res['loadavg_before'][0]:.2f} "
          f"-> {res['loadavg_after'][0]:.2f}")
    for name in WORKLOADS:
        if name in res:
            r = res[name]
            print(f"  {name:9s} cvxpy {r['cvxpy_s']:7.2f} s  clarabel {r['clarabel_s']:7.2f} s  "
                  f"ratio {r['ratio']:.2f}  (per round "
                  + ", ".join(f"{x:.2f}" for x in r["ratio_per_round"]) + ")")


if __name__ == "__main__":
    main()
