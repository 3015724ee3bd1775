"""Sequential quadratic programming for KOMO problems, QPs solved by PIQP or Clarabel (thesis 4.2).

One iteration at the current ``(x, lambda, kappa)``:

1. Linearise every residual, inequality and equality (banded sparse Jacobians).
2. Solve the convex QP in the step ``dx`` (flattened ``(T n,)``)::

       min  ||r + Jr dx||^2 + 1/2 ||F dx||^2 + 1/2 delta ||dx||^2
       s.t. g + Jg dx <= 0,   h + Jh dx = 0

   The first term is Gauss-Newton on the sum of squares; ``F^T F`` is the stage-wise
   positive part of the multiplier-weighted curvature (:mod:`acmpc_lib.solvers.curvature`),
   which restores the second-order terms Gauss-Newton drops; ``delta`` is a small proximal
   (Levenberg) term that keeps the QP strictly convex. The QP's constraint duals are the
   new multiplier estimates.

   Clipping throws away *negative* curvature (e.g. ``lambda nabla^2 g`` of an obstacle
   constraint ``R^2 - ||x - c||^2 <= 0`` is negative definite), which makes the final
   convergence only linear. With ``hessian="auto"`` (default) we therefore first try the
   exact Lagrangian Hessian ``H = 2 Jr^T Jr + C + delta I``: if its banded Cholesky factor
   ``H = U^T U`` exists, the QP objective is the same quadratic model written as
   ``grad f^T dx + 1/2 ||U dx||^2`` (exact Newton-SQP, quadratic convergence). If ``H`` is
   indefinite, we add ``rho (||h + Jh dx||^2 + ||max(g_A, 0) + Jg_A dx||^2)`` over the
   equalities and the predicted active inequalities
   ``A = {lambda_i > 1e-8 max(lambda) or g_i >= 0}`` with
   ``rho = rho0 * 10^j``, ``j = 0..8``, until ``H + 2 rho (Jh^T Jh + Jg_A^T Jg_A)`` is positive
   definite: the penalty vanishes on the linearised active constraints, so the step and the
   multipliers are those of the exact model whenever the active set is right (the classic
   augmented-Lagrangian convexification). ``max(g_A, 0)`` rather than ``g_A``: an interior
   point leaves tiny multipliers on rows that are not active (``lambda_i ~ 1e-12`` at
   ``g_i = -0.1``), and ``g_A`` would pull the step towards making them active; its gradient
   ``2 rho Jg_A^T g_A`` then stays in the QP's linear term at ``dx = 0`` and SQP stalls at a
   point that is not stationary (the six-joint arm's task stopped at a scaled stationarity
   of 3e-7). The QP's answer is kept only if every inequality
   in ``A`` has a positive QP multiplier (the predicted active set was right); otherwise,
   and if no ``rho`` works, the QP is re-solved in the clipped form. ``"clipped"`` and
   ``"gauss-newton"`` force a form.
3. Globalise with a backtracking line search on the l1 merit function
   ``phi(x) = f(x) + sigma (sum max(g, 0) + sum |h|)``: accept the first
   ``alpha in {1, 1/2, 1/4, ...}`` with ``phi(x + alpha dx) <= phi(x) + 1e-4 alpha D``, where
   ``D = grad f^T dx - sigma (sum max(g,0) + sum |h|)`` bounds the directional derivative.
   ``sigma`` only grows: whenever it is below ``1.1 max|multipliers|`` it is set to twice that.
   Multipliers move with the step: ``lambda <- lambda + alpha (lambda_QP - lambda)``.

The QP has the same sparsity in every iteration (banded ``P``, the constraint Jacobians
``Jg`` and ``Jh``), so one solver is built on the first iteration of a solve and only its
data are ``update``d afterwards: PIQP's sparse proximal interior point by default
(``qp_solver="piqp"``, 2-3x faster than Clarabel on these QPs at the same accuracy), or
``clarabel.DefaultSolver`` (``qp_solver="clarabel"``), which also answers any QP PIQP
leaves unsolved (counted and warned: :class:`_Subproblems`). ``P`` is filled from the
banded Hessian storage and the Jacobians from the per-term blocks
(:class:`~acmpc_lib.komo.problem.BandedEvaluation`), no cvxpy problem and no
``scipy.sparse`` product in the loop. (cvxpy is only used by the infeasibility diagnosis.)
``lam0`` and ``kappa0`` warm-start the multipliers:
:func:`~acmpc_lib.solvers.hybrid.solve_al_sqp` starts SQP from the augmented Lagrangian's.
A QP with equalities only (a few rows) is solved exactly by a banded Cholesky factor and
its Schur complement instead (:func:`_equality_qp`).

The loop stops when all four scaled KKT residuals of
:func:`~acmpc_lib.solvers.plan.kkt_residuals` (:attr:`KKTResiduals.scaled`) are ``<= tol``.
An infeasible QP raises :class:`~acmpc_lib.errors.InfeasibleProblemError` naming the
constraint terms whose removal makes the linearised constraints feasible.
"""

