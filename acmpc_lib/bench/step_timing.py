"""Time the ACMPC step along the plan (nominal replay, no simulator): notebook 10, benchmarks.

Each step ``t`` is solved from the prefix the plan itself gives (``x*_{t-k:t-1}``), so
every back-end solves exactly the same sequence of QPs and only the solver path differs.
The *bare* peers solve the very matrices a path's workspace holds, with a fresh solver call
(what a user would write without our modelling layer).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from typing import Any

import clarabel
import numpy as np
import scipy.sparse as sp

from acmpc_lib.mpc import ACMPC, MPCConfig, MPCStats
from acmpc_lib.mpc.cost_to_go import CostToGo
from acmpc_lib.solvers import Plan

#: the three paths of :func:`step_scaling`: label -> MPCConfig fields
PATHS = {"fast": {"backend": "qpsolvers", "solver": "daqp"},
         "cvxpy": {"backend": "cvxpy"},
         "clarabel": {"backend": "clarabel"}}


def plan_prefixes(plan: Plan) -> list[np.ndarray]:
    """``x*_{t-k:t-1}`` for ``t = 0 .. T-1`` (each ``(k, n)``)."""
    ext = plan.problem.extended(plan.x)
    k = plan.problem.k
    return [ext[t:t + k] for t in range(plan.problem.T)]


def replay_along_plan(plan: Plan, cost_to_go: CostToGo, config: MPCConfig,
                      steps: Iterable[int] | None = None, *, warmup: bool = True) -> MPCStats:
    """Run ``make_step(t, x*_{t-k:t-1})`` for ``steps`` (default all ``t``); per-step stats.

    With ``warmup`` every step is solved once untimed first (first touches of memory and
    code are then not counted in the statistics; ``setup()`` never is).
    """
    ctrl = ACMPC(plan, cost_to_go, config).setup()
    prefixes = plan_prefixes(plan)
    steps = list(range(plan.problem.T)) if steps is None else [int(t) for t in steps]
    if warmup:
        for t in steps:
            ctrl.make_step(t, prefixes[t])
        ctrl.reset()
    for t in steps:
        ctrl.make_step(t, prefixes[t])
    return ctrl.stats


def median_step_ms(stats: MPCStats) -> tuple[float, float]:
    """``(median step time, median solver time)`` [ms] of a replay."""
    return (1e3 * float(np.median(stats.step_time_s)),
            1e3 * float(np.median(stats.solve_time_s)))


def time_calls(calls: list[Callable[[], Any]], repeats: int = 1) -> list[float]:
    """Wall times [s] of every call, ``repeats`` times (after one untimed round)."""
    for call in calls:
        call()
    out = []
    for _ in range(repeats):
        for call in calls:
            t0 = time.perf_counter()
            call()
            out.append(time.perf_counter() - t0)
    return out


def _clarabel_call(P, q, A, b, cones, options: dict[str, Any]) -> Callable[[], Any]:
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    for key, value in options.items():
        setattr(settings, key, value)
    return lambda: clarabel.DefaultSolver(P, q, A, b, cones, settings).solve()


def bare_calls(ctrl: ACMPC) -> list[Callable[[], Any]]:
    """One fresh solver call per step on the matrices of ``ctrl``'s workspaces.

    ``qpsolvers``/``daqp``: ``daqp.solve`` on the dense matrices; ``cvxpy``: Clarabel on
    cvxpy's compiled matrices after the workspace's elimination of cvxpy's auxiliary
    variables (:class:`~acmpc_lib.mpc.backends.Reduction`); ``clarabel``: Clarabel on the
    directly assembled ones.
    Needs ``linearization="plan"`` (the matrices of a step are then fixed).
    """
    import daqp

    backend, opts = ctrl.config.backend, ctrl._solver_options
    calls = []
    for t, p in enumerate(plan_prefixes(ctrl.plan)):
        ws = ctrl._work[t]
        u = ctrl._u0[t] + ctrl._U[t] @ p.ravel()
        if backend == "qpsolvers" and ctrl.config.solver == "daqp":
            sf, su, sl, _ = ws._slices
            H, A = ws._base
            args = (H, u[sf].copy(), A, u[su].copy(), u[sl].copy(), ws._sense0.copy())
            calls.append(lambda args=args: daqp.solve(*args, **opts))
        elif backend == "cvxpy":
            red = ws.reduction
            Pd, Ad = ws._base
            nk, no, _ = ws._sizes
            calls.append(_clarabel_call(
                sp.csc_matrix((Pd, red.P_indices, red.P_indptr), shape=(nk, nk)),
                u[:nk].copy(),
                sp.csc_matrix((Ad, red.A_indices, red.A_indptr), shape=(no, nk)),
                u[nk:nk + no].copy(), ws._cones(ws.maps.cones, red.zero_rows), opts))
        elif backend == "clarabel":
            s = ws.structure
            P, K = ws._base
            nq, nr = ws._n_q, ws._n_rhs
            cones = ([clarabel.ZeroConeT(s.m["eq"])] if s.m["eq"] else []) + (
                [clarabel.NonnegativeConeT(s.m["ineq"] + s.n_slack)] if s.n_slack else [])
            calls.append(_clarabel_call(
                sp.csc_matrix((P, s.P_triu.indices, s.P_triu.indptr), shape=s.P_triu.shape),
                u[:nq].copy(), sp.csc_matrix((K, s.K.indices, s.K.indptr), shape=s.K.shape),
                u[nq:nq + nr].copy(), cones, opts))
        else:
            raise ValueError(f"no bare peer for backend '{backend}'")
    return calls


def time_path(plan: Plan, cost_to_go: CostToGo, config: MPCConfig, repeats: int = 1
              ) -> tuple[dict[str, float], list[np.ndarray]]:
    """Median step, solver-call and bare-peer times [ms] of one path; its predictions.

    Each step ``t`` is timed right beside its bare peer (the path's ``make_step(t)``, then
    the fresh solver call on the same matrices), so that both see the machine in the same
    state: on a shared machine the speed drifts by up to 2x within seconds, and timing all
    steps of the path first and then all bare calls turned that drift into the ratio.

    Returns ``({"step_ms", "p99_ms", "solver_ms", "bare_ms", "ratio_to_bare", "cpu_ms",
    "setup_s", "fallbacks"}, predictions of the last replay)``; ``cpu_ms`` is the median
    thread CPU time of a step (less sensitive than wall time to other processes' load).
    """
    t0 = time.perf_counter()
    ctrl = ACMPC(plan, cost_to_go, config).setup()
    setup_s = time.perf_counter() - t0
    prefixes = plan_prefixes(plan)
    calls = bare_calls(ctrl)
    for t, p in enumerate(prefixes):  # warm-up
        ctrl.make_step(t, p)
        calls[t]()
    steps, solve, cpu, bare, preds = [], [], [], [], []
    for _ in range(repeats):
        ctrl.reset()
        preds = []
        for t, p in enumerate(prefixes):
            c0 = time.thread_time()
            preds.append(ctrl.make_step(t, p))
            cpu.append(time.thread_time() - c0)
            b0 = time.perf_counter()
            calls[t]()
            bare.append(time.perf_counter() - b0)
        steps += [r.step_time_s for r in preds]
        solve += [r.solve_time_s for r in preds]
    row = {"step_ms": 1e3 * float(np.median(steps)),
           "p99_ms": 1e3 * float(np.percentile(steps, 99)),
           "solver_ms": 1e3 * float(np.median(solve)), "bare_ms": 1e3 * float(np.median(bare)),
           "cpu_ms": 1e3 * float(np.median(cpu)), "setup_s": setup_s,
           "fallbacks": int(ctrl.stats.fallback_count)}
    row["ratio_to_bare"] = row["step_ms"] / row["bare_ms"]
    return row, [r.prediction for r in preds]


def step_scaling(plan: Plan, cost_to_go: CostToGo, horizons: Iterable[int],
                 repeats: int = 1, paths: dict[str, dict[str, Any]] | None = None
                 ) -> dict[int, dict[str, dict[str, float]]]:
    """:func:`time_path` for every horizon and path (default :data:`PATHS`).

    Each row also holds ``max_diff``: ``max |x_path - x_clarabel|`` over every predicted
    trajectory (rad), when the ``clarabel`` path is among the paths.
    """
    paths = PATHS if paths is None else paths
    out: dict[int, dict[str, dict[str, float]]] = {}
    for H in horizons:
        rows, preds = {}, {}
        for label, fields in paths.items():
            rows[label], preds[label] = time_path(plan, cost_to_go,
                                                  MPCConfig(H=int(H), **fields), repeats)
        if "clarabel" in preds:
            for label in rows:
                rows[label]["max_diff"] = float(max(np.max(np.abs(a - b)) for a, b in zip(
                    preds[label], preds["clarabel"], strict=True)))
        out[int(H)] = rows
    return out
