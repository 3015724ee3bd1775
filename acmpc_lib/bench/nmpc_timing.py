"""Step time of the nonlinear MPC beside ACMPC's, measured in one run (chapter 11).

    timing = nmpc_step_timing(horizons=(1, 2, 5, 10, 50))
    timing.as_dict()   # {"H": [...], "median": [...], "acmpc_median": [...], ...} in ms

Both controllers forward-shoot the whole task (T steps, no simulator) from the rest prefix at
scenario 2's initial configuration (1.3, -0.26) rad, so the steps have a real error to
correct; the times are the medians over those steps of ``StepResult.step_time_s``.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from acmpc_lib.mpc import ACMPC, MPCConfig
from acmpc_lib.mpc.nmpc import NMPC, NMPCOptions, sliding_symbolic
from acmpc_lib.studies.scenarios import plan_task, planned_task
from acmpc_lib.studies.shooting import forward_shoot

#: Initial configuration of the shooting (scenario 2's simulator start) [rad].
START = (1.3, -0.26)


@dataclass(frozen=True)
class NMPCStepTiming:
    """Median and p99 step times [ms] per horizon, NMPC and ACMPC (Clarabel back-end).

    ``fallbacks``: NMPC steps answered by the ACMPC fallback; ``load_average``: the 1-minute
    load average when the run started (the machine may be shared).
    """

    H: list[int]
    median_ms: list[float]
    p99_ms: list[float]
    acmpc_median_ms: list[float]
    fallbacks: list[int]
    iterations_median: list[float]
    load_average: float

    def as_dict(self) -> dict[str, object]:
        return {"H": self.H, "median": self.median_ms, "p99": self.p99_ms,
                "acmpc_median": self.acmpc_median_ms, "fallbacks": self.fallbacks,
                "ipopt_iterations_median": self.iterations_median,
                "load_average": self.load_average}


def nmpc_step_timing(horizons: Sequence[int] = (1, 2, 5, 10, 50), *, xi: float = 0.025,
                     options: NMPCOptions | None = None, config: Any = None) -> NMPCStepTiming:
    """Shoot the task once per horizon with NMPC and with ACMPC; step-time statistics.

    The two-link task is shot from :data:`START` at rest; ``config`` (a ``TaskConfig`` on
    another arm, ``xi`` replaced) from its plan's own start."""
    if config is None:
        planned = planned_task(xi)
        prefix = np.tile(np.asarray(START, float), (planned.problem.k, 1))
    else:
        planned = plan_task(replace(config, xi=float(xi)))
        prefix = np.asarray(planned.problem.prefix, float)
    plan, T = planned.plan, planned.problem.T
    sym = sliding_symbolic(planned.task.config)
    load = float(os.getloadavg()[0]) if hasattr(os, "getloadavg") else float("nan")
    med, p99, amed, fb, its = [], [], [], [], []
    for H in horizons:
        cfg = MPCConfig(H=min(int(H), T), backend="clarabel")
        n_res = forward_shoot(NMPC(plan, planned.cost_to_go, cfg, options=options,
                                   symbolic=sym), prefix)
        a_res = forward_shoot(ACMPC(plan, planned.cost_to_go, cfg), prefix)
        st = n_res.stats.step_time_s
        med.append(1e3 * float(np.median(st)))
        p99.append(1e3 * float(np.percentile(st, 99)))
        amed.append(1e3 * float(np.median(a_res.stats.step_time_s)))
        fb.append(int(n_res.fallbacks))
        its.append(float(np.nanmedian(n_res.stats.iterations)))
    return NMPCStepTiming([int(h) for h in horizons], med, p99, amed, fb, its, load)