from __future__ import annotations

import time
import warnings
from collections import defaultdict

import clarabel
import numpy as np
import piqp
import scipy.sparse as sp

from acmpc_lib.errors import (
    FallbackWarning,
    InfeasibleProblemError,
    ProblemDefinitionError,
    SolverError,
)
from acmpc_lib.komo import BandedEvaluation, Evaluation, KOMOProblem, TermKind
from acmpc_lib.solvers.banded import banded_solve, cholesky_upper_banded
from acmpc_lib.solvers.plan import Plan, kkt_residuals

COST, INEQ, EQ = TermKind.COST, TermKind.INEQ, TermKind.EQ

#: Clarabel settings for the QP subproblems: tight enough for KKT residuals of 1e-9.
CLARABEL_SETTINGS = {"tol_gap_abs": 1e-20, "tol_gap_rel": 1e-12, "tol_feas": 1e-12,
                     "tol_ktratio": 1e-10, "max_iter": 200}

#: cvxpy's statuses of an infeasible QP (cvxpy is imported only by the infeasibility
#: diagnosis below: the solver itself calls Clarabel directly)
_INFEASIBLE = {"infeasible", "infeasible_inaccurate"}


def initial_guess(problem: KOMOProblem, x0: np.ndarray | None) -> np.ndarray:
    """``x0`` checked as ``(T, n)``, or the last prefix row held for all ``T`` steps."""
    if x0 is None:
        return np.repeat(problem.prefix[-1:], problem.T, axis=0)
    return problem.check_trajectory(x0).copy()


def _violation_l1(ev: Evaluation | BandedEvaluation) -> float:
    return float(np.sum(np.maximum(ev.g, 0.0)) + np.sum(np.abs(ev.h)))


def _qp(ev: Evaluation, F: sp.csr_matrix | None, delta: float, rows_g=None, rows_h=None,
        feasibility_only: bool = False,
        U: tuple[sp.csr_matrix, np.ndarray] | None = None):
    """Build the QP subproblem; optional row subsets of g/h (used by the diagnosis).

    With ``U = (U, q)`` the objective is ``q^T dx + 1/2 ||U dx||^2`` (exact Hessian form),
    else the Gauss-Newton form with the factor ``F``.
    """
    import cvxpy as cp

    N = ev.Jr.shape[1]
    dx = cp.Variable(N, name="dx")
    if feasibility_only:
        objective = cp.Minimize(cp.sum_squares(dx))
    elif U is not None:
        U, q = U
        objective = cp.Minimize(q @ dx + 0.5 * cp.sum_squares(U @ dx))
    else:
        obj = cp.sum_squares(ev.Jr @ dx + ev.r) + 0.5 * delta * cp.sum_squares(dx)
        if F is not None and F.shape[0]:
            obj = obj + 0.5 * cp.sum_squares(F @ dx)
        objective = cp.Minimize(obj)
    cons = []
    Jg, g = (ev.Jg, ev.g) if rows_g is None else (ev.Jg[rows_g], ev.g[rows_g])
    Jh, h = (ev.Jh, ev.h) if rows_h is None else (ev.Jh[rows_h], ev.h[rows_h])
    ineq = Jg @ dx + g <= 0 if len(g) else None
    eq = Jh @ dx + h == 0 if len(h) else None
    cons = [c for c in (ineq, eq) if c is not None]
    return cp.Problem(objective, cons), dx, ineq, eq


def _solve_cvxpy(prob) -> str:
    import cvxpy as cp

    try:
        prob.solve(solver=cp.CLARABEL, **CLARABEL_SETTINGS)
    except cp.error.SolverError:
        # Clarabel can stop on numerical trouble at very tight tolerances; retry with defaults.
        try:
            prob.solve(solver=cp.CLARABEL)
        except cp.error.SolverError as exc:
            raise SolverError(f"Clarabel failed on the QP subproblem ({exc}).",
                              hint="check the problem scaling (weights, targets).") from exc
    return prob.status


def linearisation_feasible(problem: KOMOProblem, ev: Evaluation) -> bool:
    """Whether the constraints linearised at ``ev`` have a common solution ``dx``.

    Checked by the feasibility QP ``min ||dx||^2`` subject to all linearised constraints
    (unit objective: the verdict does not depend on the cost's scaling). A solver that
    stalls on a feasible linearisation is badly scaled or stuck, not infeasible, and must
    not say "infeasible" (task (5.5) at ``xi = 1e6``).
    """
    if problem.num_ineq + problem.num_eq == 0:
        return True
    prob, *_ = _qp(ev, None, 0.0, feasibility_only=True)
    return _solve_cvxpy(prob) not in _INFEASIBLE


