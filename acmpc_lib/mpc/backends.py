"""Solver back-ends for the step QP: cvxpy (teaching path), direct Clarabel, qpsolvers.

Each back-end turns a :class:`~acmpc_lib.mpc.step_qp.StepStructure` plus one step's
:class:`~acmpc_lib.mpc.step_qp.BlockValues` into a :class:`RawSolution`. Objects that are
expensive to build (the DPP cvxpy problem, the persistent Clarabel solver) are stored in the
structure's ``backend_cache`` so they are built once per structure and shared.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import clarabel
import cvxpy as cp
import numpy as np
import qpsolvers

from acmpc_lib.errors import NonConvexTermError
from acmpc_lib.mpc.step_qp import BlockValues, StepStructure

#: qpsolvers solvers that work on dense matrices (we hand them dense arrays directly).
DENSE_SOLVERS = ("daqp", "quadprog", "qpoases", "proxqp")


@dataclass
class RawSolution:
    """What a back-end returns for one QP.

    ``y``: ``[vec(x) ; slack]`` or ``None`` on failure; ``objective``: model objective
    including constants; ``status``: solver's own status string; ``success``: usable answer.
    """

    y: np.ndarray | None
    objective: float
    status: str
    success: bool
    iterations: int | None
    solve_time_s: float


def default_solver_options(solver: str, tolerance: float) -> dict[str, Any]:
    """Tight, solver-specific tolerances so every back-end returns the same step.

    The step QPs are badly conditioned (smooth costs with little curvature next to stiff
    cost-to-go directions): an interior-point duality gap ``eps`` leaves errors of order
    ``sqrt(eps / curvature)`` in ``x``, hence the default ``tolerance = 1e-12`` (about two
    more Clarabel iterations than 1e-9, and ~1e-7 in ``x`` instead of ~1e-5). First-order
    and proximal solvers get a floor they can reach.
    """
    tol = float(tolerance)
    return {
        "clarabel": {"tol_gap_abs": tol, "tol_gap_rel": tol, "tol_feas": tol,
                     "tol_ktratio": min(1e-8, 100 * tol)},
        "daqp": {"primal_tol": tol, "dual_tol": tol},
        "osqp": {"eps_abs": max(tol, 1e-9), "eps_rel": max(tol, 1e-9), "max_iter": 200000,
                 "polishing": True},
        "proxqp": {"eps_abs": max(tol, 1e-10), "eps_rel": 0.0},
        "piqp": {"eps_abs": max(tol, 1e-10), "eps_rel": max(tol, 1e-10)},
        "scs": {"eps_abs": max(tol, 1e-9), "eps_rel": max(tol, 1e-9)},
    }.get(solver, {})


# ---------------------------------------------------------------------- cvxpy
class CvxpyStep:
    """The step QP as a DPP cvxpy problem (built once per structure).

    Quadratics are written as ``cp.sum_squares(J w + c)`` with ``J`` a constant (linear
    features) or a Parameter (linearized features, the cost-to-go factor, the tube),
    vectorised over the horizon: one expression per block, never one per time step.
    """

    def __init__(self, structure: StepStructure, extra_cost=None, t: int | None = None) -> None:
        s = structure
        k, n, L = s.k, s.n, s.L
        self.x = cp.Variable((L, n), name="x")
        ext = cp.vstack([np.zeros((k, n)), self.x])
        self.c_params: list[cp.Parameter] = []
        self.j_params: list[list[cp.Parameter]] = []
        res: dict[str, list] = {"cost": [], "ineq": [], "eq": []}
        for b, blk in enumerate(s.blocks):
            m, d, nw = blk.m, blk.d, blk.ext_rows.shape[1]
            C = cp.Parameter((m, d), name=f"c{b}_{blk.name}")
            jps: list[cp.Parameter] = []
            if m == 1:
                w = cp.hstack([ext[int(r), :] for r in blk.ext_rows[0]])
                if blk.const_jac is not None:
                    r = blk.const_jac @ w + C[0, :]
                else:
                    jps = [cp.Parameter((d, nw * n), name=f"J{b}_{blk.name}")]
                    r = jps[0] @ w + C[0, :]
            else:
                W = cp.hstack([ext[blk.ext_rows[:, j], :] for j in range(nw)])  # (m, nw n)
                if blk.const_jac is not None:
                    r = cp.vec(W @ blk.const_jac.T + C, order="C")
                else:
                    jps = [cp.Parameter((m, nw * n), name=f"J{b}{a}_{blk.name}")
                           for a in range(d)]
                    parts = [cp.sum(cp.multiply(jps[a], W), axis=1) + C[:, a]
                             for a in range(d)]
                    r = parts[0] if d == 1 else cp.hstack(parts)
            self.c_params.append(C)
            self.j_params.append(jps)
            res[blk.kind].append(r)
        self.q_lin = cp.Parameter(L * n, name="q_lin")
        objective = self.q_lin @ cp.vec(self.x, order="C")
        if res["cost"]:
            objective = objective + cp.sum_squares(cp.hstack(res["cost"]))
        if extra_cost is not None:
            objective = objective + student_term(extra_cost, self.x, t)
        constraints = []
        self.slack = None
        self.w1 = cp.Parameter(nonneg=True, name="slack_weight")
        self.w2 = cp.Parameter(nonneg=True, name="sqrt_slack_quadratic")
        mg, mh = s.m["ineq"], s.m["eq"]
        if s.n_slack:
            # one slack vector: s (inequalities), then p and m (equalities r = p - m)
            self.slack = cp.Variable(s.n_slack, nonneg=True, name="slack")
            objective = objective + self.w1 * cp.sum(self.slack) + cp.sum_squares(
                self.w2 * self.slack)
        if res["ineq"]:
            constraints.append(cp.hstack(res["ineq"]) <= self.slack[:mg])
        if res["eq"]:
            constraints.append(cp.hstack(res["eq"]) == self.slack[mg:mg + mh]
                               - self.slack[mg + mh:])
        self.problem = cp.Problem(cp.Minimize(objective), constraints)

    def set_values(self, values: list[BlockValues], q_lin: np.ndarray, slack_weight: float,
                   slack_quadratic: float) -> None:
        """Copy one step's numbers into the Parameters (no re-canonicalisation)."""
        for C, jps, val in zip(self.c_params, self.j_params, values, strict=True):
            C.value = val.c
            if len(jps) == 1 and val.J.shape[0] == 1:
                jps[0].value = val.J[0]
            else:
                for a, jp in enumerate(jps):
                    jp.value = val.J[:, a, :]
        self.q_lin.value = q_lin
        self.w1.value = slack_weight
        self.w2.value = float(np.sqrt(slack_quadratic))

    def solve(self, constant: float, options: dict[str, Any]) -> RawSolution:
        t0 = time.perf_counter()
        try:
            self.problem.solve(solver=cp.CLARABEL, **options)
            status = self.problem.status
        except cp.error.SolverError as exc:  # the solver crashed or gave up
            status = f"solver_error: {exc}"
        dt = time.perf_counter() - t0
        ok = status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) and self.x.value is not None
        if not ok:
            return RawSolution(None, np.nan, status, False, _cvxpy_iterations(self.problem), dt)
        y = self.x.value.ravel()
        if self.slack is not None:
            y = np.concatenate([y, self.slack.value])
        return RawSolution(y, float(self.problem.value) + constant, status, True,
                           _cvxpy_iterations(self.problem), dt)


