"""Benchmark 3 (sweep part): the forward-shooting sweep of chapter 6 as wall time and as a
ratio to real time.

    python benchmarks/bench_sweep.py                       # H = 1..50, three xi, table
    python benchmarks/bench_sweep.py --json --n-jobs 2     # one JSON object
    python benchmarks/bench_sweep.py --xi 0.025 --hmax 10  # smaller

For each xi the plan (augmented Lagrangian from the elbow-down guess) and its penalised
cost-to-go are built first (timed separately), then ``acmpc_lib.studies.shooting.shooting_sweep``
shoots the whole task once per horizon. Every shot replays T control steps of tau, so a sweep
over m horizons "controls" ``m T tau`` seconds of motion; ``realtime_factor`` is that motion
time over the wall time (above 1: faster than the real arm would move).
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

from acmpc_lib.cli import to_jsonable
from acmpc_lib.mpc.cost_to_go import build_cost_to_go
from acmpc_lib.solvers import solve
from acmpc_lib.studies.shooting import shooting_sweep
from acmpc_lib.tasks.sliding import TaskConfig, initial_guesses, table_task

SWEEP_XIS = (0.0, 0.025, 0.1)


def plan_for(xi: float):
    """``(plan, cost_to_go, config)`` of task (5.5) at ``xi``."""
    config = TaskConfig(xi=xi)
    problem = table_task(config)
    plan = solve(problem, method="al", x0=initial_guesses(config)["elbow_down"])
    return plan, build_cost_to_go(problem, plan), config


def time_sweep(xi: float, Hs: list[int], *, n_jobs: int = 1, backend: str = "clarabel"
               ) -> dict[str, Any]:
    """Wall time of one sweep at ``xi`` over ``Hs``; see the module docstring."""
    t0 = time.perf_counter()
    plan, ctg, config = plan_for(xi)
    t_plan = time.perf_counter() - t0
    t0 = time.perf_counter()
    sweep = shooting_sweep(plan, ctg, Hs, n_jobs=n_jobs, backend=backend)
    wall = time.perf_counter() - t0
    motion = len(Hs) * config.T * config.tau
    return {"xi": xi, "horizons": len(Hs), "plan_and_cost_to_go_s": t_plan, "sweep_s": wall,
            "motion_s": motion, "realtime_factor": motion / wall,
            "steps": len(Hs) * config.T, "ms_per_step": 1e3 * wall / (len(Hs) * config.T),
            "fallbacks": int(sweep.fallbacks.sum()),
            "min_cost": float(sweep.cost.min()), "plan_cost": sweep.plan_cost}


def quick_sweep_seconds(xi: float = 0.025, hmax: int = 50) -> float:
    """Wall time [s] of the sweep H = 1..hmax at one ``xi`` (what ``acmpc bench`` reports)."""
    return float(time_sweep(xi, list(range(1, hmax + 1)))["sweep_s"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--xi", type=float, action="append",
                        help=f"pull-to-table weight (repeatable); default {SWEEP_XIS}")
    parser.add_argument("--hmax", type=int, default=50, help="horizons 1..hmax")
    parser.add_argument("--n-jobs", type=int, default=1)
    parser.add_argument("--backend", default="clarabel")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    Hs = list(range(1, args.hmax + 1))
    rows = [time_sweep(xi, Hs, n_jobs=args.n_jobs, backend=args.backend)
            for xi in (args.xi or SWEEP_XIS)]
    total = sum(r["sweep_s"] for r in rows)
    out = {"rows": rows, "total_sweep_s": total, "n_jobs": args.n_jobs,
           "backend": args.backend,
           "realtime_factor": sum(r["motion_s"] for r in rows) / total}
    if args.json:
        print(json.dumps(to_jsonable(out)))
        return
    print(f"forward-shooting sweep H = 1..{args.hmax}, back-end {args.backend}, "
          f"n_jobs {args.n_jobs}")
    print(f"{'xi':>6s} {'plan+ctg [s]':>12s} {'sweep [s]':>10s} {'ms/step':>8s} "
          f"{'x real time':>11s} {'fallbacks':>9s}")
    for r in rows:
        print(f"{r['xi']:6.3f} {r['plan_and_cost_to_go_s']:12.2f} {r['sweep_s']:10.2f} "
              f"{r['ms_per_step']:8.3f} {r['realtime_factor']:11.1f} {r['fallbacks']:9d}")
    print(f"total sweep time {total:.2f} s, {out['realtime_factor']:.1f} x real time")


if __name__ == "__main__":
    main()
