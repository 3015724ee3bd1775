"""Augmented Lagrangian solver in the style of KOMO (Toussaint 2014; thesis 3.1, 5.1 (5.2)).

For fixed multipliers ``lambda >= 0``, ``kappa`` and penalties ``mu``, ``nu`` the inner
problem minimises the augmented Lagrangian (no factor 1/2, like the cost)::

    A(x) = f(x) + sum_{i in I} (lambda_i g_i + mu g_i^2) + kappa^T h + nu h^T h,
    I = { i : lambda_i > 0  or  g_i(x) >= 0 },

which is the thesis's (5.2) summed over all time steps; it is continuously differentiable.

Inner loop (Newton/Gauss-Newton on the band): the Hessian model is
``2 Jr^T Jr + 2 mu Jg_I^T Jg_I + 2 nu Jh^T Jh + C + eps I`` with ``C`` the curvature of
``2 r^T nabla^2 r + lambda_hat^T nabla^2 g + kappa_hat^T nabla^2 h`` at the effective
multipliers ``lambda_hat = I (lambda + 2 mu g)``, ``kappa_hat = kappa + 2 nu h``. It is
factorised with a banded Cholesky (half-bandwidth ``(k+1) n - 1``); if that fails, ``C`` is
dropped (pure Gauss-Newton, always PSD) and ``eps`` grows tenfold until it succeeds. A
backtracking Armijo line search on ``A`` gives the step. The inner loop ends when
``||grad A||_inf <= inner_tol`` or no further decrease is possible in floating point.

Outer loop (the documented schedule):

* multipliers: ``lambda <- max(lambda + 2 mu g, 0)``, ``kappa <- kappa + 2 nu h``;
* penalties: ``mu`` (``nu``) is multiplied by ``growth`` when the inequality (equality)
  violation did not shrink below ``shrink`` times its value after the previous outer
  iteration, and is never raised above ``penalty_max``.

The solve stops when all four KKT residuals are ``<= tol``. The final ``mu``, ``nu`` are
returned in the :class:`~acmpc_lib.solvers.plan.Plan`: the fixed augmented Lagrangian of the
cost-to-go (5.2) reuses them.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from acmpc_lib.errors import InfeasibleProblemError, SolverError
from acmpc_lib.komo import Evaluation, KOMOProblem
from acmpc_lib.solvers.banded import (
    banded_solve,
    cholesky_upper_banded,
    gram_upper_banded,
    to_upper_banded,
)
from acmpc_lib.solvers.plan import Plan, kkt_residuals
from acmpc_lib.solvers.sqp import diagnose_infeasibility, initial_guess


@dataclass(frozen=True)
class ALState:
    """The fixed data of one inner problem: multipliers ``(m_g,)``, ``(m_h,)`` and penalties."""

    lam: np.ndarray
    kappa: np.ndarray
    mu: float
    nu: float

    def value(self, ev: Evaluation) -> float:
        """``A(x)`` at an evaluation."""
        active = (self.lam > 0) | (ev.g >= 0)
        g = ev.g[active]
        return float(ev.cost + self.lam[active] @ g + self.mu * g @ g
                     + self.kappa @ ev.h + self.nu * ev.h @ ev.h)

    def effective_multipliers(self, ev: Evaluation) -> tuple[np.ndarray, np.ndarray]:
        """``lambda_hat = I (lambda + 2 mu g)`` and ``kappa_hat = kappa + 2 nu h``."""
        active = (self.lam > 0) | (ev.g >= 0)
        lam_hat = np.where(active, self.lam + 2.0 * self.mu * ev.g, 0.0)
        return lam_hat, self.kappa + 2.0 * self.nu * ev.h

    def gradient(self, ev: Evaluation) -> np.ndarray:
        """``grad A`` flattened, ``(T n,)``."""
        lam_hat, kappa_hat = self.effective_multipliers(ev)
        return ev.cost_gradient + ev.Jg.T @ lam_hat + ev.Jh.T @ kappa_hat

    def gauss_newton(self, ev: Evaluation, u: int) -> np.ndarray:
        """``2 Jr^T Jr + 2 mu Jg_I^T Jg_I + 2 nu Jh^T Jh``, upper banded ``(u+1, T n)``."""
        active = (self.lam > 0) | (ev.g >= 0)
        w = np.concatenate([np.full(ev.r.size, 2.0), np.full(int(active.sum()), 2.0 * self.mu),
                            np.full(ev.h.size, 2.0 * self.nu)])
        J = sp.vstack([ev.Jr, ev.Jg[np.nonzero(active)[0]], ev.Jh]).tocsr()
        return gram_upper_banded(J, w, u)


def _newton_direction(problem: KOMOProblem, state: ALState, ev: Evaluation,
                      grad: np.ndarray, eps: float, use_curvature: bool):
    """Solve the banded Newton system; returns ``(dx, eps_used, curvature_used)``."""
    u = (problem.k + 1) * problem.n - 1
    H = state.gauss_newton(ev, u)
    scale = 1.0 + float(np.max(np.abs(H[u]), initial=0.0))
    if use_curvature:
        lam_hat, kappa_hat = state.effective_multipliers(ev)
        C = problem.curvature(ev.x, lam_hat, kappa_hat, cost_second_order=True)
        factor = cholesky_upper_banded(H + to_upper_banded(C, u), eps * scale)
        if factor is not None:
            d = -banded_solve(factor, grad)
            if grad @ d < 0:
                return d, eps, True
    shift = eps
    while shift < 1e6:
        factor = cholesky_upper_banded(H, shift * scale)
        if factor is not None:
            return -banded_solve(factor, grad), shift, False
        shift = max(10.0 * shift, 1e-12)
    raise SolverError("the Gauss-Newton system of the augmented Lagrangian is singular.",
                      hint="check the problem for NaN-producing features or huge weights.")


def _inner(problem: KOMOProblem, state: ALState, x: np.ndarray, inner_tol: float,
           max_inner: int, eps: float, curvature: bool) -> tuple[np.ndarray, Evaluation, int]:
    ev = problem.evaluate(x)
    steps = 0
    for steps in range(1, max_inner + 1):  # noqa: B007
        grad = state.gradient(ev)
        if np.max(np.abs(grad), initial=0.0) <= inner_tol:
            return x, ev, steps - 1
        d, _, _ = _newton_direction(problem, state, ev, grad, eps, curvature)
        d = d.reshape(x.shape)
        A0 = state.value(ev)
        slope = float(grad @ d.ravel())
        alpha = 1.0
        while True:
            trial = problem.evaluate(x + alpha * d, jacobians=False)
            A = state.value(trial)
            if A <= A0 + 1e-4 * alpha * slope:
                break
            alpha *= 0.5
            if alpha < 1e-10:
                return x, ev, steps  # no decrease left at floating-point resolution
        x_new = x + alpha * d
        if np.max(np.abs(x_new - x)) <= 1e-15 * (1.0 + np.max(np.abs(x))):
            return x_new, problem.evaluate(x_new), steps
        x, ev = x_new, problem.evaluate(x_new)
    return x, ev, steps


def solve_al(problem: KOMOProblem, x0: np.ndarray | None = None, *, tol: float = 1e-9,
             mu0: float = 1.0, nu0: float = 1.0, growth: float = 10.0, shrink: float = 0.25,
             penalty_max: float = 1e6, max_outer: int = 100, max_inner: int = 50,
             eps: float = 1e-12, curvature: bool = True, strict: bool = True,
             verbose: bool = False) -> Plan:
    """Solve ``problem`` with the KOMO-style augmented Lagrangian (module docstring).

    Parameters
    ----------
    problem: the KOMO problem (4.2).
    x0: ``(T, n)`` initial guess; default: the last prefix row held constant.
    tol: bound on every KKT residual.
    mu0, nu0: initial inequality / equality penalties.
    growth, shrink, penalty_max: the penalty schedule (module docstring).
    max_outer, max_inner: iteration limits of the multiplier loop and of each inner solve.
    eps: relative Levenberg damping of the Newton system (scaled by ``1 + max diag``).
    curvature: use second-order terms in the Newton matrix (falls back to Gauss-Newton).
    strict: raise :class:`SolverError` if ``tol`` is not reached; else return the last
        iterate with ``info["converged"] = False``.
    verbose: print one line per outer iteration.

    Returns a :class:`Plan` with ``method="al"`` and the final ``mu``, ``nu``.
    """
    if not (mu0 > 0 and nu0 > 0 and growth >= 1 and 0 < shrink <= 1):
        raise SolverError(f"bad penalty schedule mu0={mu0}, nu0={nu0}, growth={growth}, "
                          f"shrink={shrink}.",
                          hint="use mu0, nu0 > 0, growth >= 1 and 0 < shrink <= 1.")
    start = time.perf_counter()
    x = initial_guess(problem, x0)
    state = ALState(np.zeros(problem.num_ineq), np.zeros(problem.num_eq), float(mu0), float(nu0))
    ev = problem.evaluate(x)
    viol_g = float(np.max(ev.g, initial=0.0))
    viol_h = float(np.max(np.abs(ev.h), initial=0.0))
    log: list[dict] = []
    converged = False
    outer = 0
    for outer in range(1, max_outer + 1):
        inner_tol = 0.1 * tol
        x, ev, steps = _inner(problem, state, x, inner_tol, max_inner, eps, curvature)
        lam = np.maximum(state.lam + 2.0 * state.mu * ev.g, 0.0)
        kappa = state.kappa + 2.0 * state.nu * ev.h
        kkt = kkt_residuals(problem, x, lam, kappa, ev)
        log.append({"iter": outer, "inner_steps": steps, "cost": ev.cost, "mu": state.mu,
                    "nu": state.nu, **kkt.as_dict()})
        if verbose:
            print(f"al {outer:3d} inner {steps:2d} cost {ev.cost:.10e} kkt {kkt.max:.2e} "
                  f"mu {state.mu:.1e} nu {state.nu:.1e}")
        if kkt.max <= tol:
            state = ALState(lam, kappa, state.mu, state.nu)
            converged = True
            break
        new_g = float(np.max(ev.g, initial=0.0))
        new_h = float(np.max(np.abs(ev.h), initial=0.0))
        mu = state.mu * growth if new_g > shrink * viol_g else state.mu
        nu = state.nu * growth if new_h > shrink * viol_h else state.nu
        viol_g, viol_h = new_g, new_h
        state = ALState(lam, kappa, min(mu, penalty_max), min(nu, penalty_max))
        if (state.mu >= penalty_max or state.nu >= penalty_max) and outer > 10 \
                and kkt.primal > 1e3 * max(tol, 1e-6) and _stalled(log):
            raise _infeasible(problem, ev, kkt.primal)
    kkt = kkt_residuals(problem, x, state.lam, state.kappa, ev)
    if not converged and strict:
        if kkt.primal > 1e-4:
            raise _infeasible(problem, ev, kkt.primal)
        raise SolverError(f"the augmented Lagrangian did not reach tol={tol:g} in {max_outer} "
                          f"outer iterations (KKT residuals {kkt.as_dict()}).",
                          hint="raise max_outer, loosen tol, or try method='sqp'.")
    return Plan(problem=problem, x=x, lam=state.lam, kappa=state.kappa, cost=ev.cost, kkt=kkt,
                method="al", iterations=outer, log=log, mu=state.mu, nu=state.nu,
                solve_time_s=time.perf_counter() - start, info={"converged": converged})


def _stalled(log: list[dict], window: int = 5) -> bool:
    """The primal residual has not halved over the last ``window`` outer iterations."""
    if len(log) <= window:
        return False
    return log[-1]["primal"] > 0.5 * log[-1 - window]["primal"]


def _infeasible(problem: KOMOProblem, ev: Evaluation, primal: float) -> InfeasibleProblemError:
    """Name the conflicting terms via the linearised constraints, else a generic error."""
    err = diagnose_infeasibility(problem, ev)
    if err.term is not None:
        return err
    return InfeasibleProblemError(
        f"the augmented Lagrangian cannot reduce the constraint violation below {primal:.2e}.",
        hint="the constraints are probably contradictory; remove or relax one.")