def scaling_note(problem: KOMOProblem) -> str:
    """One sentence on the spread of the cost weights ('' when they are within 1e3)."""
    weights = [(t.weight, t.name) for t in problem.terms
               if t.kind is TermKind.COST and t.weight > 0]
    if len(weights) < 2:
        return ""
    (w_hi, hi), (w_lo, lo) = max(weights), min(weights)
    if w_hi <= 1e3 * w_lo:
        return ""
    return (f" The problem is badly scaled: the cost term '{hi}' is weighted {w_hi / w_lo:.0e} "
            f"times '{lo}' ({w_hi:g} vs {w_lo:g}).")


def diagnose_infeasibility(problem: KOMOProblem, ev: Evaluation) -> InfeasibleProblemError:
    """An :class:`InfeasibleProblemError` naming the constraint terms that conflict.

    A term is named when dropping its rows makes the linearised constraints at ``ev``
    feasible. When all named terms act at one time step, that step is named too. Call it
    only when :func:`linearisation_feasible` is ``False``: on a feasible linearisation
    every term would be "named".
    """
    groups: dict[tuple[TermKind, str], list[int]] = defaultdict(list)
    times: dict[str, set[int]] = defaultdict(set)
    for kind in (TermKind.INEQ, TermKind.EQ):
        for b in problem.row_blocks(kind):
            groups[(kind, b.term)].extend(range(b.start, b.stop))
            times[b.term].add(b.t)
    all_g = np.arange(problem.num_ineq)
    all_h = np.arange(problem.num_eq)
    culprits = []
    for (kind, name), rows in groups.items():
        rg = np.setdiff1d(all_g, rows) if kind is TermKind.INEQ else all_g
        rh = np.setdiff1d(all_h, rows) if kind is TermKind.EQ else all_h
        prob, *_ = _qp(ev, None, 0.0, rg, rh, feasibility_only=True)
        if len(rg) + len(rh) == 0 or _solve_cvxpy(prob) not in _INFEASIBLE:
            culprits.append(name)
    if not culprits:
        culprits = [name for (_, name) in groups]
    steps = set().union(*(times[c] for c in culprits)) if culprits else set()
    t = next(iter(steps)) if len(steps) == 1 else None
    names = ", ".join(f"'{c}'" for c in culprits)
    linear = all(problem.term(c).feature.linear for c in culprits)
    what = "contradict each other" if linear else "contradict each other after linearisation"
    return InfeasibleProblemError(
        f"the constraints {names} {what}; no trajectory satisfies them all.",
        term=culprits[0] if len(culprits) == 1 else " + ".join(culprits), time_step=t,
        hint="remove or relax one of them (check targets and time steps; for a nonlinear "
             "constraint try another initial guess).")