def _cvxpy_iterations(problem: cp.Problem) -> int | None:
    stats = problem.solver_stats
    return None if stats is None or stats.num_iters is None else int(stats.num_iters)


def student_term(extra_cost, x: cp.Variable, t: int | None = None) -> cp.Expression:
    """Evaluate and check a student's cvxpy cost term ``extra_cost(x)``.

    The term must be a scalar, convex, DCP (and DPP) expression: the step minimises it.
    Anything else raises :class:`NonConvexTermError` saying what was found and what to
    write instead (cvxpy's own DCP errors are caught and explained the same way).
    """
    hint = ("a cost that is minimised must be convex: write it as a weight >= 0 times "
            "cp.sum_squares(...), cp.norm1(...) or cp.sum(cp.pos(...)); products of variables "
            "(x[:, 0] * x[:, 1]), -cp.sum_squares(...) and cp.sqrt(...) are not convex.")
    try:
        expr = extra_cost(x)
    except cp.error.DCPError as exc:
        raise NonConvexTermError(f"cvxpy rejected the term: {exc}", term="extra_cost",
                                 time_step=t, hint=hint) from None
    if not isinstance(expr, cp.Expression):
        raise NonConvexTermError(
            f"the term returned {type(expr).__name__}, not a cvxpy expression.",
            term="extra_cost", time_step=t, hint="build it from the variable x with cvxpy atoms.")
    if expr.size != 1:
        raise NonConvexTermError(
            f"the term has shape {expr.shape}; a cost term must be a scalar.",
            term="extra_cost", time_step=t, hint="wrap it in cp.sum(...) or cp.sum_squares(...).")
    if not expr.is_convex():
        found = {"UNKNOWN": "of unknown curvature (not DCP)"}.get(expr.curvature,
                                                                   expr.curvature.lower())
        raise NonConvexTermError(f"the term is {found}, not convex.",
                                 term="extra_cost", time_step=t, hint=hint)
    if not expr.is_dcp(dpp=True):
        raise NonConvexTermError("the term breaks cvxpy's DPP rules.", term="extra_cost",
                                 time_step=t, hint="use constants, not cp.Parameter products.")
    return cp.reshape(expr, ())


