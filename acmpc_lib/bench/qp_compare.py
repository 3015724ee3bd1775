"""One QP, many solvers: time, iterations and accuracy side by side (notebook 10).

The QP is a :class:`qpsolvers.Problem`::

    min 1/2 x^T P x + q^T x   s.t.  G x <= h,  A x = b,  lb <= x <= ub

(the MPC step's QP is handed over in this form). Each solver gets the matrices in the
format it prefers (sparse CSC for Clarabel, OSQP, PIQP; dense for DAQP and ProxQP), at the
tolerances listed in :data:`SOLVER_SETTINGS`. The reference is Clarabel called directly at
:data:`REFERENCE_TOLERANCE`: the step QPs are badly conditioned (the slacks carry almost
no curvature), so a 1e-9 duality gap can still leave ~1e-5 in ``x``. Every answer is
compared with the reference (``||x - x_ref||_inf``) and checked on its own by the KKT
residuals qpsolvers computes (primal residual, dual residual, duality gap).

Times are medians of repeated calls of the whole solve (conversion, set-up and
factorisation included: what one MPC step pays when the QP changes every step).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import clarabel
import numpy as np
import qpsolvers
import scipy.sparse as sp

from acmpc_lib.bench.timing import measure
from acmpc_lib.errors import ProblemDefinitionError, SolverError

#: qpsolvers names compared by default, in display order.
QP_SOLVERS = ("clarabel", "daqp", "osqp", "proxqp", "piqp")

#: Tight-ish settings per solver (OSQP is a first-order method: 1e-7 is already costly).
SOLVER_SETTINGS: dict[str, dict[str, float | bool | int]] = {
    "clarabel": {"tol_gap_abs": 1e-9, "tol_gap_rel": 1e-9, "tol_feas": 1e-9},
    "daqp": {},
    "osqp": {"eps_abs": 1e-7, "eps_rel": 1e-7, "polishing": True, "max_iter": 20000},
    "proxqp": {"eps_abs": 1e-9},
    "piqp": {"eps_abs": 1e-9, "eps_rel": 1e-9},
}

#: Clarabel tolerance of the reference solution every answer is compared with.
REFERENCE_TOLERANCE = 1e-12

_SPARSE = {"clarabel", "osqp", "piqp", "highs", "scs"}


@dataclass(frozen=True)
class QPSize:
    """Sizes and sparsity of a QP: variables, constraint rows, non-zeros of ``P`` and of the
    stacked constraint matrix ``[A; G]``, and their densities."""

    n: int
    m_eq: int
    m_ineq: int
    m_box: int
    nnz_P: int
    nnz_constraints: int

    @property
    def density_P(self) -> float:
        return self.nnz_P / max(self.n * self.n, 1)

    @property
    def density_constraints(self) -> float:
        return self.nnz_constraints / max(self.n * (self.m_eq + self.m_ineq), 1)


@dataclass(frozen=True)
class QPSolverRun:
    """One solver on one QP.

    Attributes
    ----------
    solver: qpsolvers name, or ``"clarabel_bare"`` for Clarabel called directly.
    found: the solver reported success.
    time_ms: median time of one solve [ms] on ``clock``.
    iterations: iterations the solver reports (``None`` when qpsolvers does not pass it on).
    x_error: ``||x - x_ref||_inf`` against the reference solution.
    primal_residual, dual_residual, duality_gap: KKT residuals of the answer.
    objective: ``1/2 x^T P x + q^T x``.
    """

    solver: str
    found: bool
    time_ms: float
    iterations: int | None
    x_error: float
    primal_residual: float
    dual_residual: float
    duality_gap: float
    objective: float


def as_qp_problem(qp) -> qpsolvers.Problem:
    """A :class:`qpsolvers.Problem` from anything with ``P, q, G, h, A, b`` (a ``StepQP``).

    A ``qpsolvers.Problem`` is returned unchanged; empty ``G`` or ``A`` become ``None``.
    """
    if isinstance(qp, qpsolvers.Problem):
        return qp
    try:
        P, q, G, h, A, b = (getattr(qp, name) for name in ("P", "q", "G", "h", "A", "b"))
    except AttributeError as exc:
        raise ProblemDefinitionError(
            f"{type(qp).__name__} is not a QP: {exc}.",
            hint="pass a qpsolvers.Problem or an object with P, q, G, h, A, b.") from None

    def rows(M, v):
        return (None, None) if M is None or M.shape[0] == 0 else (sp.csc_matrix(M), v)

    G, h = rows(G, h)
    A, b = rows(A, b)
    return qpsolvers.Problem(sp.csc_matrix(P), np.asarray(q, float), G, h, A, b)


def qp_size(problem: qpsolvers.Problem) -> QPSize:
    """Sizes and non-zero counts of ``problem``."""
    n = problem.P.shape[0]

    def nnz(M) -> int:
        if M is None:
            return 0
        return int(M.nnz) if sp.issparse(M) else int(np.count_nonzero(M))

    m_eq = 0 if problem.A is None else problem.A.shape[0]
    m_in = 0 if problem.G is None else problem.G.shape[0]
    m_box = sum(int(np.sum(np.isfinite(v))) for v in (problem.lb, problem.ub) if v is not None)
    return QPSize(n, m_eq, m_in, m_box, nnz(problem.P), nnz(problem.A) + nnz(problem.G))


def constraint_matrix(problem: qpsolvers.Problem) -> sp.csr_matrix:
    """``[A; G]`` stacked as a sparse matrix (for spy plots)."""
    blocks = [sp.csr_matrix(M) for M in (problem.A, problem.G) if M is not None]
    n = problem.P.shape[0]
    return sp.vstack(blocks).tocsr() if blocks else sp.csr_matrix((0, n))


def _as(problem: qpsolvers.Problem, sparse: bool) -> qpsolvers.Problem:
    def conv(M):
        if M is None:
            return None
        if sparse:
            return sp.csc_matrix(M)
        return M.toarray() if sp.issparse(M) else np.asarray(M, dtype=float)

    return qpsolvers.Problem(conv(problem.P), np.asarray(problem.q, float), conv(problem.G),
                             problem.h, conv(problem.A), problem.b, problem.lb, problem.ub)


def _clarabel_data(problem: qpsolvers.Problem):
    n = problem.P.shape[0]
    P = sp.triu(sp.csc_matrix(problem.P)).tocsc()
    rows, rhs, cones = [], [], []
    if problem.A is not None and problem.A.shape[0]:
        rows.append(sp.csc_matrix(problem.A))
        rhs.append(np.asarray(problem.b, float))
        cones.append(clarabel.ZeroConeT(problem.A.shape[0]))
    ineq_rows, ineq_rhs = [], []
    if problem.G is not None and problem.G.shape[0]:
        ineq_rows.append(sp.csc_matrix(problem.G))
        ineq_rhs.append(np.asarray(problem.h, float))
    eye = sp.eye(n, format="csc")
    for bound, sign in ((problem.lb, -1.0), (problem.ub, 1.0)):
        if bound is None:
            continue
        bound = np.asarray(bound, float)
        keep = np.nonzero(np.isfinite(bound))[0]
        if keep.size:
            ineq_rows.append(sign * eye[keep])
            ineq_rhs.append(sign * bound[keep])
    if ineq_rows:
        rows.extend(ineq_rows)
        rhs.append(np.concatenate(ineq_rhs))
        cones.append(clarabel.NonnegativeConeT(sum(r.shape[0] for r in ineq_rows)))
    A = sp.vstack(rows).tocsc() if rows else sp.csc_matrix((0, n))
    b = np.concatenate(rhs) if rhs else np.zeros(0)
    return P, np.asarray(problem.q, float), A, b, cones


def solve_clarabel_bare(problem: qpsolvers.Problem, *, tol: float = 1e-10
                        ) -> tuple[np.ndarray, int, str]:
    """Clarabel called directly (no modelling layer); returns ``(x, iterations, status)``."""
    P, q, A, b, cones = _clarabel_data(problem)
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = tol
    sol = clarabel.DefaultSolver(P, q, A, b, cones, settings).solve()
    status = str(sol.status)
    if "Solved" not in status:
        raise SolverError(f"Clarabel returned status {status} on the reference QP.",
                          hint="check the QP for infeasible constraints.")
    return np.asarray(sol.x, dtype=float), int(sol.iterations), status


def _iterations(solution: qpsolvers.Solution) -> int | None:
    info = solution.extras.get("info") if isinstance(solution.extras, dict) else None
    it = getattr(info, "iter", None)
    return None if it is None else int(it)


def _objective(problem: qpsolvers.Problem, x: np.ndarray) -> float:
    return float(0.5 * x @ (problem.P @ x) + np.asarray(problem.q) @ x)


def compare_qp_solvers(problem: Any, solvers: tuple[str, ...] = QP_SOLVERS, *,
                       repeats: int = 5, x_ref: np.ndarray | None = None,
                       clock: Literal["wall", "cpu"] = "cpu") -> list[QPSolverRun]:
    """Solve ``problem`` with Clarabel directly and with each of ``solvers`` via qpsolvers.

    ``x_ref`` defaults to Clarabel at :data:`REFERENCE_TOLERANCE` (not timed). ``clock``:
    the times are medians of ``repeats`` solves on this clock of
    :func:`~acmpc_lib.bench.timing.measure`; the default ``"cpu"`` keeps the solvers' order
    when other programs share the cores (a wall time then also holds the waits for a core).

    ``problem`` is a ``qpsolvers.Problem`` or a ``StepQP`` (see :func:`as_qp_problem`).

    Solvers that are not installed are skipped. Returns one :class:`QPSolverRun` each, the
    direct Clarabel call first (``"clarabel_bare"``).
    """
    problem = as_qp_problem(problem)
    if problem.P is None or problem.P.shape[0] == 0:
        raise ProblemDefinitionError("the QP has no variables.")
    tol = float(SOLVER_SETTINGS["clarabel"]["tol_gap_abs"])
    timing = measure(lambda: solve_clarabel_bare(problem, tol=tol), repeats=repeats, warmup=1,
                     clock=clock)
    x_bare, iters_bare, _ = timing.result
    if x_ref is None:
        x_ref = solve_clarabel_bare(problem, tol=REFERENCE_TOLERANCE)[0]
    x_ref = np.asarray(x_ref, dtype=float)
    sparse_pb = _as(problem, sparse=True)
    ref_solution = qpsolvers.solve_problem(sparse_pb, solver="clarabel",
                                           **SOLVER_SETTINGS["clarabel"])
    runs = [QPSolverRun("clarabel_bare", True, timing.median_ms, iters_bare,
                        float(np.max(np.abs(x_bare - x_ref))),
                        float(ref_solution.primal_residual()),
                        float(ref_solution.dual_residual()),
                        float(ref_solution.duality_gap()), _objective(problem, x_bare))]
    for name in solvers:
        if name not in qpsolvers.available_solvers:
            continue
        pb = sparse_pb if name in _SPARSE else _as(problem, sparse=False)
        opts = SOLVER_SETTINGS.get(name, {})
        t = measure(lambda pb=pb, name=name, opts=opts:
                    qpsolvers.solve_problem(pb, solver=name, **opts),
                    repeats=repeats, warmup=1, clock=clock)
        sol: qpsolvers.Solution = t.result
        found = bool(sol.found) and sol.x is not None
        x = sol.x if found else np.full_like(x_ref, np.nan)
        runs.append(QPSolverRun(
            name, found, t.median_ms, _iterations(sol),
            float(np.max(np.abs(x - x_ref))) if found else float("inf"),
            float(sol.primal_residual()) if found else float("inf"),
            float(sol.dual_residual()) if found else float("inf"),
            float(sol.duality_gap()) if found else float("inf"),
            _objective(problem, x) if found else float("nan")))
    return runs

