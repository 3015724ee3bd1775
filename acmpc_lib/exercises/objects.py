"""The library objects an exercise answer may contain, each described by plain data.

:func:`acmpc_lib.exercises.encode_answer` writes a library object as
``{"$object": name, "fields": {...}}`` and :func:`~acmpc_lib.exercises.decode_answer` builds
it again from those fields, in the grader's process. Every entry of :func:`answer_types` is
``name -> (class, fields(obj) -> dict, build(**fields) -> obj)``. Two kinds of description:

* **by parameters**: an arm, a task, a feature, a term, a KOMO problem are rebuilt from what
  defines them with the library's own constructors (a subclass with other methods arrives as
  the library's class). What is *computed* from them is computed again here, never taken
  from the student's kernel: a :class:`~acmpc_lib.solvers.Plan` travels as its problem, its
  method and its trajectory, and is rebuilt by solving the problem again (warm-started at
  that trajectory, so the trajectory only chooses the local optimum, it certifies nothing);
  a :class:`~acmpc_lib.tasks.sliding.TrajectoryResult` travels as its task and method and
  is rebuilt by :func:`~acmpc_lib.tasks.sliding.generate_trajectory`; a
  :class:`~acmpc_lib.studies.shooting_task.ShootingCurve` as the arguments of
  :func:`~acmpc_lib.studies.shooting_task.shoot_task`, which runs again.
* **by values**: a :class:`~acmpc_lib.mpc.cost_to_go.CostToGo` (its arrays) and a QP (its
  matrices; sparse ones as ``shape, row, col, data``) are data. The checks that take them
  compare them with what they recompute themselves (2.1, 3.2) or only measure them (10.1,
  10.2: the grader computes the QP's size and solves it itself).

Recomputations are bounded (the grader runs them in its own process): a rebuilt problem has
at most :data:`MAX_VARIABLES` decision variables, a sliding task at most :data:`MAX_TASK_STEPS`
steps, a shooting curve at most :data:`MAX_HORIZONS` horizons. The course's exercises stay far
below (50 and 100 variables, one horizon up to 20), where a rebuild takes well under a second
(a shooting curve of 20 horizons about one second).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

#: largest ``T * n`` of a KOMO problem rebuilt (and re-solved) in the grader
MAX_VARIABLES = 2000
#: largest ``T`` of a sliding task rebuilt (and solved from every initial guess) in the grader
MAX_TASK_STEPS = 200
#: most horizons of a shooting curve re-shot in the grader
MAX_HORIZONS = 50


def _bounded(value: int, limit: int, what: str) -> int:
    if value > limit:
        raise ValueError(f"{what} is {value}, more than the grader rebuilds ({limit})")
    return value


def _problem(T: int, prefix: np.ndarray, terms: list, name: str):
    from acmpc_lib.komo import KOMOProblem

    prefix = np.asarray(prefix, dtype=float)
    _bounded(int(T) * (prefix.shape[-1] if prefix.ndim == 2 else 1), MAX_VARIABLES,
             "the problem's number of variables T n")
    return KOMOProblem(T, prefix, terms, name=name)


def _term(name: str, kind: str, feature: Any, times: np.ndarray, weight: float,
          target: np.ndarray | None):
    from acmpc_lib.komo import Term, TermKind

    return Term(name, feature, TermKind(kind), np.asarray(times, dtype=np.int64),
                float(weight), target)


def _plan_fields(plan) -> dict:
    return {"problem": plan.problem, "method": plan.method, "x": np.asarray(plan.x, float)}


def _plan(problem, method: str, x: np.ndarray):
    """The plan of ``problem``, solved here (warm-started at ``x``)."""
    from acmpc_lib.solvers import METHODS, solve

    if method not in METHODS:
        raise ValueError(f"the plan's method {method!r} is not one of {sorted(METHODS)}")
    return solve(problem, method, x0=problem.check_trajectory(x))


def _task(**fields: Any):
    from acmpc_lib.tasks.sliding import TaskConfig

    _bounded(int(fields.get("T", 0)), MAX_TASK_STEPS, "the task's T")
    return TaskConfig(**fields)


def _trajectory(config, method: str):
    from acmpc_lib.tasks.sliding import generate_trajectory

    return generate_trajectory(config, method)


def _curve_fields(curve) -> dict:
    if curve.plan_result is None:
        raise ValueError("a ShootingCurve built by hand (without shoot_task's plan_result)")
    return {"plan_result": curve.plan_result, "Hs": [int(h) for h in curve.Hs],
            "rho": curve.rho, "cost_to_go": curve.cost_to_go,
            "linearization": curve.linearization, "start": curve.start,
            "direct": curve.direct, "backend": curve.backend, "solver": curve.solver,
            "label": curve.label, "mpc_options": dict(curve.mpc_options)}


def _curve(plan_result, Hs: list, mpc_options: dict, **kw: Any):
    from acmpc_lib.studies.shooting_task import shoot_task

    _bounded(len(Hs), MAX_HORIZONS, "the number of horizons")
    return shoot_task(plan_result, Hs, **kw, **mpc_options)


def _controller_fields(mpc) -> dict:
    ctg = mpc.cost_to_go
    V = np.asarray(ctg.V, float)
    psd = bool(all(np.linalg.eigvalsh(0.5 * (Vt + Vt.T))[0] >= -1e-12 * max(1.0, np.abs(Vt).max())
                   for Vt in V))
    return {"plan": mpc.plan, "config": mpc.config,
            "cost_to_go": {"mode": ctg.mode, "mu": ctg.mu, "nu": ctg.nu, "method": ctg.method,
                           "cost_second_order": ctg.cost_second_order, "psd_clipped": psd}}


def _controller(plan, config, cost_to_go: dict):
    """An ACMPC whose cost-to-go is built here from the (re-solved) plan: the kernel's
    arrays never travel, only how they were built (and whether ``V_t`` were made PSD)."""
    from acmpc_lib.mpc import ACMPC
    from acmpc_lib.mpc.cost_to_go import build_cost_to_go

    opts = dict(cost_to_go)
    psd = bool(opts.pop("psd_clipped", False))
    ctg = build_cost_to_go(plan.problem, plan, **opts)
    return ACMPC(plan, ctg.psd_clipped()[0] if psd else ctg, config)


def _stiffness_fields(point) -> dict:
    if point.source is None:
        raise ValueError("a StiffnessPoint not computed by mpc_stiffness_along_plan")
    src = point.source
    return {"t": point.t, "mpc": src.mpc, "arm": src.arm, "tau": src.tau, "eps": src.eps,
            "velocity": src.velocity, "seam": src.seam}


def _stiffness(t: int, mpc, arm, tau: float, eps: float, velocity: str, seam):
    from acmpc_lib.studies.stiffness import mpc_stiffness_along_plan

    return mpc_stiffness_along_plan(mpc, arm, tau, [t], eps=eps, seam=seam,
                                    velocity=velocity)[0]


def _sparse_fields(m) -> dict:
    coo = m.tocoo()
    return {"shape": tuple(int(s) for s in coo.shape), "row": coo.row.astype(np.int64),
            "col": coo.col.astype(np.int64), "data": coo.data.astype(float)}


def _sparse(shape: tuple, row: np.ndarray, col: np.ndarray, data: np.ndarray):
    import scipy.sparse as sp

    return sp.csc_matrix((np.asarray(data, float), (np.asarray(row, np.int64),
                                                    np.asarray(col, np.int64))),
                         shape=tuple(int(s) for s in shape))


def _all_fields(obj) -> dict:
    return {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}


def answer_types() -> dict[str, tuple[type, Callable[[Any], dict], Callable[..., Any]]]:
    """name -> (class, its plain-data fields, its constructor from them); see the module
    docstring. Order matters: the first class an object is an instance of describes it."""
    from dataclasses import asdict

    import qpsolvers
    import scipy.sparse as sp

    from acmpc_lib.arm.contact import TableContact
    from acmpc_lib.arm.robot import ArmParameters, TwoLinkArm
    from acmpc_lib.komo import AffineFeature, Difference, KOMOProblem, Term
    from acmpc_lib.mpc import ACMPC, MPCConfig
    from acmpc_lib.mpc.cost_to_go import CostToGo
    from acmpc_lib.mpc.step_qp import StepQP
    from acmpc_lib.solvers import Plan
    from acmpc_lib.studies.shooting_task import ShootingCurve
    from acmpc_lib.studies.stiffness import StiffnessPoint
    from acmpc_lib.tasks.sliding import TableDistanceFeature, TaskConfig, TrajectoryResult

    return {
        "TwoLinkArm": (TwoLinkArm, lambda a: asdict(a.params),
                       lambda **f: TwoLinkArm(ArmParameters(**f))),
        "ArmParameters": (ArmParameters, asdict, ArmParameters),
        "TableContact": (TableContact, asdict, TableContact),
        "Difference": (Difference, lambda d: {"order": d.order, "n": d.n},
                       lambda order, n: Difference(int(order), int(n))),
        "AffineFeature": (AffineFeature, lambda f: {"A": f.A, "b": f.b, "order": f.order,
                                                    "n": f.n, "name": f.name},
                          lambda A, b, order, n, name: AffineFeature(A, b, order=order, n=n,
                                                                     name=name)),
        "TableDistanceFeature": (
            TableDistanceFeature,
            lambda f: {"arm": f.arm, "table_height": f.table_height, "sign": f.sign,
                       "name": f.name},
            lambda arm, table_height, sign, name: TableDistanceFeature(
                arm, table_height, sign=sign, name=name)),
        "Term": (Term, lambda t: {"name": t.name, "kind": str(t.kind.value),
                                  "feature": t.feature, "times": np.asarray(t.times),
                                  "weight": t.weight, "target": t.target}, _term),
        "KOMOProblem": (KOMOProblem, lambda p: {"T": p.T, "prefix": p.prefix,
                                                "terms": list(p.terms), "name": p.name},
                        _problem),
        "Plan": (Plan, _plan_fields, _plan),
        "CostToGo": (CostToGo, _all_fields, CostToGo),
        "TaskConfig": (TaskConfig, _all_fields, _task),
        "TrajectoryResult": (TrajectoryResult, lambda r: {"config": r.config,
                                                          "method": r.plan.method},
                             _trajectory),
        "ShootingCurve": (ShootingCurve, _curve_fields, _curve),
        "MPCConfig": (MPCConfig, _all_fields, MPCConfig),
        "ACMPC": (ACMPC, _controller_fields, _controller),
        "StiffnessPoint": (StiffnessPoint, _stiffness_fields, _stiffness),
        "StepQP": (StepQP, _all_fields, StepQP),
        "QPProblem": (qpsolvers.Problem, lambda q: {k: getattr(q, k) for k in (
            "P", "q", "G", "h", "A", "b", "lb", "ub")}, qpsolvers.Problem),
        "SparseMatrix": (sp.spmatrix, _sparse_fields, _sparse),
    }
