"""Time the ACMPC step along the plan (nominal replay, no simulator): notebook 10.

Each step ``t`` is solved from the prefix the plan itself gives (``x*_{t-k:t-1}``), so
every back-end solves exactly the same sequence of QPs and only the solver path differs.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from acmpc_lib.mpc import ACMPC, MPCConfig, MPCStats
from acmpc_lib.mpc.cost_to_go import CostToGo
from acmpc_lib.solvers import Plan


def replay_along_plan(plan: Plan, cost_to_go: CostToGo, config: MPCConfig,
                      steps: Iterable[int] | None = None, *, warmup: bool = True) -> MPCStats:
    """Run ``make_step(t, x*_{t-k:t-1})`` for ``steps`` (default all ``t``); per-step stats.

    With ``warmup`` the first step is solved once untimed (set-up, cvxpy canonicalisation
    and caches are then not counted in the statistics).
    """
    ctrl = ACMPC(plan, cost_to_go, config).setup()
    ext = plan.problem.extended(plan.x)
    k = plan.problem.k
    steps = list(range(plan.problem.T)) if steps is None else [int(t) for t in steps]
    if warmup and steps:
        ctrl.make_step(steps[0], ext[steps[0]:steps[0] + k])
        ctrl.reset()
    for t in steps:
        ctrl.make_step(t, ext[t:t + k])
    return ctrl.stats


def median_step_ms(stats: MPCStats) -> tuple[float, float]:
    """``(median step time, median solver time)`` [ms] of a replay."""
    return (1e3 * float(np.median(stats.step_time_s)),
            1e3 * float(np.median(stats.solve_time_s)))