class _BandedQP:
    """The SQP's QP with a fixed sparsity: the patterns of ``P`` and ``[Jg; Jh]``.

    ``P`` (upper triangle, CSC) holds every entry of the band ``(k+1) n - 1``; the constraint
    rows are ``[Jg; Jh]`` with the structural pattern of the problem. A subclass solves it
    with one persistent solver, built per :func:`solve_sqp` call (never shared between
    solves): :meth:`p_data` and :meth:`a_data` give the data in the order its matrices keep.
    """

    name = ""

    def __init__(self, problem: KOMOProblem) -> None:
        self.problem = problem
        N, u = problem.num_vars, problem.bandwidth
        k_idx, j_idx = np.nonzero(np.arange(u + 1)[:, None] >= u - np.arange(N)[None, :])
        order = np.lexsort((k_idx, j_idx))  # column-major, rows ascending inside a column
        self._p_flat = (k_idx * N + j_idx)[order]
        rows = j_idx[order] - (u - k_idx[order])
        self._P_pattern = (rows, np.searchsorted(j_idx[order], np.arange(N + 1)), (N, N))
        self._diag = np.nonzero(k_idx[order] == u)[0]  # the diagonal entries, by column
        # [Jg; Jh]: the CSR pattern of the problem (row and column of every entry)
        self.mg, self.mh = mg, mh = problem.num_ineq, problem.num_eq
        og, ig, pg = problem._csr[TermKind.INEQ]
        oh, ih, ph = problem._csr[TermKind.EQ]
        self._csr_indptr = np.concatenate([pg, ph[1:] + ig.size])
        self._csr_rows = np.repeat(np.arange(mg + mh), np.diff(self._csr_indptr))
        self._csr_cols = np.concatenate([ig, ih])
        self._csr_order = (og, oh)

    def _csc_rows(self, r0: int, r1: int) -> tuple[tuple, np.ndarray]:
        """Rows ``r0:r1`` of ``[Jg; Jh]`` in CSC: ``((indices, indptr, shape), positions)``,
        ``positions`` the CSR data index of each CSC entry (numpy only: scipy's conversions
        cost more than a QP solve here)."""
        lo, hi = self._csr_indptr[r0], self._csr_indptr[r1]
        rows, cols = self._csr_rows[lo:hi] - r0, self._csr_cols[lo:hi]
        order = np.lexsort((rows, cols))  # column-major, rows ascending inside a column
        N = self.problem.num_vars
        indptr = np.searchsorted(cols[order], np.arange(N + 1))
        return (rows[order], indptr, (r1 - r0, N)), lo + order

    @staticmethod
    def _matrix(pattern: tuple, data: np.ndarray) -> sp.csc_matrix:
        """A CSC matrix of ``pattern = (indices, indptr, shape)`` holding a copy of ``data``."""
        indices, indptr, shape = pattern
        return sp.csc_matrix((np.array(data, dtype=float), indices, indptr), shape=shape)

    def p_data(self, ab: np.ndarray, shift: float) -> np.ndarray:
        """CSC data of ``P`` from upper banded ``ab`` plus ``shift`` on the diagonal."""
        data = ab.ravel()[self._p_flat]
        data[self._diag] += shift
        return data

    def _csr_data(self, ev: BandedEvaluation) -> np.ndarray:
        """CSR data of ``[Jg; Jh]`` from the per-term blocks."""
        p = self.problem
        parts = []
        for kind, order in zip((TermKind.INEQ, TermKind.EQ), self._csr_order, strict=True):
            data = [J.ravel()[lay.mask] for lay, J in zip(p._layouts[kind], ev.blocks[kind],
                                                          strict=True)]
            if data:
                parts.append(np.concatenate(data)[order])
        return np.concatenate(parts) if parts else np.zeros(0)

    def a_data(self, ev: BandedEvaluation) -> np.ndarray:
        """The constraint data of ``[Jg; Jh]`` at ``ev``, in the order :meth:`solve` takes."""
        return self._csr_data(ev)[self._a_perm]

    def solve(self, P: np.ndarray, q: np.ndarray, A: np.ndarray, b: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, str]:
        """``min 1/2 dx^T P dx + q^T dx`` s.t. ``Jg dx <= b_g``, ``Jh dx = b_h``
        (``b = [b_g; b_h]``); returns ``(dx, z, status)`` with ``z = [lambda; kappa]`` the
        duals of the rows and ``status`` in Clarabel's words (``"Solved"``, ...)."""
        raise NotImplementedError


class _ClarabelQP(_BandedQP):
    """The SQP's QP solved by one persistent Clarabel solver (``A = [Jg; Jh]``, one CSC)."""

    name = "clarabel"

    def __init__(self, problem: KOMOProblem) -> None:
        super().__init__(problem)
        mg, mh = self.mg, self.mh
        self._A_pattern, self._a_perm = self._csc_rows(0, mg + mh)
        self.cones = [c for c in (clarabel.NonnegativeConeT(mg) if mg else None,
                                  clarabel.ZeroConeT(mh) if mh else None) if c is not None]
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        for key, value in CLARABEL_SETTINGS.items():
            setattr(settings, key, value)
        self.settings = settings
        self.solver = None

    def solve(self, P: np.ndarray, q: np.ndarray, A: np.ndarray, b: np.ndarray):
        if self.solver is None:
            self.solver = clarabel.DefaultSolver(self._matrix(self._P_pattern, P), q,
                                                 self._matrix(self._A_pattern, A), b,
                                                 self.cones, self.settings)
        else:
            self.solver.update(P=P, q=q, A=A, b=b)
        sol = self.solver.solve()
        return np.asarray(sol.x, float), np.asarray(sol.z, float), str(sol.status)


#: PIQP settings for the QP subproblems: the same accuracy as :data:`CLARABEL_SETTINGS`
PIQP_SETTINGS = {"eps_abs": 1e-12, "eps_rel": 1e-12, "eps_duality_gap_abs": 1e-12,
                 "eps_duality_gap_rel": 1e-12, "max_iter": 200}

#: PIQP's statuses in Clarabel's words (anything else is a failed solve)
_PIQP_STATUS = {"PIQP_SOLVED": "Solved", "PIQP_PRIMAL_INFEASIBLE": "PrimalInfeasible"}


