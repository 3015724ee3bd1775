"""Sequential quadratic programming for KOMO problems, QPs in cvxpy + Clarabel (thesis 4.2).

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
   indefinite, we add ``rho (||h + Jh dx||^2 + ||g_A + Jg_A dx||^2)`` over the equalities and
   the predicted active inequalities
   ``A = {lambda_i > 1e-8 max(lambda) or g_i >= 0}`` with
   ``rho = rho0 * 10^j``, ``j = 0..8``, until ``H + 2 rho (Jh^T Jh + Jg_A^T Jg_A)`` is positive
   definite: the penalty vanishes on the linearised active constraints, so the step and the
   multipliers are those of the exact model whenever the active set is right (the classic
   augmented-Lagrangian convexification). The QP's answer is kept only if every inequality
   in ``A`` has a positive QP multiplier (the predicted active set was right); otherwise,
   and if no ``rho`` works, the QP is re-solved in the clipped form. ``"clipped"`` and
   ``"gauss-newton"`` force a form.
3. Globalise with a backtracking line search on the l1 merit function
   ``phi(x) = f(x) + sigma (sum max(g, 0) + sum |h|)``: accept the first
   ``alpha in {1, 1/2, 1/4, ...}`` with ``phi(x + alpha dx) <= phi(x) + 1e-4 alpha D``, where
   ``D = grad f^T dx - sigma (sum max(g,0) + sum |h|)`` bounds the directional derivative.
   ``sigma`` only grows: whenever it is below ``1.1 max|multipliers|`` it is set to twice that.
   Multipliers move with the step: ``lambda <- lambda + alpha (lambda_QP - lambda)``.

The loop stops when all four KKT residuals of :func:`~acmpc_lib.solvers.plan.kkt_residuals`
are ``<= tol``. An infeasible QP raises :class:`~acmpc_lib.errors.InfeasibleProblemError`
naming the constraint terms whose removal makes the linearised constraints feasible.
"""

from __future__ import annotations

import time
from collections import defaultdict

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from acmpc_lib.errors import InfeasibleProblemError, SolverError
from acmpc_lib.komo import Evaluation, KOMOProblem, TermKind
from acmpc_lib.solvers.banded import banded_cholesky, factor_matrix
from acmpc_lib.solvers.curvature import StageCurvature
from acmpc_lib.solvers.plan import Plan, kkt_residuals

#: Clarabel settings for the QP subproblems: tight enough for KKT residuals of 1e-9.
CLARABEL_SETTINGS = {"tol_gap_abs": 1e-12, "tol_gap_rel": 1e-12, "tol_feas": 1e-12,
                     "tol_ktratio": 1e-10, "max_iter": 200}

_INFEASIBLE = {cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE}
_SOLVED = {cp.OPTIMAL, cp.OPTIMAL_INACCURATE}


def initial_guess(problem: KOMOProblem, x0: np.ndarray | None) -> np.ndarray:
    """``x0`` checked as ``(T, n)``, or the last prefix row held for all ``T`` steps."""
    if x0 is None:
        return np.repeat(problem.prefix[-1:], problem.T, axis=0)
    return problem.check_trajectory(x0).copy()


def _violation_l1(ev: Evaluation) -> float:
    return float(np.sum(np.maximum(ev.g, 0.0)) + np.sum(np.abs(ev.h)))


def _qp(ev: Evaluation, F: sp.csr_matrix | None, delta: float, rows_g=None, rows_h=None,
        feasibility_only: bool = False,
        U: tuple[sp.csr_matrix, np.ndarray] | None = None):
    """Build the QP subproblem; optional row subsets of g/h (used by the diagnosis).

    With ``U = (U, q)`` the objective is ``q^T dx + 1/2 ||U dx||^2`` (exact Hessian form),
    else the Gauss-Newton form with the factor ``F``.
    """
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


def _solve_cvxpy(prob: cp.Problem) -> str:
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


