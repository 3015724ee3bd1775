"""Realtime factor of one 0.5 s closed-loop run (50 control steps, 500 RK4 substeps).

    python benchmarks/bench_closed_loop.py [--repeats 5] [--H 10] [--backend clarabel]

Prints, side by side in one process, the median wall time of the same run with ACMPC (H),
with the PID (a peer whose controller costs almost nothing) and of the simulator alone
replaying the plan's torques, and the realtime factor ``0.5 s / wall time``. The target is a
realtime factor of at least 3 for ACMPC H = 10.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from acmpc_lib.arm.transcription import trajectory_torques
from acmpc_lib.studies.scenarios import (
    make_controller,
    make_simulator,
    planned_task,
    run_closed_loop,
    scenario_config,
)


def _median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--H", type=int, default=10)
    parser.add_argument("--backend", default="clarabel")
    args = parser.parse_args()
    planned = planned_task(0.025)
    cfg = scenario_config(1, H=args.H, backend=args.backend)
    plan = planned.plan
    duration = plan.problem.T * planned.task.config.tau
    acmpc = make_controller("acmpc", planned, cfg)
    pid = make_controller("pid", planned, cfg)
    torques = trajectory_torques(planned.task.config.arm, plan.problem.prefix, plan.x,
                                 planned.task.config.tau)

    def closed(ctrl):
        return lambda: run_closed_loop(ctrl, make_simulator(planned, cfg, 0), plan.x,
                                       plan.problem.prefix)

    def sim_only():
        sim = make_simulator(planned, cfg, 0)
        sim.reset(plan.problem.prefix[-1], np.zeros(2))
        for u in torques:
            sim.make_step(u)

    closed(acmpc)()  # warm-up
    t_acmpc = _median_time(closed(acmpc), args.repeats)
    t_pid = _median_time(closed(pid), args.repeats)
    t_sim = _median_time(sim_only, args.repeats)
    out = {"H": args.H, "backend": args.backend, "repeats": args.repeats,
           "duration_s": duration, "acmpc_run_s": t_acmpc, "pid_run_s": t_pid,
           "simulator_only_s": t_sim, "realtime_factor_acmpc": duration / t_acmpc,
           "realtime_factor_pid": duration / t_pid, "acmpc_over_pid": t_acmpc / t_pid,
           "target_met": duration / t_acmpc >= 3.0}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