class _PIQPQP(_BandedQP):
    """The SQP's QP solved by one persistent PIQP sparse solver (proximal interior point).

    PIQP takes the inequality rows ``G = Jg`` and the equality rows ``A = Jh`` as two
    matrices, so :meth:`a_data` returns the CSC data of ``Jg`` followed by that of ``Jh``.
    On task (5.5)'s QPs it took 0.6 ms against Clarabel's 1.3 ms at T = 50 and 1.5 against
    5 ms at T = 200 (same process, both at the tolerances above, the same answers to their
    KKT residuals of 1e-12).
    """

    name = "piqp"

    def __init__(self, problem: KOMOProblem) -> None:
        super().__init__(problem)
        mg, mh = self.mg, self.mh
        self._G_pattern, perm_g = self._csc_rows(0, mg)
        self._E_pattern, perm_e = self._csc_rows(mg, mg + mh)
        self._a_perm = np.concatenate([perm_g, perm_e])
        self._split = perm_g.size
        self._mats: list[sp.csc_matrix | None] = []
        self.solver = None

    def _own(self, pattern: tuple) -> sp.csc_matrix | None:
        """A CSC matrix of ``pattern``'s structure with its own data (``None`` if no rows)."""
        if pattern[2][0] == 0:
            return None
        return self._matrix(pattern, np.zeros(pattern[0].size))

    def solve(self, P: np.ndarray, q: np.ndarray, A: np.ndarray, b: np.ndarray):
        mg = self.mg
        if self.solver is None:
            # three matrices of fixed structure, refilled in place before every call
            # (PIQP copies them; building scipy matrices each time cost 13 % of a solve)
            self._mats = [self._own(self._P_pattern), self._own(self._G_pattern),
                          self._own(self._E_pattern)]
        Pm, G, E = self._mats
        Pm.data[:] = P
        if G is not None:
            G.data[:] = A[:self._split]
        if E is not None:
            E.data[:] = A[self._split:]
        h, be = (b[:mg] if G is not None else None), (b[mg:] if E is not None else None)
        if self.solver is None:
            self.solver = piqp.SparseSolver()
            self.solver.settings.verbose = False
            for key, value in PIQP_SETTINGS.items():
                setattr(self.solver.settings, key, value)
            self.solver.setup(Pm, q, E, be, G, None, h)
        else:
            self.solver.update(P=Pm, c=q, A=E, b=be, G=G, h_u=h)
        status = self.solver.solve()
        res = self.solver.result
        z = np.concatenate([np.asarray(res.z_u, float) if mg else np.zeros(0),
                            np.asarray(res.y, float) if self.mh else np.zeros(0)])
        name = status.name
        return np.asarray(res.x, float), z, _PIQP_STATUS.get(name, name)


#: the QP solvers of :func:`solve_sqp` (``qp_solver=``)
QP_SOLVERS = {"piqp": _PIQPQP, "clarabel": _ClarabelQP}


_QP_OK = {"Solved", "AlmostSolved"}
_QP_INFEASIBLE = {"PrimalInfeasible", "AlmostPrimalInfeasible"}


#: equality-only QPs with at most this many rows are solved by the banded Schur complement
MAX_SCHUR_ROWS = 64


def _equality_qp(ev: BandedEvaluation, H: np.ndarray, shift: float, q: np.ndarray):
    """``min q^T dx + 1/2 dx^T (H + shift I) dx  s.t.  Jh dx = -h`` by the banded Schur
    complement; ``None`` if ``H + shift I`` is not positive definite.

    ``dx = -P^-1 (q + Jh^T kappa)`` with ``(Jh P^-1 Jh^T) kappa = h - Jh P^-1 q``. Exact
    (no interior-point tolerance), so it stays accurate when ``P`` is ill-conditioned, as
    the 1D example is for long horizons (smallest eigenvalue ~ (pi/T)^4).
    """
    factor = cholesky_upper_banded(H, shift)
    if factor is None:
        return None
    Jh = ev.dense_jacobian(EQ)
    if not Jh.shape[0]:
        return -banded_solve(factor, q), np.zeros(0)
    Z = banded_solve(factor, np.column_stack([q, Jh.T]))
    S = Jh @ Z[:, 1:]
    try:
        kappa = np.linalg.solve(S, ev.h - Jh @ Z[:, 0])
    except np.linalg.LinAlgError:
        return None
    return -(Z[:, 0] + Z[:, 1:] @ kappa), kappa


