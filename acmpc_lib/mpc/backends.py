"""Solver back-ends for the step QP: cvxpy (teaching path), direct Clarabel, DAQP, qpsolvers.

Each back-end is a *workspace*: an object owned by one controller for one time step ``t``,
built once by :meth:`ACMPC.setup` from the step's structure and its numbers at the plan
(so its state never depends on what was solved before), then fed one step's numbers per
call. Workspaces expose the same three methods:

* ``vector(values, q_lin, extra) -> u``: the prefix-dependent numbers of the step as one
  flat vector (for ``linearization="plan"`` this is an affine function of the prefix that
  the controller precomputes, see :class:`~acmpc_lib.mpc.controller.ACMPC`), and
  ``vectors(points)``, the same for a list of ``(values, q_lin, extra)`` at once (rows);
* ``solve_vector(u)``: update only those numbers in the persistent solver and solve;
* ``solve_full(values, q_lin, extra)``: update matrices and vectors (re-linearized steps).

Every call returns a :class:`RawSolution`; a solver exception, a non-optimal status or a
non-finite answer is a failed solution with the reason in ``status`` (the controller
counts it as a fallback and warns), never an exception.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import clarabel
import numpy as np
import scipy.sparse as sp

from acmpc_lib.errors import NonConvexTermError, ProblemDefinitionError
from acmpc_lib.mpc.step_qp import BlockValues, StepStructure

if TYPE_CHECKING:  # imported where used: cvxpy and qpsolvers take about 1.5 s to import, and
    import cvxpy as cp  # the direct Clarabel path, the default of every study, needs neither
    import qpsolvers

#: qpsolvers solvers that work on dense matrices (we hand them dense arrays directly).
DENSE_SOLVERS = ("daqp", "quadprog", "qpoases", "proxqp")
_CLARABEL_OK = ("Solved", "AlmostSolved")
_INF = np.inf


@dataclass
class RawSolution:
    """What a back-end returns for one QP.

    ``y``: ``[vec(x) ; slack]`` or ``None`` on failure; ``objective``: model objective
    including constants; ``status``: solver's own status string (or the reason the answer
    was rejected); ``success``: usable answer.
    """

    y: np.ndarray | None
    objective: float
    status: str
    success: bool
    iterations: int | None
    solve_time_s: float


def _failed(status: str, dt: float, iterations: int | None = None) -> RawSolution:
    return RawSolution(None, np.nan, status, False, iterations, dt)


def _checked(y: np.ndarray, objective: float, status: str, iterations: int | None,
             dt: float) -> RawSolution:
    """Reject a non-finite answer whatever the solver's status says."""
    if not (np.all(np.isfinite(y)) and np.isfinite(objective)):
        return _failed(f"non-finite answer (solver status '{status}')", dt, iterations)
    return RawSolution(y, objective, status, True, iterations, dt)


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


def known_solver_options(solver: str) -> set[str] | None:
    """Option names ``solver`` accepts (``None``: not known, passed through unchecked)."""
    if solver == "clarabel":
        return {a for a in dir(clarabel.DefaultSettings()) if not a.startswith("_")
                and a != "default"}
    if solver == "daqp":
        import daqp

        return set(daqp.Model().settings)
    return None


def check_solver_options(solver: str, options: dict[str, Any]) -> None:
    """Raise :class:`ProblemDefinitionError` for an option ``solver`` does not know."""
    known = known_solver_options(solver)
    if known is None:
        return
    unknown = sorted(set(options) - known)
    if unknown:
        raise ProblemDefinitionError(
            f"unknown {solver} option(s) {unknown}.", term="solver_options",
            hint=f"{solver} accepts: {', '.join(sorted(known))}.")


# ---------------------------------------------------------------------- Clarabel
def _clarabel_settings(options: dict[str, Any]) -> clarabel.DefaultSettings:
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.presolve_enable = False  # required for in-place data updates
    settings.input_sparse_dropzeros = False
    for key, value in options.items():
        setattr(settings, key, value)
    return settings


def _clarabel_solve(solver: clarabel.DefaultSolver, x_cols: slice | None, constant: float,
                    t0: float) -> RawSolution:
    try:
        sol = solver.solve()
    except Exception as exc:  # noqa: BLE001  (any solver crash becomes a failed step)
        return _failed(f"clarabel raised {type(exc).__name__}: {exc}",
                       time.perf_counter() - t0)
    dt = time.perf_counter() - t0
    status = str(sol.status)
    if status not in _CLARABEL_OK:
        return _failed(status, dt, int(sol.iterations))
    x = np.array(sol.x)
    y = x if x_cols is None else x[x_cols]
    return _checked(y, float(sol.obj_val) + constant, status, int(sol.iterations), dt)


class _Workspace:
    """What every workspace shares: :meth:`vectors` as one :meth:`vector` per point (a
    workspace whose vector is one product overrides it with a batched one)."""

    def vectors(self, points: list[tuple[list[BlockValues], np.ndarray, float]]
                ) -> np.ndarray:
        """``vector(*point)`` for every point, as the rows of one array."""
        return np.array([self.vector(*point) for point in points])


class ClarabelWorkspace(_Workspace):
    """The step QP assembled directly; one persistent Clarabel solver, data updated in place.

    The vector ``u`` of :meth:`vector` is ``[q (n_y); rhs = [b; h]; rc; extra]`` where
    ``rc`` are the cost residual offsets (the objective constant is ``rc.rc + extra``).
    """

    def __init__(self, structure: StepStructure, values: list[BlockValues],
                 q_lin: np.ndarray, extra: float, slack_weight: float,
                 slack_quadratic: float, options: dict[str, Any]) -> None:
        s = self.structure = structure
        self.slack_weight, self.slack_quadratic = slack_weight, slack_quadratic
        self.options = options
        parts = s.assemble(values, q_lin, extra, slack_weight, slack_quadratic)
        cones = []
        if s.m["eq"]:
            cones.append(clarabel.ZeroConeT(s.m["eq"]))
        if s.m["ineq"] or s.n_slack:
            cones.append(clarabel.NonnegativeConeT(s.m["ineq"] + s.n_slack))
        P, K, rhs = self._matrices(parts)
        self.solver = clarabel.DefaultSolver(
            sp.csc_matrix((P, s.P_triu.indices, s.P_triu.indptr), shape=s.P_triu.shape),
            parts["q"], sp.csc_matrix((K, s.K.indices, s.K.indptr), shape=s.K.shape),
            rhs, cones, _clarabel_settings(options))
        self._n_q, self._n_rhs = s.n_y, len(rhs)
        self._base = (P, K)  # the matrices solve_vector assumes (restored after solve_full)
        self._dirty = False

    def _matrices(self, parts: dict[str, np.ndarray]) -> tuple[np.ndarray, ...]:
        s = self.structure
        return (s.P_triu.data(parts["P_entries"][s._P_upper]),
                s.K.data(np.concatenate([parts["A_entries"], parts["G_entries"]])),
                np.concatenate([parts["b"], parts["h"]]))

    def vector(self, values: list[BlockValues], q_lin: np.ndarray, extra: float
               ) -> np.ndarray:
        q, h, b, rc = self.structure.vectors(values, q_lin, self.slack_weight)
        return np.concatenate([q, b, h, rc, [extra]])

    def solve_vector(self, u: np.ndarray) -> RawSolution:
        t0 = time.perf_counter()
        nq, nr = self._n_q, self._n_rhs
        rc = u[nq + nr:-1]
        mats = {}
        if self._dirty:
            mats, self._dirty = {"P": self._base[0], "A": self._base[1]}, False
        try:
            self.solver.update(q=u[:nq], b=u[nq:nq + nr], **mats)
        except Exception as exc:  # noqa: BLE001
            return _failed(f"clarabel update raised {type(exc).__name__}: {exc}",
                           time.perf_counter() - t0)
        return _clarabel_solve(self.solver, None, float(rc @ rc + u[-1]), t0)

    def solve_full(self, values: list[BlockValues], q_lin: np.ndarray, extra: float
                   ) -> RawSolution:
        s = self.structure
        parts = s.assemble(values, q_lin, extra, self.slack_weight, self.slack_quadratic)
        P, K, rhs = self._matrices(parts)
        t0 = time.perf_counter()
        self._dirty = True
        try:
            self.solver.update(P=P, q=parts["q"], A=K, b=rhs)
        except Exception as exc:  # noqa: BLE001
            return _failed(f"clarabel update raised {type(exc).__name__}: {exc}",
                           time.perf_counter() - t0)
        return _clarabel_solve(self.solver, None, parts["constant"], t0)


