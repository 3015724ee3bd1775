"""Benchmark 3 (sweeps): a 1000-run closed-loop sweep on the local pool and on a Dask
cluster (runs per second), and the forward-shooting sweep of chapter 6.

    python benchmarks/bench_sweep.py                        # 1000 runs: 5 offsets x 20 seeds x 10 H
    python benchmarks/bench_sweep.py --quick                # 2 x 2 x 2 = 8 runs, a check
    python benchmarks/bench_sweep.py --json --workers 2     # one JSON object
    python benchmarks/bench_sweep.py --shooting [--xi 0.025 --hmax 10]   # chapter 6 sweep

Scale-out sweep: scenario 1, controller ``acmpc``, every (table offset, H, seed) run by
:func:`acmpc_lib.studies.sweep.scenario_sweep`, first on joblib's local process pool
(``--workers`` processes), then on a ``dask.distributed.LocalCluster`` (``--workers``
worker processes, one thread each, on loopback). Reported: wall time, runs per second,
whether both gave identical metrics (timing fields aside), the machine and the load.

Shooting sweep: for each xi the plan (augmented Lagrangian from the elbow-down guess) and
its penalised cost-to-go are built first (timed separately), then
``acmpc_lib.studies.shooting.shooting_sweep`` shoots the whole task once per horizon. Every
shot replays T control steps of tau, so a sweep over m horizons "controls" ``m T tau``
seconds of motion; ``realtime_factor`` is that motion time over the wall time.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from dataclasses import replace
from typing import Any

import numpy as np

from acmpc_lib.cli import to_jsonable
from acmpc_lib.mpc.cost_to_go import build_cost_to_go
from acmpc_lib.solvers import solve
from acmpc_lib.studies.shooting import shooting_sweep
from acmpc_lib.tasks.sliding import TaskConfig, initial_guesses, table_task

SWEEP_XIS = (0.0, 0.025, 0.1)


def plan_for(xi: float, config: TaskConfig | None = None):
    """``(plan, cost_to_go, config)`` of task (5.5) at ``xi`` (``config``: the task on
    another arm, its xi replaced)."""
    config = replace(TaskConfig() if config is None else config, xi=float(xi))
    problem = table_task(config)
    plan = solve(problem, method="al", x0=initial_guesses(config)["elbow_down"])
    return plan, build_cost_to_go(problem, plan), config


def time_sweep(xi: float, Hs: list[int], *, n_jobs: int = 1, backend: str = "clarabel",
               config: TaskConfig | None = None) -> dict[str, Any]:
    """Wall time of one sweep at ``xi`` over ``Hs``; see the module docstring."""
    t0 = time.perf_counter()
    plan, ctg, config = plan_for(xi, config)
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


def quick_sweep_seconds(xi: float = 0.025, hmax: int = 50,
                        config: TaskConfig | None = None) -> float:
    """Wall time [s] of the sweep H = 1..hmax at one ``xi`` (what ``acmpc bench`` reports;
    ``config``: the task on another arm)."""
    return float(time_sweep(xi, list(range(1, hmax + 1)), config=config)["sweep_s"])


def _loadavg() -> list[float]:
    return list(os.getloadavg())


def scale_out(offsets, seeds, horizons, workers: int) -> dict[str, Any]:
    """Runs per second of one closed-loop sweep on the local pool and on a LocalCluster."""
    from acmpc_lib.studies.sweep import scenario_sweep

    kw = dict(offsets=offsets, seeds=seeds, horizons=horizons)
    n_runs = len(offsets) * len(seeds) * len(horizons)
    out: dict[str, Any] = {"runs": n_runs, "offsets": list(offsets), "seeds": len(seeds),
                           "horizons": list(horizons), "workers": workers,
                           "machine": {"cpu": platform.processor() or platform.machine(),
                                       "cores": os.cpu_count(),
                                       "loadavg_before": _loadavg()}}
    t0 = time.perf_counter()
    local = scenario_sweep(1, n_jobs=workers, **kw)
    wall = time.perf_counter() - t0
    out["local_pool"] = {"wall_s": wall, "runs_per_s": n_runs / wall}
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        out["dask"] = "skipped: dask.distributed not installed"
    else:
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                          host="127.0.0.1", dashboard_address=None) as cluster, \
                Client(cluster) as client:
            t0 = time.perf_counter()
            remote = scenario_sweep(1, scheduler=client, **kw)
            wall = time.perf_counter() - t0

        def strip(rows):
            return [(r.table_offset, r.H, r.seed,
                     {k: v for k, v in r.metrics.items() if k != "max_step_time_s"})
                    for r in rows]

        same = all(a[:3] == b[:3] and all(
            (np.isnan(a[3][k]) and np.isnan(b[3][k])) or a[3][k] == b[3][k] for k in a[3])
            for a, b in zip(strip(local), strip(remote), strict=True))
        out["dask"] = {"wall_s": wall, "runs_per_s": n_runs / wall,
                       "identical_to_local": bool(same)}
    out["fallbacks"] = int(sum(r.metrics["fallbacks"] for r in local))
    out["machine"]["loadavg_after"] = _loadavg()
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shooting", action="store_true", help="the chapter-6 sweep instead")
    parser.add_argument("--quick", action="store_true", help="8 runs instead of 1000")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--xi", type=float, action="append",
                        help=f"pull-to-table weight (repeatable); default {SWEEP_XIS}")
    parser.add_argument("--hmax", type=int, default=50, help="horizons 1..hmax")
    parser.add_argument("--n-jobs", type=int, default=1)
    parser.add_argument("--backend", default="clarabel")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--out", default=None, help="also write the JSON to this file")
    args = parser.parse_args()
    if not args.shooting:
        if args.quick:
            offsets, seeds, horizons = [0.0, 0.01], list(range(2)), [2, 5]
        else:
            offsets = [-0.01, -0.005, 0.0, 0.005, 0.01]
            seeds, horizons = list(range(20)), [1, 2, 3, 5, 7, 10, 15, 20, 30, 50]
        out = scale_out(offsets, seeds, horizons, args.workers)
        if args.out:
            with open(args.out, "w") as fh:
                json.dump(to_jsonable(out), fh, indent=1)
        if args.json:
            print(json.dumps(to_jsonable(out)))
            return
        m = out["machine"]
        print(f"closed-loop sweep, scenario 1: {out['runs']} runs ({len(offsets)} offsets x "
              f"{out['seeds']} seeds x {len(horizons)} H), {out['workers']} workers; "
              f"{m['cores']} cores, load {m['loadavg_before'][0]:.2f} -> "
              f"{m['loadavg_after'][0]:.2f}")
        lp = out["local_pool"]
        print(f"  joblib local pool : {lp['wall_s']:8.1f} s  {lp['runs_per_s']:7.2f} runs/s")
        if isinstance(out["dask"], dict):
            d = out["dask"]
            print(f"  dask LocalCluster : {d['wall_s']:8.1f} s  {d['runs_per_s']:7.2f} runs/s  "
                  f"identical to local: {d['identical_to_local']}")
        else:
            print(f"  dask: {out['dask']}")
        return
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