class _Subproblems:
    """The QP subproblems of one :func:`solve_sqp` call: the chosen solver (one persistent
    instance) and Clarabel as the fallback, built when first needed.

    When the chosen solver ends a QP without a finite ``Solved`` answer, Clarabel solves the
    same QP; so it does when the chosen one calls a QP infeasible whose linearised
    constraints have a solution (:func:`_solve_step` checks). Each such QP is counted
    (``fallbacks``, ``info["qp_fallbacks"]`` of the plan) and the first one of a solve
    raises a :class:`~acmpc_lib.errors.FallbackWarning` (``kind="qp"``). An infeasibility
    verdict is passed on, to be confirmed or overruled.
    """

    def __init__(self, problem: KOMOProblem, name: str) -> None:
        if name not in QP_SOLVERS:
            raise ProblemDefinitionError(f"unknown QP solver '{name}' for the SQP subproblems.",
                                         term="qp_solver",
                                         hint=f"use one of {sorted(QP_SOLVERS)}.")
        self.problem = problem
        self.primary: _BandedQP = QP_SOLVERS[name](problem)
        self.backup: _ClarabelQP | None = None
        self.fallbacks = 0

    @property
    def can_fall_back(self) -> bool:
        """Whether another solver can answer (the chosen one is not Clarabel itself)."""
        return not isinstance(self.primary, _ClarabelQP)

    def solve(self, ev: BandedEvaluation, P: np.ndarray, q: np.ndarray, A: np.ndarray,
              it: int) -> tuple[np.ndarray, np.ndarray, str]:
        """``(dx, z, status)`` of the QP at ``ev`` (``A = primary.a_data(ev)``)."""
        dx, z, status = self.primary.solve(P, q, A, -np.concatenate([ev.g, ev.h]))
        usable = status in _QP_OK and np.all(np.isfinite(dx)) and np.all(np.isfinite(z))
        if usable or status in _QP_INFEASIBLE or not self.can_fall_back:
            return dx, z, status
        return self.fall_back(ev, P, q, it, status)

    def fall_back(self, ev: BandedEvaluation, P: np.ndarray, q: np.ndarray, it: int,
                  status: str) -> tuple[np.ndarray, np.ndarray, str]:
        """The same QP solved by Clarabel (counted; the first one of a solve warns)."""
        if self.backup is None:
            self.backup = _ClarabelQP(self.problem)
        self.fallbacks += 1
        if self.fallbacks == 1:
            warnings.warn(FallbackWarning(
                f"{self.primary.name} ended the QP subproblem of SQP iteration {it} with "
                f"status '{status}'; Clarabel solved it instead (counted in "
                "plan.info['qp_fallbacks']).", kind="qp", status=status), stacklevel=5)
        return self.backup.solve(P, q, self.backup.a_data(ev), -np.concatenate([ev.g, ev.h]))


def initial_multipliers(value: np.ndarray | None, size: int, name: str, *,
                        nonnegative: bool) -> np.ndarray:
    """``value`` checked as ``(size,)`` finite numbers (``>= 0`` if ``nonnegative``); zeros
    when ``None``."""
    if value is None:
        return np.zeros(size)
    out = np.array(value, dtype=float).ravel()
    if out.shape != (size,) or not np.all(np.isfinite(out)) or (
            nonnegative and np.any(out < 0)):
        what = "finite numbers >= 0" if nonnegative else "finite numbers"
        raise ProblemDefinitionError(
            f"{name} must be {size} {what} (one per row), got shape "
            f"{np.shape(value)}.", term=name,
            hint="pass the multipliers of a plan of the same problem (plan.lam, plan.kappa).")
    return out


def _solve_step(problem: KOMOProblem, qp: _Subproblems, ev: BandedEvaluation, P: np.ndarray,
                q: np.ndarray, A: np.ndarray, lam: np.ndarray, kappa: np.ndarray, it: int):
    """Solve one QP subproblem; returns ``(dx, lambda_QP, kappa_QP, status)``."""
    dx, z, status = qp.solve(ev, P, q, A, it)
    if status in _QP_INFEASIBLE:
        dense = problem.evaluate(ev.x)
        if not linearisation_feasible(problem, dense):
            raise diagnose_infeasibility(problem, dense)
        if qp.can_fall_back:
            dx, z, status = qp.fall_back(ev, P, q, it, status)
    if status in _QP_INFEASIBLE:
        raise SolverError(f"the QP subproblem of SQP iteration {it} ended with status "
                          f"'{status}' although its linearised constraints have a solution "
                          "(the QP is badly scaled)." + scaling_note(problem),
                          hint="try solve_al, another initial guess, or rescale the cost "
                               "weights.")
    if status not in _QP_OK or not (np.all(np.isfinite(dx)) and np.all(np.isfinite(z))):
        raise SolverError(f"the QP subproblem of SQP iteration {it} ended with status "
                          f"'{status}'.", hint="check the problem scaling; try solve_al.")
    mg = problem.num_ineq
    lam_qp = np.maximum(z[:mg], 0.0) if mg else lam
    kappa_qp = z[mg:] if problem.num_eq else kappa
    return dx, lam_qp, kappa_qp, status