# ---------------------------------------------------------------------- DAQP
class DaqpWorkspace(_Workspace):
    """The step QP on a persistent dense ``daqp.Model`` (the fast path).

    DAQP's form ``min 1/2 y^T H y + f^T y, blower <= [y; A_d y] <= bupper``: simple bounds
    on every variable (``x`` free, slacks ``>= 0``), then the inequality rows
    ``G_x x - s <= h`` and the equality rows ``A_x x - p + m = b`` (sense 5). Each solve
    starts from the active set of the step solved at the plan's own prefix during
    ``setup()`` (a fixed warm start, so an answer never depends on earlier calls).
    ``u = [f; bupper_rows; blower_rows; rc; extra]``.
    """

    def __init__(self, structure: StepStructure, values: list[BlockValues],
                 q_lin: np.ndarray, extra: float, slack_weight: float,
                 slack_quadratic: float, options: dict[str, Any]) -> None:
        import daqp

        s = self.structure = structure
        self.slack_weight, self.slack_quadratic = slack_weight, slack_quadratic
        nx, ns, mg, mh = s.n_x, s.n_slack, s.m["ineq"], s.m["eq"]
        self._ny, self._mg, self._mh = s.n_y, mg, mh
        parts = s.assemble(values, q_lin, extra, slack_weight, slack_quadratic)
        H, A_d = self._matrices(parts)
        self._bounds_up = np.full(s.n_y, _INF)
        self._bounds_lo = np.concatenate([np.full(nx, -_INF), np.zeros(ns)])
        self._sense0 = np.concatenate([np.zeros(s.n_y + mg, dtype=np.int32),
                                       np.full(mh, 5, dtype=np.int32)])
        bu, bl = self._bounds(parts["h"][:mg], parts["b"])
        self.model = daqp.Model()
        self.model.settings = dict(options)
        flag, _ = self.model.setup(H, parts["q"], A_d, bu, bl, self._sense0.copy())
        self._base = (H, A_d)  # the matrices solve_vector assumes (restored after solve_full)
        self._dirty = False
        self._rows = mg + mh
        ny, m = s.n_y, s.n_y + mg + mh
        self._slices = (slice(0, ny), slice(ny, ny + m), slice(ny + m, ny + 2 * m),
                        slice(ny + 2 * m, -1))
        self.warm_sense = self._sense0.copy()
        if flag >= 0:
            _, _, exitflag, info = self.model.solve()
            if exitflag > 0:
                self.warm_sense = self._active_sense(info["lam"])

    def _matrices(self, parts: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        s = self.structure
        H = s.P_full.dense(parts["P_entries"])
        A_d = np.vstack([s.G.dense(parts["G_entries"])[:self._mg],
                         s.A.dense(parts["A_entries"])])
        return H, A_d

    def _bounds(self, h: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return (np.concatenate([self._bounds_up, h, b]),
                np.concatenate([self._bounds_lo, np.full(self._mg, -_INF), b]))

    def _active_sense(self, lam: np.ndarray) -> np.ndarray:
        """DAQP sense flags of the active set ``lam != 0`` (1 active, +2 at the lower bound)."""
        sense = self._sense0.copy()
        free = sense == 0
        act = free & (lam != 0)
        sense[act] = 1 + 2 * (lam[act] < 0)
        return sense

    def vector(self, values: list[BlockValues], q_lin: np.ndarray, extra: float
               ) -> np.ndarray:
        q, h, b, rc = self.structure.vectors(values, q_lin, self.slack_weight)
        bu, bl = self._bounds(h[:self._mg], b)
        return np.concatenate([q, bu, bl, rc, [extra]])

    def _solve(self, H: np.ndarray, f: np.ndarray, constant: float, t0: float
               ) -> RawSolution:
        """Solve; the objective is recomputed from ``H``, ``f`` (DAQP's ``fval`` is coarse)."""
        try:
            y, _, exitflag, info = self.model.solve()
        except Exception as exc:  # noqa: BLE001
            return _failed(f"daqp raised {type(exc).__name__}: {exc}",
                           time.perf_counter() - t0)
        dt = time.perf_counter() - t0
        iters = int(info["iterations"])
        if exitflag <= 0:
            return _failed(f"daqp exitflag {exitflag}", dt, iters)
        # (ndarray.dot: half the time of ``y @ (0.5 * (H @ y) + f)`` on these small arrays)
        objective = float(y.dot(H.dot(y)) * 0.5 + f.dot(y)) + constant
        if not math.isfinite(objective):  # NaN/inf in y propagates (NaN * 0 is NaN)
            return _failed(f"non-finite answer (daqp exitflag {exitflag})", dt, iters)
        return RawSolution(y, objective, "daqp exitflag 1" if exitflag == 1 else
                           f"daqp exitflag {exitflag}", True, iters, dt)

    def solve_vector(self, u: np.ndarray) -> RawSolution:
        t0 = time.perf_counter()
        sf, su, sl, sr = self._slices
        rc = u[sr]
        f = u[sf]
        try:
            if self._dirty:
                self.model.update(H=self._base[0], A=self._base[1])
                self._dirty = False
            self.model.update(f=f, bupper=u[su], blower=u[sl], sense=self.warm_sense)
        except Exception as exc:  # noqa: BLE001
            return _failed(f"daqp update raised {type(exc).__name__}: {exc}",
                           time.perf_counter() - t0)
        return self._solve(self._base[0], f, float(rc.dot(rc) + u[-1]), t0)

    def solve_full(self, values: list[BlockValues], q_lin: np.ndarray, extra: float
                   ) -> RawSolution:
        s = self.structure
        parts = s.assemble(values, q_lin, extra, self.slack_weight, self.slack_quadratic)
        H, A_d = self._matrices(parts)
        bu, bl = self._bounds(parts["h"][:self._mg], parts["b"])
        t0 = time.perf_counter()
        self._dirty = True
        try:
            self.model.update(H=H, f=parts["q"], A=A_d, bupper=bu, blower=bl,
                              sense=self.warm_sense)
        except Exception as exc:  # noqa: BLE001
            return _failed(f"daqp update raised {type(exc).__name__}: {exc}",
                           time.perf_counter() - t0)
        return self._solve(H, parts["q"], parts["constant"], t0)


# ---------------------------------------------------------------------- qpsolvers
def qpsolvers_problem(structure: StepStructure, parts: dict[str, np.ndarray],
                      dense: bool) -> qpsolvers.Problem:
    """The step QP as a ``qpsolvers.Problem`` (dense arrays or sparse CSC)."""
    import qpsolvers
    s = structure
    build = (lambda pat, v: pat.dense(v)) if dense else (lambda pat, v: pat.matrix(v))
    P = build(s.P_full, parts["P_entries"])
    G = build(s.G, parts["G_entries"]) if s.G.shape[0] else None
    A = build(s.A, parts["A_entries"]) if s.m["eq"] else None
    return qpsolvers.Problem(P, parts["q"], G, parts["h"] if G is not None else None,
                             A, parts["b"] if A is not None else None)


class QpsolversWorkspace(_Workspace):
    """Any qpsolvers solver: the matrices are rebuilt per call (no persistent solver)."""

    def __init__(self, structure: StepStructure, values: list[BlockValues],
                 q_lin: np.ndarray, extra: float, slack_weight: float,
                 slack_quadratic: float, options: dict[str, Any], solver: str) -> None:
        self.structure, self.solver, self.options = structure, solver, options
        self.slack_weight, self.slack_quadratic = slack_weight, slack_quadratic
        self._parts = structure.assemble(values, q_lin, extra, slack_weight, slack_quadratic)
        self._problem = qpsolvers_problem(structure, self._parts,
                                          dense=solver in DENSE_SOLVERS)

    def vector(self, values: list[BlockValues], q_lin: np.ndarray, extra: float
               ) -> np.ndarray:
        q, h, b, rc = self.structure.vectors(values, q_lin, self.slack_weight)
        return np.concatenate([q, h, b, rc, [extra]])

    def _solve(self, problem: qpsolvers.Problem, constant: float) -> RawSolution:
        import qpsolvers
        t0 = time.perf_counter()
        try:
            sol = qpsolvers.solve_problem(problem, solver=self.solver, **self.options)
        except Exception as exc:  # noqa: BLE001  (any solver crash becomes a failed step)
            return _failed(f"{self.solver} raised {type(exc).__name__}: {exc}",
                           time.perf_counter() - t0)
        dt = time.perf_counter() - t0
        if not sol.found or sol.x is None:
            return _failed(f"{self.solver}: not found", dt)
        y = np.asarray(sol.x, dtype=float)
        obj = float(0.5 * y @ (problem.P @ y) + problem.q @ y + constant)
        return _checked(y, obj, "found", _qpsolvers_iterations(sol), dt)

    def solve_vector(self, u: np.ndarray) -> RawSolution:
        import qpsolvers
        p, ny = self._problem, self.structure.n_y
        mG = 0 if p.h is None else len(p.h)
        mA = 0 if p.b is None else len(p.b)
        rc = u[ny + mG + mA:-1]
        problem = qpsolvers.Problem(p.P, u[:ny], p.G, u[ny:ny + mG] if mG else None,
                                    p.A, u[ny + mG:ny + mG + mA] if mA else None)
        return self._solve(problem, float(rc @ rc + u[-1]))

    def solve_full(self, values: list[BlockValues], q_lin: np.ndarray, extra: float
                   ) -> RawSolution:
        s = self.structure
        parts = s.assemble(values, q_lin, extra, self.slack_weight, self.slack_quadratic)
        problem = qpsolvers_problem(s, parts, dense=self.solver in DENSE_SOLVERS)
        return self._solve(problem, parts["constant"])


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


# ---------------------------------------------------------------------- cvxpy
class CvxpyStep:
    """The step QP as one DPP cvxpy ``Problem`` with ``Parameter`` s (one per structure).

    Quadratics are written as ``cp.sum_squares(J w + c)`` with ``J`` a constant (linear
    features) or a Parameter (linearized features, the cost-to-go factor, the tube),
    vectorised over the horizon: one expression per block, never one per time step.
    cvxpy compiles the problem once (``get_problem_data``); :class:`CvxpyWorkspace` then
    drives the compiled parameter maps.
    """

    def __init__(self, structure: StepStructure, extra_cost=None, t: int | None = None) -> None:
        self.structure = structure
        self.extra_cost, self._t = extra_cost, t
        self.compiled: CompiledMaps | None = None
        #: where compiled maps are read and written (:class:`acmpc_lib.mpc.store.CompiledStore`,
        #: set by :class:`~acmpc_lib.mpc.CompiledSteps` for steps without ``extra_cost``)
        self.store: Any = None
        if extra_cost is not None:  # a student's term is checked at once (messages name t)
            self._build()

    #: built on first use (:meth:`_build`): maps read from a store need none of them
    _LAZY = frozenset({"x", "c_params", "j_params", "q_lin", "w1", "w2", "slack", "problem"})

    def __getattr__(self, name: str) -> Any:
        if name in CvxpyStep._LAZY and "structure" in self.__dict__:
            self._build()
            return self.__dict__[name]
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def _build(self) -> None:
        """The cvxpy ``Problem`` with its Parameters (cvxpy imported here, once needed)."""
        import cvxpy as cp
        extra_cost, t = self.extra_cost, self._t
        s = self.structure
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
            # one slack vector: s (inequalities), then p and m (equalities r = p - m);
            # no variable attribute, so the compiled problem keeps this variable's columns
            self.slack = cp.Variable(s.n_slack, name="slack")
            constraints.append(self.slack >= 0)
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
        """Copy one step's numbers into the Parameters (cvxpy's public route)."""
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

    def compile(self, prepare: Callable[[], None] | None = None) -> CompiledMaps:
        """cvxpy's compiled parameter maps; from and to ``store`` when there is one.

        cvxpy compiles with the Parameters' values: ``prepare()`` sets them, called only
        when the maps are compiled here (not when they come from the store)."""
        if self.compiled is None:
            if self.store is not None:
                self.compiled = self.store.maps(self, prepare)
            else:
                if prepare is not None:
                    prepare()
                self.compiled = CompiledMaps(self)
        return self.compiled

    def solve_reference(self, constant: float, options: dict[str, Any]) -> RawSolution:
        """``Problem.solve`` with the Parameters' current values (the public API; slow).

        Kept as the reference the compiled path is tested against on every run.
        """
        import cvxpy as cp
        t0 = time.perf_counter()
        try:
            self.problem.solve(solver=cp.CLARABEL, **options)
            status = self.problem.status
        except Exception as exc:  # noqa: BLE001  (any solver crash becomes a failed step)
            return _failed(f"cvxpy raised {type(exc).__name__}: {exc}",
                           time.perf_counter() - t0)
        dt = time.perf_counter() - t0
        iters = _cvxpy_iterations(self.problem)
        if status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or self.x.value is None:
            return _failed(status, dt, iters)
        y = self.x.value.ravel()
        if self.slack is not None:
            y = np.concatenate([y, self.slack.value])
        return _checked(y, float(self.problem.value) + constant, status, iters, dt)


def _cvxpy_iterations(problem: cp.Problem) -> int | None:
    stats = problem.solver_stats
    return None if stats is None or stats.num_iters is None else int(stats.num_iters)


class CompiledMaps:
    """cvxpy's compiled maps of a DPP problem for Clarabel, driven directly.

    ``problem.get_problem_data(cp.CLARABEL)`` compiles the problem once into a
    ``ParamConeProg`` whose data are linear in the parameter vector ``p`` (each
    Parameter's values in Fortran order at its column, then a constant 1):
    ``P.data = R_P p``, ``[A | b].data = R_A p`` (CSC patterns fixed) and
    ``[q; d] = Q p``. This is what ``apply_parameters`` computes; here each is one sparse
    product into a preallocated pattern, so a step costs three products and a Clarabel
    update. Clarabel's form is ``A_c y + s = b_c``, ``s`` in the cones, with
    ``A_c = -A``, ``b_c = b`` (cvxpy's ``ConicSolver.apply``). Relies on cvxpy internals
    (pinned 1.9.3); ``tests/mpc/test_controller.py`` compares with ``Problem.solve``.
    """

    def __init__(self, step: CvxpyStep) -> None:
        import cvxpy as cp
        from cvxpy.reductions.solvers.conic_solvers.clarabel_conif import (
            dims_to_solver_cones,
        )

        data, _, _ = step.problem.get_problem_data(cp.CLARABEL)
        prog = data["param_prob"]
        self.cones = dims_to_solver_cones(data["dims"])
        n = prog.x.size
        self.n_var = n
        col = prog.param_id_to_col
        self.param_size = prog.total_param_size + 1
        self.constant_col = col[-1] if -1 in col else prog.total_param_size
        cols = {p.id: (int(col[p.id]), int(p.size)) for p in step.problem.parameters()}
        # where each Parameter's values go in p, by its role in the step (the workspaces
        # write p directly; the weights are absent when the step has no slacks)
        self.c_cols = [cols[C.id] for C in step.c_params]
        self.j_cols = [[cols[J.id] for J in jps] for jps in step.j_params]
        self.q_col = cols[step.q_lin.id][0]
        self.w_cols = [cols[w.id][0] if w.id in cols else -1 for w in (step.w1, step.w2)]
        if self.constant_col != prog.total_param_size:  # cvxpy's layout changed: say so
            raise RuntimeError("cvxpy's compiled parameter layout is not the expected one; "
                               "CompiledMaps needs cvxpy==1.9.3 (pinned).")
        prog.reduced_P.cache()
        prog.reduced_A.cache()
        RP = prog.reduced_P.reduced_mat
        RA = prog.reduced_A.reduced_mat
        p_idx, p_ptr, p_shape = prog.reduced_P.problem_data_index
        a_idx, a_ptr, a_shape = prog.reduced_A.problem_data_index
        # P: Clarabel wants the upper triangle; keep the entries with row <= col, in order
        p_cols = np.repeat(np.arange(p_shape[1]), np.diff(p_ptr))
        upper = p_idx <= p_cols
        self.RP = sp.csr_matrix(RP)[np.nonzero(upper)[0]]
        self.P_indices = np.asarray(p_idx[upper], dtype=np.int64)
        self.P_indptr = np.concatenate([[0], np.cumsum(np.bincount(
            p_cols[upper], minlength=p_shape[1]))]).astype(np.int64)
        # A | b: the last CSC column of the stuffed matrix is the offset b
        nA = int(a_ptr[n])
        RA = sp.csr_matrix(RA)
        self.RA_mat, self.RA_b = -RA[:nA], RA[nA:]
        self.A_indices, self.A_indptr = np.asarray(a_idx[:nA]), np.asarray(a_ptr[:n + 1])
        self.b_rows = np.asarray(a_idx[nA:])
        self.m = a_shape[0]
        self.Q = sp.csr_matrix(prog.q)
        self.x_cols = self._cols(prog, step.x)
        self.slack_cols = None if step.slack is None else self._cols(prog, step.slack)
        self.y_cols = np.concatenate([self.x_cols] + ([] if self.slack_cols is None
                                                      else [self.slack_cols]))
        dims = data["dims"]
        self.dims = (int(dims.zero), int(dims.nonneg), tuple(int(d) for d in dims.soc))
        # only the cones of a step without a student's term (zero, nonneg, second-order)
        # are written by arrays(); anything else is compiled in every process
        self._other_cones = bool(dims.psd or dims.exp or dims.p3d or getattr(dims, "pnd", []))
        self.reduction = Reduction(self, int(dims.zero))

    #: the arrays of :meth:`arrays` (besides the sparse maps, the scalars, the cones, the
    #: Parameters' places by role and the reduction)
    _ARRAYS = ("P_indices", "P_indptr", "A_indices", "A_indptr", "b_rows", "x_cols", "y_cols")
    _SPARSE = ("RP", "RA_mat", "RA_b", "Q")
    _SCALARS = ("n_var", "param_size", "constant_col", "m")

    def arrays(self) -> dict[str, np.ndarray] | None:
        """Everything the workspaces read, as plain arrays (for ``np.savez``; with
        :meth:`from_arrays` the same maps in another process), or ``None`` when the maps
        cannot be written that way (other cones than zero, nonnegative and second-order)."""
        if self._other_cones:
            return None
        out = {name: np.asarray(getattr(self, name)) for name in self._ARRAYS}
        for name in self._SPARSE:
            mat = sp.csr_matrix(getattr(self, name))
            out.update({f"{name}.data": mat.data, f"{name}.indices": mat.indices,
                        f"{name}.indptr": mat.indptr, f"{name}.shape": np.array(mat.shape)})
        out["scalars"] = np.array([getattr(self, name) for name in self._SCALARS], np.int64)
        out["slack_cols"] = np.array([], np.int64) if self.slack_cols is None \
            else np.asarray(self.slack_cols)
        out["has_slack"] = np.array(self.slack_cols is not None)
        out["dims"] = np.array([self.dims[0], self.dims[1], *self.dims[2]], np.int64)
        j_flat = [c for j in self.j_cols for c in j]
        out["c_cols"] = np.array([c for c, _ in self.c_cols], np.int64)
        out["c_sizes"] = np.array([size for _, size in self.c_cols], np.int64)
        out["j_counts"] = np.array([len(j) for j in self.j_cols], np.int64)
        out["j_cols"] = np.array([c for c, _ in j_flat], np.int64)
        out["j_sizes"] = np.array([size for _, size in j_flat], np.int64)
        out["q_w_cols"] = np.array([self.q_col, *self.w_cols], np.int64)
        out.update({f"red.{k}": v for k, v in self.reduction.arrays().items()})
        return out

    @classmethod
    def from_arrays(cls, step: CvxpyStep, arrays: dict[str, np.ndarray]) -> CompiledMaps:
        """The maps :meth:`arrays` wrote, for ``step`` (without building its cvxpy problem:
        the Parameters' places in ``p`` are stored by their role). Raises ``KeyError`` or
        ``ValueError`` when ``arrays`` do not fit ``step``'s structure."""
        self = cls.__new__(cls)
        for name in cls._ARRAYS:
            setattr(self, name, np.asarray(arrays[name]))
        for name in cls._SPARSE:
            setattr(self, name, sp.csr_matrix(
                (arrays[f"{name}.data"], arrays[f"{name}.indices"], arrays[f"{name}.indptr"]),
                shape=tuple(int(v) for v in arrays[f"{name}.shape"])))
        for name, value in zip(cls._SCALARS, arrays["scalars"], strict=True):
            setattr(self, name, int(value))
        self.slack_cols = np.asarray(arrays["slack_cols"]) if bool(arrays["has_slack"]) \
            else None
        d = [int(v) for v in arrays["dims"]]
        self.dims = (d[0], d[1], tuple(d[2:]))
        # the cones as cvxpy's dims_to_solver_cones builds them (zero, nonnegative, SOC)
        self.cones = ([clarabel.ZeroConeT(d[0])] if d[0] else []) + (
            [clarabel.NonnegativeConeT(d[1])] if d[1] else []) + [
            clarabel.SecondOrderConeT(v) for v in d[2:]]
        self._other_cones = False
        self.c_cols = [(int(c), int(n)) for c, n in zip(arrays["c_cols"], arrays["c_sizes"],
                                                          strict=True)]
        flat = [(int(c), int(n)) for c, n in zip(arrays["j_cols"], arrays["j_sizes"],
                                                 strict=True)]
        ends = np.cumsum(arrays["j_counts"])
        self.j_cols = [flat[e - c:e] for c, e in zip(arrays["j_counts"], ends, strict=True)]
        self.q_col, *self.w_cols = (int(v) for v in arrays["q_w_cols"])
        s = step.structure
        if len(self.c_cols) != len(s.blocks) or any(
                n != blk.m * blk.d for (_, n), blk in zip(self.c_cols, s.blocks, strict=True)):
            raise ValueError("the saved maps have other blocks than the step")
        if self.x_cols.size != s.L * s.n or (self.slack_cols is None) != (s.n_slack == 0):
            raise ValueError("the saved maps belong to another step")
        self.reduction = Reduction.from_arrays(
            {k[4:]: v for k, v in arrays.items() if k.startswith("red.")})
        return self

    @staticmethod
    def _cols(prog, var: cp.Variable) -> np.ndarray:
        """Columns of ``var`` (C order of its value) in the compiled variable vector."""
        start = prog.var_id_to_col[var.id]
        return start + np.arange(var.size).reshape(var.shape, order="F").ravel(order="C") \
            if var.ndim == 2 else start + np.arange(var.size)

    def matrices(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Data vectors of ``P`` (upper CSC) and of ``A_c`` for parameter vector ``p``."""
        return self.RP @ p, self.RA_mat @ p

    def vectors(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, Any]:
        """``q``, ``b_c`` and the constant ``d`` for parameter vector ``p`` (or for each
        column of ``p``: then columns, and ``d`` a row)."""
        qd = self.Q @ p
        b = np.zeros((self.m,) + p.shape[1:])
        b[self.b_rows] = self.RA_b @ p
        return qd[:-1], b, (float(qd[-1]) if p.ndim == 1 else qd[-1])


class Reduction:
    """Which of cvxpy's auxiliary variables are eliminated before Clarabel sees the step.

    cvxpy writes ``sum_squares(J w + c)`` as ``t^T t`` with a new variable ``t`` and the
    equality rows ``t - J w = c`` (Clarabel's zero cone). Such a column ``e`` appears in
    exactly one zero-cone row ``r(e)`` with a constant coefficient ``D_e`` (no Parameter in
    it), nowhere else in ``A``, and in ``P`` only on the diagonal. Eliminating it is exact:
    with ``K`` the kept columns, ``R`` those rows and ``O`` the other rows,

        z_E = M z_K + m,   M = -D^{-1} A_RK,   m = D^{-1} b_R,
        P' = P_KK + M^T diag(P_EE) M,   q' = q_K + M^T (P_EE m + q_E),   A' = A_OK,
        b' = b_O,   constant' = q_E^T m + 1/2 m^T diag(P_EE) m,

    the QP of the step on the columns cvxpy's own variables (and any auxiliary variable a
    student's term needs) keep, the size of the directly assembled one. Structural only
    (built once per compiled problem): the numbers are the workspace's. ``x`` and the
    slacks are never eliminated (the answer is read from them).
    """

    #: everything :meth:`matrices` and the workspaces read (what a stored reduction holds)
    FIELDS = ("E", "R", "D", "K", "O", "y_cols", "A_keep", "A_indices", "A_indptr",
              "P_indices", "P_indptr", "_P_keys", "_pe_pos", "_pkk_src", "_pkk_dst", "_m_src",
              "_m_row", "_m_indices", "_m_indptr", "_pair_a", "_pair_b", "_pair_dst")

    #: the patterns of the matrices handed to Clarabel (int32: see ``__init__``)
    PATTERNS = ("A_indices", "A_indptr", "P_indices", "P_indptr")

    def arrays(self) -> dict[str, np.ndarray]:
        """The reduction as plain arrays (:meth:`from_arrays` restores it)."""
        out = {name: np.asarray(getattr(self, name)) for name in self.FIELDS}
        out["zero_rows"] = np.array(self.zero_rows)
        return out

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> Reduction:
        """The reduction :meth:`arrays` gave (``KeyError`` when one is missing)."""
        self = cls.__new__(cls)
        for name in cls.FIELDS:
            setattr(self, name, np.asarray(arrays[name]))
        self.A_keep = self.A_keep.astype(bool)
        for name in self.PATTERNS:  # int32, as built (a packed file holds int64)
            setattr(self, name, getattr(self, name).astype(np.int32))
        self.zero_rows = int(arrays["zero_rows"])
        return self

    def __init__(self, maps: CompiledMaps, zero_rows: int) -> None:
        n, m = maps.n_var, maps.m
        keep_cols = np.zeros(n, dtype=bool)
        keep_cols[maps.x_cols] = True
        if maps.slack_cols is not None:
            keep_cols[maps.slack_cols] = True
        a_ptr, a_idx = maps.A_indptr, maps.A_indices
        counts = np.diff(a_ptr)
        # P (upper pattern): columns with an off-diagonal entry, as a row or as a column
        p_cols = np.repeat(np.arange(n), np.diff(maps.P_indptr))
        off = maps.P_indices != p_cols
        coupled = np.zeros(n, dtype=bool)
        coupled[maps.P_indices[off]] = True
        coupled[p_cols[off]] = True
        # coefficients that are constants: their row of the parameter map is the constant
        RA = sp.csr_matrix(maps.RA_mat)
        single = np.diff(RA.indptr) == 1
        first = RA.indptr[:-1][single]
        const_only = np.zeros(len(a_idx), dtype=bool)
        const_only[single] = RA.indices[first] == maps.constant_col
        coef = np.zeros(len(a_idx))
        coef[single] = RA.data[first]
        eliminated, rows = [], []
        used = np.zeros(m, dtype=bool)
        for j in np.nonzero(~keep_cols & (counts == 1) & ~coupled)[0]:
            e = a_ptr[j]
            r = int(a_idx[e])
            if r < zero_rows and const_only[e] and coef[e] != 0.0 and not used[r]:
                used[r] = True
                eliminated.append(int(j))
                rows.append(r)
        self.E = np.asarray(eliminated, dtype=np.int64)
        self.R = np.asarray(rows, dtype=np.int64)
        self.D = coef[a_ptr[self.E]]  # in Clarabel's A_c (the maps' sign)
        keep_cols[:] = True
        keep_cols[self.E] = False
        self.K = np.nonzero(keep_cols)[0]
        keep_rows = np.ones(m, dtype=bool)
        keep_rows[self.R] = False
        self.O = np.nonzero(keep_rows)[0]
        self.zero_rows = zero_rows - len(self.R)
        pos_k = np.full(n, -1)
        pos_k[self.K] = np.arange(len(self.K))
        pos_o = np.full(m, -1)
        pos_o[self.O] = np.arange(len(self.O))
        self.y_cols = pos_k[maps.y_cols]
        # A' = A_OK: the entries of A's fixed pattern in kept rows and columns
        a_cols = np.repeat(np.arange(n), counts)
        self.A_keep = keep_rows[a_idx] & keep_cols[a_cols]
        # (the patterns of Clarabel's matrices are int32, which scipy keeps as they are when
        # a workspace builds them: int64 ones it scanned and converted every time)
        self.A_indices = pos_o[a_idx[self.A_keep]].astype(np.int32)
        self.A_indptr = np.concatenate([[0], np.cumsum(np.bincount(
            pos_k[a_cols[self.A_keep]], minlength=len(self.K)))]).astype(np.int32)
        # P' pattern: structural union of P_KK and M^T M (ones: no cancellation)
        ones = self._full_P(maps, np.ones(len(maps.P_indices)))
        A1 = sp.csc_matrix((np.ones(len(a_idx)), a_idx, a_ptr), shape=(m, n))
        M1 = A1[self.R][:, self.K]
        S = sp.triu(ones[self.K][:, self.K] + (M1.T @ M1).tocsc()).tocsc()
        S.sort_indices()
        self.P_indices = S.indices.astype(np.int32)
        self.P_indptr = S.indptr.astype(np.int32)
        self._P_keys = np.repeat(np.arange(len(self.K)), np.diff(S.indptr)) * len(self.K) \
            + S.indices
        self._plan(maps, pos_k, a_cols)

    def _plan(self, maps: CompiledMaps, pos_k: np.ndarray, a_cols: np.ndarray) -> None:
        """Index plans of :meth:`matrices` (structural: the patterns never change)."""
        nk, a_idx = len(self.K), maps.A_indices
        p_cols = np.repeat(np.arange(maps.n_var), np.diff(maps.P_indptr))
        p_rows = maps.P_indices
        # diag(P_EE): where each eliminated column's diagonal entry sits in P's data (or -1)
        diag = np.full(maps.n_var, -1, dtype=np.int64)
        on_diag = np.nonzero(p_rows == p_cols)[0]
        diag[p_cols[on_diag]] = on_diag
        self._pe_pos = diag[self.E]
        # P_KK (upper): kept entries of P's upper data, straight into P''s data
        kk = np.nonzero((pos_k[p_rows] >= 0) & (pos_k[p_cols] >= 0))[0]
        self._pkk_src = kk
        self._pkk_dst = np.searchsorted(self._P_keys, pos_k[p_cols[kk]] * nk
                                        + pos_k[p_rows[kk]])
        # M = -D^{-1} A_RK (CSR by eliminated row): A's entries in rows R, kept columns
        pos_r = np.full(maps.m, -1, dtype=np.int64)
        pos_r[self.R] = np.arange(len(self.R))
        sel = np.nonzero((pos_r[a_idx] >= 0) & (pos_k[a_cols] >= 0))[0]
        e_of, k_of = pos_r[a_idx[sel]], pos_k[a_cols[sel]]
        order = np.lexsort((k_of, e_of))
        self._m_src, self._m_row = sel[order], e_of[order]
        self._m_indices = k_of[order].astype(np.int64)
        self._m_indptr = np.concatenate([[0], np.cumsum(np.bincount(
            self._m_row, minlength=len(self.E)))]).astype(np.int64)
        # M^T diag(pe) M (upper): every pair a <= b of entries in one row of M, row by
        # row (rows of one length at a time, then back in row order)
        counts = np.diff(self._m_indptr)
        rows, first, second = [np.zeros(0, np.int64)], [np.zeros(0, np.int64)], \
            [np.zeros(0, np.int64)]
        for c in np.unique(counts[counts > 0]):
            es = np.nonzero(counts == c)[0]
            i, j = np.triu_indices(c)
            lo = self._m_indptr[es][:, None]
            rows.append(np.repeat(es, len(i)))
            first.append((lo + i).ravel())
            second.append((lo + j).ravel())
        rows, first, second = (np.concatenate(v) for v in (rows, first, second))
        order = np.lexsort((second, first, rows))
        self._pair_a = first[order].astype(np.int64)
        self._pair_b = second[order].astype(np.int64)
        ka, kb = self._m_indices[self._pair_a], self._m_indices[self._pair_b]
        self._pair_dst = np.searchsorted(self._P_keys, np.maximum(ka, kb) * nk
                                         + np.minimum(ka, kb))

    @staticmethod
    def _full_P(maps: CompiledMaps, data: np.ndarray) -> sp.csc_matrix:
        """The symmetric ``P`` from the data of its upper triangle."""
        n = maps.n_var
        up = sp.csc_matrix((data, maps.P_indices, maps.P_indptr), shape=(n, n))
        return (up + sp.triu(up, k=1).T).tocsc()

    def matrices(self, maps: CompiledMaps, P_data: np.ndarray, A_data: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Data of ``P'`` (upper, fixed pattern) and ``A'``; the data of ``M`` (in its fixed
        CSR pattern, :meth:`m_matrix` makes it a matrix) and ``diag(P_EE)``.

        Gathers and one weighted ``bincount`` on index plans made once per structure;
        :meth:`matrices_reference` is the same in sparse matrix algebra (the test's twin).
        """
        pe = np.where(self._pe_pos >= 0, P_data[self._pe_pos], 0.0)
        m_data = -A_data[self._m_src] / self.D[self._m_row]
        weights = pe[self._m_row[self._pair_a]] * m_data[self._pair_a] * m_data[self._pair_b]
        data = np.bincount(self._pair_dst, weights=weights, minlength=len(self._P_keys))
        data += np.bincount(self._pkk_dst, weights=P_data[self._pkk_src],
                            minlength=len(self._P_keys))
        return data, A_data[self.A_keep], m_data, pe

    def m_matrix(self, m_data: np.ndarray) -> sp.csr_matrix:
        """``M`` ``(n_E, n_K)`` from its data (:meth:`matrices`)."""
        return sp.csr_matrix((m_data, self._m_indices, self._m_indptr),
                             shape=(len(self.E), len(self.K)))

    def mt_dot(self, m_data: np.ndarray, w: np.ndarray) -> np.ndarray:
        """``M^T w`` for ``M``'s data (:meth:`matrices`) and ``w`` ``(n_E,)`` or
        ``(n_E, N)``: one weighted ``bincount`` (``np.add.at`` for several columns) on the
        fixed pattern. Building ``M`` and scipy's ``M.T @ w`` (a new transpose each call)
        made three matrices for a product of a few hundred entries in every workspace."""
        rows, cols, nk = self._m_row, self._m_indices, len(self.K)
        if w.ndim == 1:
            return np.bincount(cols, weights=m_data * w[rows], minlength=nk)
        out = np.zeros((nk, w.shape[1]))
        np.add.at(out, cols, m_data[:, None] * w[rows])
        return out

    def matrices_reference(self, maps: CompiledMaps, P_data: np.ndarray, A_data: np.ndarray
                           ) -> tuple[np.ndarray, np.ndarray, sp.csr_matrix, np.ndarray]:
        """:meth:`matrices` written as sparse matrix algebra (slower; for the tests), ``M`` as
        a matrix."""
        P = self._full_P(maps, P_data)
        A = sp.csc_matrix((A_data, maps.A_indices, maps.A_indptr), shape=(maps.m, maps.n_var))
        pe = P.diagonal()[self.E]
        M = sp.csr_matrix(-(sp.diags(1.0 / self.D) @ A[self.R][:, self.K]))
        red = sp.triu(P[self.K][:, self.K] + (M.T @ sp.diags(pe) @ M)).tocoo()
        nk = len(self.K)
        data = np.zeros(len(self._P_keys))
        pos = np.searchsorted(self._P_keys, red.col.astype(np.int64) * nk + red.row)
        np.add.at(data, pos, red.data)
        return data, A_data[self.A_keep], M, pe


class CvxpyWorkspace(_Workspace):
    """The teaching path of one step ``t``: the cvxpy problem, solved by Clarabel.

    The Parameters of the structure's :class:`CvxpyStep` are the interface: a step's
    numbers are written into the parameter vector exactly where cvxpy puts each
    Parameter's value, then :class:`CompiledMaps` turn it into Clarabel's data, from which
    the :class:`Reduction` eliminates cvxpy's auxiliary residual variables (exactly); one
    Clarabel solver per step is kept alive and updated.
    ``u = [q' (n_K); b' (m_O); m (n_E); q_E (n_E); d; extra]``, affine in the parameters
    while the matrices stay those of set-up (``linearization="plan"``); the objective
    constant ``d + extra + q_E^T m + 1/2 m^T diag(P_EE) m`` is formed per solve.
    """

    def __init__(self, step: CvxpyStep, values: list[BlockValues], q_lin: np.ndarray,
                 extra: float, slack_weight: float, slack_quadratic: float,
                 options: dict[str, Any]) -> None:
        self.step = step
        self.slack_weight, self.slack_quadratic = slack_weight, slack_quadratic
        maps = self.maps = step.compile(
            lambda: step.set_values(values, q_lin, slack_weight, slack_quadratic))
        red = self.reduction = maps.reduction
        # the (column, size) of each block's parameters, to write p directly
        self._c_slots, self._j_slots, self._q_slot = maps.c_cols, maps.j_cols, maps.q_col
        # the slack weights are absent when the step has no slacks
        self._w_slots = [(col, v) for col, v in
                         zip(maps.w_cols, (slack_weight, np.sqrt(slack_quadratic)), strict=True)
                         if col >= 0]
        p = self._parameters(values, q_lin)
        P, A, self._m_data, self._pe = red.matrices(maps, *maps.matrices(p))
        nk, no, ne = len(red.K), len(red.O), len(red.E)
        self._sizes = (nk, no, ne)
        u = self._reduced(p, extra)
        self.solver = clarabel.DefaultSolver(
            sp.csc_matrix((P, red.P_indices, red.P_indptr), shape=(nk, nk)), u[:nk],
            sp.csc_matrix((A, red.A_indices, red.A_indptr), shape=(no, nk)), u[nk:nk + no],
            self._cones(maps.cones, red.zero_rows), _clarabel_settings(options))
        self._base = (P, A)  # the matrices solve_vector assumes (restored after solve_full)
        self._dirty = False

    @staticmethod
    def _cones(cones: list, zero_rows: int) -> list:
        """cvxpy's cones with the zero cone shrunk by the eliminated rows."""
        rest = [c for c in cones if not isinstance(c, clarabel.ZeroConeT)]
        return ([clarabel.ZeroConeT(zero_rows)] if zero_rows else []) + rest

    def _parameters(self, values: list[BlockValues], q_lin: np.ndarray) -> np.ndarray:
        """cvxpy's parameter vector ``p``: every Parameter's value at its column
        (Fortran order), then the constant 1."""
        p = np.zeros(self.maps.param_size)
        for (col, size), jslots, val in zip(self._c_slots, self._j_slots, values,
                                            strict=True):
            p[col:col + size] = val.c.ravel(order="F")
            if len(jslots) == 1 and val.J.shape[0] == 1:
                jc, js = jslots[0]
                p[jc:jc + js] = val.J[0].ravel(order="F")
            else:
                for a, (jc, js) in enumerate(jslots):
                    p[jc:jc + js] = val.J[:, a, :].ravel(order="F")
        p[self._q_slot:self._q_slot + len(q_lin)] = q_lin
        for col, value in self._w_slots:
            p[col] = value
        p[self.maps.constant_col] = 1.0
        return p

    def _reduced(self, p: np.ndarray, extra: float | np.ndarray) -> np.ndarray:
        """``u`` of parameter vector ``p`` (or ``u`` per column of ``p`` (param_size, N),
        then ``extra (N,)``: the same products, column by column)."""
        red, m_data, pe = self.reduction, self._m_data, self._pe
        q, b, d = self.maps.vectors(p)
        D, pe_ = (red.D, pe) if p.ndim == 1 else (red.D[:, None], pe[:, None])
        m = b[red.R] / D
        qE = q[red.E]
        qK = q[red.K] + red.mt_dot(m_data, pe_ * m + qE)
        tail = [[d], [extra]] if p.ndim == 1 else [d[None], np.asarray(extra)[None]]
        return np.concatenate([qK, b[red.O], m, qE, *tail])

    def vector(self, values: list[BlockValues], q_lin: np.ndarray, extra: float
               ) -> np.ndarray:
        """The reduced vectors of the step (see the class docstring)."""
        return self._reduced(self._parameters(values, q_lin), extra)

    def vectors(self, points: list[tuple[list[BlockValues], np.ndarray, float]]
                ) -> np.ndarray:
        """:meth:`vector` of every point, the sparse products done once for all."""
        p = np.column_stack([self._parameters(values, q_lin) for values, q_lin, _ in points])
        return self._reduced(p, np.array([extra for _, _, extra in points])).T

    def _constant(self, u: np.ndarray) -> float:
        nk, no, ne = self._sizes
        m, qE = u[nk + no:nk + no + ne], u[nk + no + ne:nk + no + 2 * ne]
        return float(u[-2] + u[-1] + qE @ m + 0.5 * m @ (self._pe * m))

    def solve_vector(self, u: np.ndarray) -> RawSolution:
        t0 = time.perf_counter()
        nk, no, _ = self._sizes
        mats = {}
        if self._dirty:
            mats, self._dirty = {"P": self._base[0], "A": self._base[1]}, False
        try:
            self.solver.update(q=u[:nk], b=u[nk:nk + no], **mats)
        except Exception as exc:  # noqa: BLE001
            return _failed(f"clarabel update raised {type(exc).__name__}: {exc}",
                           time.perf_counter() - t0)
        return _clarabel_solve(self.solver, self.reduction.y_cols, self._constant(u), t0)

    def solve_full(self, values: list[BlockValues], q_lin: np.ndarray, extra: float
                   ) -> RawSolution:
        p = self._parameters(values, q_lin)
        P, A, m_data, pe = self.reduction.matrices(self.maps, *self.maps.matrices(p))
        base = (self._m_data, self._pe)
        self._m_data, self._pe = m_data, pe
        u = self._reduced(p, extra)
        constant = self._constant(u)
        self._m_data, self._pe = base
        nk, no, _ = self._sizes
        t0 = time.perf_counter()
        self._dirty = True
        try:
            self.solver.update(P=P, q=u[:nk], A=A, b=u[nk:nk + no])
        except Exception as exc:  # noqa: BLE001
            return _failed(f"clarabel update raised {type(exc).__name__}: {exc}",
                           time.perf_counter() - t0)
        return _clarabel_solve(self.solver, self.reduction.y_cols, constant, t0)


#: largest constant (weight, target) in a student's extra_cost term
EXTRA_COST_SCALE_MAX = 1e10


def _finite_at_test_points(expr: cp.Expression, x: cp.Variable, t: int | None) -> None:
    """The term must be finite at ``x = 0`` and ``x = 1`` (catches ``/ 0.0`` and overflow)."""
    old = x.value
    try:
        for fill in (0.0, 1.0):
            x.value = np.full(x.shape, fill)
            with np.errstate(all="ignore"):
                v = expr.value
            if v is None or not np.all(np.isfinite(np.asarray(v, dtype=float))):
                raise ProblemDefinitionError(
                    f"the term is {v} at x = {fill:g}: not a finite number (a division by "
                    "zero, or an overflow).", term="extra_cost", time_step=t,
                    hint="check the weights and divisors you wrote into the term.")
    finally:
        x.value = old


def student_term(extra_cost, x: cp.Variable, t: int | None = None) -> cp.Expression:
    """Evaluate and check a student's cvxpy cost term ``extra_cost(x)``.

    The term must be a scalar, convex, DCP (and DPP) expression with finite constants
    that indexes ``x`` (shape ``(L, n)``) within its shape: the step minimises it.
    Anything else raises :class:`NonConvexTermError` (curvature, DCP) or
    :class:`ProblemDefinitionError` (bad index, NaN/inf) saying what was found and what to
    write instead; cvxpy's own errors are caught and explained the same way.
    """
    import cvxpy as cp
    hint = ("a cost that is minimised must be convex: write it as a weight >= 0 times "
            "cp.sum_squares(...), cp.norm1(...) or cp.sum(cp.pos(...)); products of variables "
            "(x[:, 0] * x[:, 1]), -cp.sum_squares(...) and cp.sqrt(...) are not convex.")
    L, n = x.shape
    try:
        expr = extra_cost(x)
    except cp.error.DCPError as exc:
        raise NonConvexTermError(f"cvxpy rejected the term: {exc}", term="extra_cost",
                                 time_step=t, hint=hint) from None
    except (IndexError, ValueError, TypeError) as exc:
        raise ProblemDefinitionError(
            f"the term could not be built on x of shape ({L}, {n}): "
            f"{type(exc).__name__}: {exc}", term="extra_cost", time_step=t,
            hint=f"x has one row per predicted step and n = {n} column(s) (x[:, 0]"
                 + (f" .. x[:, {n - 1}]" if n > 1 else "") + "); index within them and "
                 "use constants of matching shape.") from None
    except Exception as exc:  # noqa: BLE001 - the user's own code raised: name it, wrapped
        raise ProblemDefinitionError(
            f"your extra_cost raised {type(exc).__name__}: {exc}", term="extra_cost",
            time_step=t, hint="extra_cost(x) must return a cvxpy expression of x; test it "
            f"alone on x = cp.Variable(({L}, {n})).") from None
    if not isinstance(expr, cp.Expression):
        raise NonConvexTermError(
            f"the term returned {type(expr).__name__}, not a cvxpy expression.",
            term="extra_cost", time_step=t, hint="build it from the variable x with cvxpy atoms.")
    for const in expr.constants():
        value = np.asarray(const.value, dtype=float)
        if not np.all(np.isfinite(value)):
            raise ProblemDefinitionError(
                "the term contains a NaN or inf constant.", term="extra_cost", time_step=t,
                hint="check the weights and targets you wrote into the term.")
        if value.size and float(np.max(np.abs(value))) > EXTRA_COST_SCALE_MAX:
            raise ProblemDefinitionError(
                f"the term contains the constant {float(np.max(np.abs(value))):.3g}, beyond "
                f"{EXTRA_COST_SCALE_MAX:g}: it swamps the task's unit-scale cost in double "
                "precision and the solver cannot answer.", term="extra_cost", time_step=t,
                hint="use weights of the order of the task's (0.01 .. 1e3).")
    if expr.size == 1:
        _finite_at_test_points(expr, x, t)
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
    return cp.reshape(expr, (), order="C")