def diagnose_infeasibility(problem: KOMOProblem, ev: Evaluation) -> InfeasibleProblemError:
    """An :class:`InfeasibleProblemError` naming the constraint terms that conflict.

    A term is named when dropping its rows makes the linearised constraints at ``ev``
    feasible. When all named terms act at one time step, that step is named too.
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


def _solve_step(problem: KOMOProblem, ev: Evaluation, F, delta: float, U, lam: np.ndarray,
                kappa: np.ndarray, it: int):
    """Solve one QP subproblem; returns ``(dx, lambda_QP, kappa_QP, status)``."""
    prob, dx_var, ineq, eq = _qp(ev, F, delta, U=U)
    status = _solve_cvxpy(prob)
    if status in _INFEASIBLE:
        raise diagnose_infeasibility(problem, ev)
    if status not in _SOLVED:
        raise SolverError(f"the QP subproblem of SQP iteration {it} ended with status "
                          f"'{status}'.", hint="check the problem scaling; try solve_al.")
    dx = np.asarray(dx_var.value)
    lam_qp = np.maximum(np.asarray(ineq.dual_value), 0.0) if ineq is not None else lam
    kappa_qp = np.asarray(eq.dual_value) if eq is not None else kappa
    return dx, lam_qp, kappa_qp, status


def _hessian_model(problem: KOMOProblem, ev: Evaluation, curvature: StageCurvature | None,
                   lam: np.ndarray, kappa: np.ndarray, delta: float, mode: str):
    """``(U, F, name, A)`` of the QP's quadratic model (see the module docstring).

    ``A`` is the boolean mask of inequalities assumed active by the convexification (or
    ``None`` when no assumption was made).
    """
    if curvature is None or curvature.empty:
        return None, None, "gauss-newton", None
    if mode == "auto":
        C = problem.curvature(ev.x, lam, kappa, cost_second_order=True)
        H = ev.gauss_newton_hessian() + C
        grad = ev.cost_gradient
        factor = banded_cholesky(H, delta)
        if factor is not None:
            return (factor_matrix(factor), grad), None, "exact", None
        active = (lam > 1e-8 * float(np.max(lam, initial=0.0))) | (ev.g >= 0)
        Ja = sp.vstack([ev.Jg[np.nonzero(active)[0]], ev.Jh]).tocsr()
        ca = np.concatenate([ev.g[active], ev.h])
        if Ja.shape[0]:
            JtJ = (Ja.T @ Ja).tocsr()
            rho0 = 1e-3 * (1.0 + float(np.max(np.abs(H.diagonal()))))
            for j in range(9):
                rho = rho0 * 10.0**j
                factor = banded_cholesky(H + 2.0 * rho * JtJ, delta)
                if factor is not None:
                    q = grad + 2.0 * rho * (Ja.T @ ca)
                    return (factor_matrix(factor), q), None, f"exact+rho={rho:.1e}", active
    return None, curvature.factor(ev.x, lam, kappa), "clipped", None


def solve_sqp(problem: KOMOProblem, x0: np.ndarray | None = None, *, tol: float = 1e-9,
              max_iter: int = 100, delta: float = 1e-8, hessian: str = "auto",
              strict: bool = True, verbose: bool = False) -> Plan:
    """Solve ``problem`` by SQP (see the module docstring) and return a :class:`Plan`.

    Parameters
    ----------
    problem: the KOMO problem (4.2).
    x0: ``(T, n)`` initial guess; default: the last prefix row held constant.
    tol: bound on every KKT residual (stationarity, primal, dual, complementarity).
    max_iter: maximal number of SQP iterations.
    delta: proximal (Levenberg) weight in the QP objective.
    hessian: ``"auto"`` (exact Lagrangian Hessian when positive definite, else clipped),
        ``"clipped"`` (Gauss-Newton + PSD-clipped curvature) or ``"gauss-newton"``.
    strict: raise :class:`SolverError` when ``tol`` is not reached in ``max_iter``; with
        ``False`` return the last iterate with ``info["converged"] = False``.
    verbose: print one line per iteration.

    Raises
    ------
    InfeasibleProblemError: a QP subproblem is infeasible (conflicting terms are named).
    SolverError: Clarabel failed or the iteration did not converge (with ``strict``).
    """
    start = time.perf_counter()
    x = initial_guess(problem, x0)
    lam = np.zeros(problem.num_ineq)
    kappa = np.zeros(problem.num_eq)
    if hessian not in ("auto", "clipped", "gauss-newton"):
        raise SolverError(f"unknown hessian mode '{hessian}'.",
                          hint="use 'auto', 'clipped' or 'gauss-newton'.")
    curvature = StageCurvature(problem) if hessian != "gauss-newton" else None
    sigma = 1.0
    ev = problem.evaluate(x)
    log: list[dict] = []
    converged = False
    it = 0
    for it in range(max_iter + 1):
        kkt = kkt_residuals(problem, x, lam, kappa, ev)
        entry = {"iter": it, "cost": ev.cost, **kkt.as_dict()}
        log.append(entry)
        if verbose:
            print(f"sqp {it:3d} cost {ev.cost:.10e} kkt {kkt.max:.2e}")
        if kkt.max <= tol:
            converged = True
            break
        if it == max_iter:
            break
        U, F, model, active = _hessian_model(problem, ev, curvature, lam, kappa, delta, hessian)
        dx, lam_qp, kappa_qp, status = _solve_step(problem, ev, F, delta, U, lam, kappa, it)
        if active is not None and np.any(lam_qp[active] <= 1e-10 * np.max(lam_qp)):
            F, model = curvature.factor(ev.x, lam, kappa), "clipped"
            dx, lam_qp, kappa_qp, status = _solve_step(problem, ev, F, delta, None, lam,
                                                       kappa, it)
        dx = dx.reshape(x.shape)
        biggest = float(np.max(np.abs(np.concatenate([lam_qp, kappa_qp])), initial=0.0))
        if sigma < 1.1 * biggest:
            sigma = 2.0 * biggest
        viol = _violation_l1(ev)
        phi0 = ev.cost + sigma * viol
        D = float(ev.cost_gradient @ dx.ravel()) - sigma * viol
        alpha = 1.0
        while True:
            trial = problem.evaluate(x + alpha * dx, jacobians=False)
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
        ev = problem.evaluate(x)
        entry.update(alpha=alpha, sigma=sigma, qp_status=status, hessian=model,
                     step_inf=float(np.max(np.abs(dx))))
    kkt = kkt_residuals(problem, x, lam, kappa, ev)
    if not converged and strict:
        raise SolverError(f"SQP did not reach tol={tol:g} in {max_iter} iterations "
                          f"(KKT residuals {kkt.as_dict()}).",
                          hint="raise max_iter, loosen tol, or try method='al'.")
    return Plan(problem=problem, x=x, lam=lam, kappa=kappa, cost=ev.cost, kkt=kkt,
                method="sqp", iterations=it, log=log, solve_time_s=time.perf_counter() - start,
                info={"converged": converged, "sigma": sigma})