def _hessian_model(problem: KOMOProblem, ev: BandedEvaluation, curvature: bool,
                   lam: np.ndarray, kappa: np.ndarray, delta: float, mode: str):
    """``(ab, q, name, A, pd)``: the QP's banded Hessian model, its linear term, its name,
    the mask of inequalities assumed active by the convexification (``None`` when none was)
    and whether ``ab`` is positive definite without the proximal term.
    """
    u = problem.bandwidth
    grad = ev.jt({COST: 2.0 * ev.r})
    gn = {COST: np.full(ev.r.size, 2.0)}
    if not curvature:
        H = ev.band(gn)
        return H, grad, "gauss-newton", None, cholesky_upper_banded(H, 0.0) is not None
    weights = {COST: 2.0 * ev.r, INEQ: lam, EQ: kappa}
    if mode == "auto":
        H = ev.band(gn, weights)
        if cholesky_upper_banded(H, 0.0) is not None:
            return H, grad, "exact", None, True
        active = (lam > 1e-8 * float(np.max(lam, initial=0.0))) | (ev.g >= 0)
        if active.any() or problem.num_eq:
            JtJ = ev.band({INEQ: active.astype(float), EQ: np.ones(ev.h.size)})
            ca = ev.jt({INEQ: np.where(active, np.maximum(ev.g, 0.0), 0.0), EQ: ev.h})
            rho0 = 1e-3 * (1.0 + float(np.max(np.abs(H[u]))))
            for j in range(9):
                rho = rho0 * 10.0**j
                Hr = H + 2.0 * rho * JtJ
                if cholesky_upper_banded(Hr, delta) is not None:
                    pd = cholesky_upper_banded(Hr, 0.0) is not None
                    return Hr, grad + 2.0 * rho * ca, f"exact+rho={rho:.1e}", active, pd
    return _clipped(problem, ev, weights), grad, "clipped", None, False


def _clipped(problem: KOMOProblem, ev: BandedEvaluation, weights) -> np.ndarray:
    """Gauss-Newton plus the stage-wise positive part of the curvature, banded."""
    C = ev.stage_curvature(weights)
    C = 0.5 * (C + C.transpose(0, 2, 1))
    evals, evecs = np.linalg.eigh(C)
    top = max(float(np.max(np.abs(evals), initial=0.0)), 1e-300)
    evals = np.where(evals > 1e-12 * top, evals, 0.0)
    Cp = np.matmul(evecs * evals[:, None, :], evecs.transpose(0, 2, 1))
    return ev.band({COST: np.full(ev.r.size, 2.0)}) + ev.stage_band(Cp)