def solve_cvxpy(structure: StepStructure, values: list[BlockValues], q_lin: np.ndarray,
                extra_constant: float, slack_weight: float, slack_quadratic: float,
                options: dict[str, Any], extra_cost=None, t: int | None = None) -> RawSolution:
    """Solve with the structure's cached :class:`CvxpyStep` (built on first use).

    ``extra_cost``: optional student term (see :func:`student_term`); the step is cached
    per term so shared structures stay untouched.
    """
    # the key holds the function itself (an id() could be reused after garbage collection)
    key = "cvxpy" if extra_cost is None else ("cvxpy", extra_cost)
    step = structure.backend_cache.get(key)
    if step is None:
        step = structure.backend_cache[key] = CvxpyStep(structure, extra_cost, t)
    step.set_values(values, q_lin, slack_weight, slack_quadratic)
    return step.solve(extra_constant, options)


# ---------------------------------------------------------------------- Clarabel
_CLARABEL_OK = ("Solved", "AlmostSolved")


def _clarabel_settings(options: dict[str, Any]) -> clarabel.DefaultSettings:
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.presolve_enable = False  # required for in-place data updates
    settings.input_sparse_dropzeros = False
    for key, value in options.items():
        setattr(settings, key, value)
    return settings


def solve_clarabel(structure: StepStructure, parts: dict[str, np.ndarray],
                   options: dict[str, Any]) -> RawSolution:
    """Solve with a persistent Clarabel solver of this structure, updating its data."""
    s = structure
    p_data = s.P_triu.data(parts["P_entries"][s._P_upper])
    k_data = s.K.data(np.concatenate([parts["A_entries"], parts["G_entries"]]))
    rhs = np.concatenate([parts["b"], parts["h"]])
    key = ("clarabel", tuple(sorted(options.items())))
    t0 = time.perf_counter()
    solver = s.backend_cache.get(key)
    if solver is None:
        import scipy.sparse as sp

        cones = []
        if s.m["eq"]:
            cones.append(clarabel.ZeroConeT(s.m["eq"]))
        if s.m["ineq"] or s.n_slack:
            cones.append(clarabel.NonnegativeConeT(s.m["ineq"] + s.n_slack))
        P = sp.csc_matrix((p_data, s.P_triu.indices, s.P_triu.indptr), shape=s.P_triu.shape)
        K = sp.csc_matrix((k_data, s.K.indices, s.K.indptr), shape=s.K.shape)
        solver = clarabel.DefaultSolver(P, parts["q"], K, rhs, cones,
                                        _clarabel_settings(options))
        s.backend_cache[key] = solver
    else:
        solver.update(P=p_data, q=parts["q"], A=k_data, b=rhs)
    sol = solver.solve()
    dt = time.perf_counter() - t0
    status = str(sol.status)
    ok = status in _CLARABEL_OK
    y = np.array(sol.x) if ok else None
    obj = float(sol.obj_val) + parts["constant"] if ok else np.nan
    return RawSolution(y, obj, status, ok, int(sol.iterations), dt)


# ---------------------------------------------------------------------- qpsolvers
def qpsolvers_problem(structure: StepStructure, parts: dict[str, np.ndarray],
                      dense: bool) -> qpsolvers.Problem:
    """The step QP as a ``qpsolvers.Problem`` (dense arrays or sparse CSC)."""
    s = structure
    build = (lambda pat, v: pat.dense(v)) if dense else (lambda pat, v: pat.matrix(v))
    P = build(s.P_full, parts["P_entries"])
    G = build(s.G, parts["G_entries"]) if s.G.shape[0] else None
    A = build(s.A, parts["A_entries"]) if s.m["eq"] else None
    return qpsolvers.Problem(P, parts["q"], G, parts["h"] if G is not None else None,
                             A, parts["b"] if A is not None else None)


def solve_qpsolvers(structure: StepStructure, parts: dict[str, np.ndarray], solver: str,
                    options: dict[str, Any]) -> RawSolution:
    """Solve with ``qpsolvers.solve_problem(problem, solver)``."""
    t0 = time.perf_counter()
    problem = qpsolvers_problem(structure, parts, dense=solver in DENSE_SOLVERS)
    try:
        sol = qpsolvers.solve_problem(problem, solver=solver, **options)
        ok = bool(sol.found) and sol.x is not None and np.all(np.isfinite(sol.x))
        status = "found" if ok else "not_found"
    except Exception as exc:  # noqa: BLE001  (any solver crash becomes a failed step)
        sol, ok, status = None, False, f"error: {exc}"
    dt = time.perf_counter() - t0
    if not ok:
        return RawSolution(None, np.nan, status, False, None, dt)
    y = np.asarray(sol.x, dtype=float)
    obj = float(0.5 * y @ (problem.P @ y) + parts["q"] @ y + parts["constant"])
    return RawSolution(y, obj, status, True, _qpsolvers_iterations(sol), dt)


def _qpsolvers_iterations(sol: qpsolvers.Solution) -> int | None:
    extras = sol.extras or {}
    info = extras.get("info")
    for source in (extras, info if isinstance(info, dict) else {}):
        for key in ("iter", "iterations", "num_iters", "iter_count"):
            if key in source:
                try:
                    return int(source[key])
                except (TypeError, ValueError):
                    pass
    for attr in ("iter", "iterations"):
        if info is not None and hasattr(info, attr):
            return int(getattr(info, attr))
    return None