def solve_sqp(problem: KOMOProblem, x0: np.ndarray | None = None, *, tol: float = 1e-9,
              max_iter: int = 100, delta: float = 1e-8, hessian: str = "auto",
              qp_solver: str = "piqp", lam0: np.ndarray | None = None,
              kappa0: np.ndarray | None = None, stall: int | None = None,
              strict: bool = True, verbose: bool = False) -> Plan:
    """Solve ``problem`` by SQP (see the module docstring) and return a :class:`Plan`.

    Parameters
    ----------
    problem: the KOMO problem (4.2).
    x0: ``(T, n)`` initial guess; default: the last prefix row held constant.
    tol: bound on every scaled KKT residual (stationarity, primal, dual, complementarity;
        :attr:`KKTResiduals.scaled`), in ``[1e-14, 1e-2]``.
    max_iter: maximal number of SQP iterations.
    delta: proximal (Levenberg) weight in the QP objective.
    hessian: ``"auto"`` (exact Lagrangian Hessian when positive definite, else clipped),
        ``"clipped"`` (Gauss-Newton + PSD-clipped curvature) or ``"gauss-newton"``.
    qp_solver: the solver of the QP subproblems, ``"piqp"`` (default: PIQP's sparse
        interior point, 2-3x faster than Clarabel on the band) or ``"clarabel"``; a QP the
        chosen one leaves unsolved goes to Clarabel (counted in ``info["qp_fallbacks"]``,
        with a :class:`~acmpc_lib.errors.FallbackWarning`).
    lam0, kappa0: initial multipliers, ``(num_ineq,)`` (``>= 0``) and ``(num_eq,)``,
        stacked like ``g`` and ``h`` (a warm start, e.g. from :func:`solve_al`); default 0.
    stall: stop early (not converged, ``info["stalled"] = True``) when the scaled KKT
        residual has not halved over the last ``stall`` iterations; ``None`` (default)
        runs to ``max_iter``. (A warm-started SQP converges fast or not at all.)
    strict: raise :class:`SolverError` when ``tol`` is not reached in ``max_iter``; with
        ``False`` return the last iterate with ``info["converged"] = False``.
    verbose: print one line per iteration.

    Raises
    ------
    InfeasibleProblemError: a QP subproblem is infeasible (conflicting terms are named).
    SolverError: a QP subproblem failed on both solvers, or the iteration did not
        converge (with ``strict``).
    """
    if not (np.isfinite(tol) and 1e-14 <= tol <= 1e-2):
        raise SolverError(f"tol={tol} is outside [1e-14, 1e-2].",
                          hint="the scaled KKT tolerance is relative: 1e-9 is a good value.")
    start = time.perf_counter()
    x = initial_guess(problem, x0)
    lam = initial_multipliers(lam0, problem.num_ineq, "lam0", nonnegative=True)
    kappa = initial_multipliers(kappa0, problem.num_eq, "kappa0", nonnegative=False)
    if hessian not in ("auto", "clipped", "gauss-newton"):
        raise SolverError(f"unknown hessian mode '{hessian}'.",
                          hint="use 'auto', 'clipped' or 'gauss-newton'.")
    use_curvature = hessian != "gauss-newton" and any(
        not t.feature.linear for t in problem.terms)
    qp = _Subproblems(problem, qp_solver)
    sigma = 1.0
    ev = problem.evaluate_banded(x)
    log: list[dict] = []
    converged = stalled = False
    it = 0
    for it in range(max_iter + 1):
        kkt = kkt_residuals(problem, x, lam, kappa, ev)
        entry = {"iter": it, "cost": ev.cost, **kkt.as_dict(), "scaled_max": kkt.scaled_max}
        log.append(entry)
        if verbose:
            print(f"sqp {it:3d} cost {ev.cost:.10e} kkt {kkt.max:.2e} "
                  f"scaled {kkt.scaled_max:.2e}")
        if kkt.scaled_max <= tol:
            converged = True
            break
        if it == max_iter:
            break
        if stall is not None and it >= stall and \
                kkt.scaled_max > 0.5 * log[it - stall]["scaled_max"]:
            stalled = True
            break
        H, q, model, active, pd = _hessian_model(problem, ev, use_curvature, lam, kappa,
                                                 delta, hessian)
        A = qp.primary.a_data(ev)
        # the proximal term only where the model needs it: on an ill-conditioned but
        # positive definite model (e.g. long horizons, smallest eigenvalue ~ (pi/T)^4) a
        # fixed delta would shorten every step in the slow modes and stall the iteration
        shift = 0.0 if pd else delta
        grad_f = q if active is None else ev.jt({COST: 2.0 * ev.r})
        exact = None
        if problem.num_ineq == 0 and problem.num_eq <= MAX_SCHUR_ROWS:
            exact = _equality_qp(ev, H, shift, q)
        if exact is not None:
            (dx, kappa_qp), lam_qp, status = exact, lam, "schur"
        else:
            dx, lam_qp, kappa_qp, status = _solve_step(
                problem, qp, ev, qp.primary.p_data(H, shift), q, A, lam, kappa, it)
        if active is not None and np.any(lam_qp[active] <= 1e-10 * np.max(lam_qp)):
            H = _clipped(problem, ev, {COST: 2.0 * ev.r, INEQ: lam, EQ: kappa})
            model = "clipped"
            dx, lam_qp, kappa_qp, status = _solve_step(
                problem, qp, ev, qp.primary.p_data(H, delta), grad_f, A, lam, kappa, it)
        dx = dx.reshape(x.shape)
        biggest = float(np.max(np.abs(np.concatenate([lam_qp, kappa_qp])), initial=0.0))
        if sigma < 1.1 * biggest:
            sigma = 2.0 * biggest
        viol = _violation_l1(ev)
        phi0 = ev.cost + sigma * viol
        D = float(grad_f @ dx.ravel()) - sigma * viol
        alpha = 1.0
        while True:  # the full step is evaluated with Jacobians: it is usually accepted
            trial = problem.evaluate_banded(x + alpha * dx, jacobians=alpha == 1.0,
                                            check=False)
            phi = trial.cost + sigma * _violation_l1(trial)
            if phi <= phi0 + 1e-4 * alpha * min(D, 0.0) + 1e-14 * (1.0 + abs(phi0)):
                break
            alpha *= 0.5
            if alpha < 1e-12:
                raise SolverError(f"the SQP line search failed at iteration {it}.",
                                  hint="try another initial guess or the AL solver.")
        x = x + alpha * dx
        lam = lam + alpha * (lam_qp - lam)
        kappa = kappa + alpha * (kappa_qp - kappa)
        ev = trial if trial.blocks is not None else problem.evaluate_banded(x, check=False)
        entry.update(alpha=alpha, sigma=sigma, qp_status=status, hessian=model,
                     step_inf=float(np.max(np.abs(dx))))
    if not converged:  # the loop's last residuals belong to (x, lam, kappa) when converged
        kkt = kkt_residuals(problem, x, lam, kappa, ev)
    if not converged and strict:
        how = (f"stalled after {it} iterations (no halving of the scaled KKT residual in "
               f"{stall})" if stalled else f"did not reach tol={tol:g} in {it} iterations")
        raise SolverError(f"SQP {how} (KKT residuals {kkt.as_dict()})." + scaling_note(problem),
                          hint="raise max_iter or stall, loosen tol, or try method='al'.")
    return Plan(problem=problem, x=x, lam=lam, kappa=kappa, cost=ev.cost, kkt=kkt,
                method="sqp", iterations=it, log=log, solve_time_s=time.perf_counter() - start,
                info={"converged": converged, "stalled": stalled, "sigma": sigma,
                      "qp_solver": qp_solver,
                      "qp_fallbacks": qp.fallbacks})
