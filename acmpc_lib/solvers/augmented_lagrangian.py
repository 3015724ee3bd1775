"""Augmented Lagrangian solver in the style of KOMO (Toussaint 2014; thesis 3.1, 5.1 (5.2)).

For fixed multipliers ``lambda >= 0``, ``kappa`` and penalties ``mu``, ``nu`` the inner
problem minimises the augmented Lagrangian (no factor 1/2, like the cost)::

    A(x) = f(x) + sum_{i in I} (lambda_i g_i + mu g_i^2) + kappa^T h + nu h^T h,
    I = { i : lambda_i > 0  or  g_i(x) >= 0 },

which is the thesis's (5.2) summed over all time steps; it is continuously differentiable.
When the outer loop goes three iterations without halving its scaled KKT residual while
it is feasible to ``tol`` or its penalties stay the same, the inner problems switch to the
Powell-Hestenes-Rockafellar set ``I = { i : lambda_i + 2 mu g_i > 0 }``, with
``sum (max(lambda + 2 mu g, 0)^2 - lambda^2) / (4 mu)`` for the inequalities in ``A``:
weakly active inequalities (tiny ``lambda > 0`` with ``lambda + 2 mu g < 0``, the long
sliding contact of task (5.5) at T = 200) otherwise keep ``grad A`` away from ``grad L``
and cost one outer iteration per few percent of residual. At a KKT point both sets give
the same multipliers.

Inner loop (Newton on the band): the Hessian model is
``2 Jr^T Jr + 2 mu Jg_I^T Jg_I + 2 nu Jh^T Jh + C + eps I`` with ``C`` the curvature of
``2 r^T nabla^2 r + lambda_hat^T nabla^2 g + kappa_hat^T nabla^2 h`` at the effective
multipliers ``lambda_hat = I (lambda + 2 mu g)``, ``kappa_hat = kappa + 2 nu h``. Everything
is accumulated from dense per-term Jacobian blocks straight into upper banded storage
(:class:`~acmpc_lib.komo.problem.BandedEvaluation`, half-bandwidth ``(k+1) n - 1``) and
factorised with :func:`scipy.linalg.cholesky_banded`; no sparse matrix is built in the loop.
It is factorised undamped first (a fixed damping would exceed the smallest
eigenvalues of long-horizon problems, ~ (pi/T)^4, and stall their slow modes), then with
the relative damping ``eps``; if that fails, ``C`` is dropped (pure Gauss-Newton, always
PSD) and ``eps`` grows tenfold until it succeeds. A backtracking Armijo line search on
``A`` gives the step.
When the predicted decrease ``-grad A^T d`` is below the floating-point resolution of ``A``
itself (``1e-12 |A|``), function values cannot rank the trial points, so the full Newton
step is taken and kept only if it lowers ``||grad A||``: without this the inner loop stalls
at ``||grad A|| ~ sqrt(eps |A| mu)``, which is what made the iteration counts grow with
``T`` and the penalties. The inner loop ends when ``||grad A||`` is below ``omega`` times
the gradient scale plus the noise of its computation (see
:func:`~acmpc_lib.solvers.plan.kkt_residuals`).

Outer loop (the documented schedule):

* multipliers: ``lambda <- max(lambda + 2 mu g, 0)``, ``kappa <- kappa + 2 nu h``;
* penalties: ``mu`` (``nu``) is multiplied by ``growth`` when the inequality (equality)
  violation is above ``tol`` and did not shrink below ``shrink`` times its value after the
  previous outer iteration; it is never raised above ``penalty_max``. (Raising a penalty
  when the constraints already hold to ``tol`` only worsens the conditioning.)
* inner accuracy: ``omega = 1e-2`` for the first inner problem (its multipliers are zero
  anyway), then ``tol / 2`` (see ``_OMEGA_FACTOR``); the last phase also checks the
  Newton decrement (``_inner``).

The solve gives up early when three inner solves in a row run out of steps without halving
the scaled KKT residual while the penalties stay the same and the constraint violation (above
``tol``) does not halve either (see ``_hopeless``), or when eight outer iterations bring no
new best residual. A give-up with a large violation is reported as infeasible only when the
constraints linearised at the last iterate have no solution; otherwise it is a
:class:`SolverError` (non-convergence, with a note on the spread of the cost weights). It
stops when the scaled KKT residuals (:attr:`KKTResiduals.scaled`) are all ``<= tol``.
The final ``mu``, ``nu`` are returned in the :class:`~acmpc_lib.solvers.plan.Plan`: the
fixed augmented Lagrangian of the cost-to-go (5.2) reuses them.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from acmpc_lib.errors import InfeasibleProblemError, SolverError
from acmpc_lib.komo import BandedEvaluation, Evaluation, KOMOProblem, TermKind
from acmpc_lib.solvers.banded import banded_solve, cholesky_upper_banded
from acmpc_lib.solvers.plan import Plan, kkt_residuals
from acmpc_lib.solvers.sqp import (
    diagnose_infeasibility,
    initial_guess,
    initial_multipliers,
    linearisation_feasible,
    scaling_note,
)

COST, INEQ, EQ = TermKind.COST, TermKind.INEQ, TermKind.EQ
#: inner accuracy after the first outer iteration: omega <- max(tol / 2, factor * scaled KKT).
#: 0 (solve every later inner problem to tol / 2) keeps the penalty path, hence the final
#: mu, nu the cost-to-go reuses, those of the earlier exact-inner solver on task (5.5);
#: 0.1 saves a third of the Newton steps at T = 50 but ends with mu ten times larger.
_OMEGA_FACTOR = 0.0


@dataclass(frozen=True)
class ALState:
    """The fixed data of one inner problem: multipliers ``(m_g,)``, ``(m_h,)`` and penalties."""

    lam: np.ndarray
    kappa: np.ndarray
    mu: float
    nu: float
    form: str = "komo"

    def active(self, ev: BandedEvaluation) -> np.ndarray:
        """The set ``I``: ``lambda_i > 0 or g_i >= 0`` (KOMO) / ``lambda_i + 2 mu g_i > 0``."""
        if self.form == "phr":
            return self.lam + 2.0 * self.mu * ev.g > 0
        return (self.lam > 0) | (ev.g >= 0)

    def value(self, ev: BandedEvaluation) -> float:
        """``A(x)`` at an evaluation (module docstring)."""
        if self.form == "phr":
            p = np.maximum(self.lam + 2.0 * self.mu * ev.g, 0.0)
            ineq = (p @ p - self.lam @ self.lam) / (4.0 * self.mu)
        else:
            a = self.active(ev)
            g = ev.g[a]
            ineq = self.lam[a] @ g + self.mu * g @ g
        return float(ev.cost + ineq + self.kappa @ ev.h + self.nu * ev.h @ ev.h)

    def effective_multipliers(self, ev: BandedEvaluation) -> tuple[np.ndarray, np.ndarray]:
        """``lambda_hat = I (lambda + 2 mu g)`` and ``kappa_hat = kappa + 2 nu h``."""
        lam_hat = np.where(self.active(ev), self.lam + 2.0 * self.mu * ev.g, 0.0)
        return lam_hat, self.kappa + 2.0 * self.nu * ev.h

    def gradient(self, ev: BandedEvaluation) -> tuple[np.ndarray, float]:
        """``grad A`` flattened ``(T n,)`` and its scale ``max ||part||_inf`` of its parts."""
        lam_hat, kappa_hat = self.effective_multipliers(ev)
        parts = ev.jt_parts([2.0 * ev.r, lam_hat, kappa_hat], [COST, INEQ, EQ])
        return parts.sum(0), float(np.abs(parts).max())

    def hessian(self, ev: BandedEvaluation, curvature: bool) -> np.ndarray:
        """Upper banded Newton matrix (Gauss-Newton part, plus ``C`` with ``curvature``)."""
        w = {COST: np.full(ev.r.size, 2.0),
             INEQ: np.where(self.active(ev), 2.0 * self.mu, 0.0),
             EQ: np.full(ev.h.size, 2.0 * self.nu)}
        if not curvature:
            return ev.band(w)
        lam_hat, kappa_hat = self.effective_multipliers(ev)
        return ev.band(w, {COST: 2.0 * ev.r, INEQ: lam_hat, EQ: kappa_hat})


def _newton_direction(problem: KOMOProblem, state: ALState, ev: BandedEvaluation,
                      grad: np.ndarray, eps: float, use_curvature: bool):
    """Solve the banded Newton system; returns ``(dx, eps_used, curvature_used)``."""
    u = problem.bandwidth
    # no damping first: a fixed shift eps * (1 + max diag) exceeds the smallest eigenvalues
    # of long-horizon problems ((pi/T)^4) and would stall the slow modes
    if use_curvature:
        H = state.hessian(ev, True)
        scale = 1.0 + float(np.max(np.abs(H[u]), initial=0.0))
        for shift in (0.0, eps * scale):
            factor = cholesky_upper_banded(H, shift)
            if factor is not None:
                d = -banded_solve(factor, grad)
                if grad @ d < 0:
                    return d, shift / scale, True
    H = state.hessian(ev, False)
    scale = 1.0 + float(np.max(np.abs(H[u]), initial=0.0))
    factor = cholesky_upper_banded(H, 0.0)
    if factor is not None:
        d = -banded_solve(factor, grad)
        if grad @ d < 0:
            return d, 0.0, False
    shift = eps
    while shift < 1e6:
        factor = cholesky_upper_banded(H, shift * scale)
        if factor is not None:
            return -banded_solve(factor, grad), shift, False
        shift = max(10.0 * shift, 1e-12)
    raise SolverError("the Gauss-Newton system of the augmented Lagrangian is singular.",
                      hint="check the problem for NaN-producing features or huge weights.")


def _noise(ev: BandedEvaluation, state: ALState) -> float:
    """Floating-point noise of ``grad A`` (as in :func:`kkt_residuals`)."""
    lam_hat, kappa_hat = state.effective_multipliers(ev)
    return kkt_residuals(ev._problem, ev.x, lam_hat, kappa_hat, ev).noise


def _inner(problem: KOMOProblem, state: ALState, x: np.ndarray, omega: float,
           max_inner: int, eps: float, curvature: bool, newton_check: bool = False
           ) -> tuple[np.ndarray, BandedEvaluation, int]:
    """Minimise ``A`` from ``x`` until ``||grad A|| <= omega * scale + noise``.

    With ``newton_check`` the Newton decrement ``-grad A^T d`` must also be at most
    ``omega |A|``: on an ill-conditioned problem a gradient at its noise floor can still
    hide a large step in the slow modes (the 1D example at T = 3000).
    """
    ev = problem.evaluate_banded(x, check=False)
    grad, scale = state.gradient(ev)
    noise = _noise(ev, state)
    steps = 0
    for steps in range(1, max_inner + 1):  # noqa: B007
        gnorm = float(np.max(np.abs(grad), initial=0.0))
        small = gnorm <= omega * scale + noise
        if small and not newton_check:
            return x, ev, steps - 1
        d, _, _ = _newton_direction(problem, state, ev, grad, eps, curvature)
        d = d.reshape(x.shape)
        A0 = state.value(ev)
        slope = float(grad @ d.ravel())
        if small and -slope <= omega * max(abs(A0), 1e-300):
            return x, ev, steps - 1
        if -slope <= 1e-12 * max(abs(A0), 1e-300):
            # below the resolution of A: rank the steps by the gradient norm instead (full
            # step first, halved a few times: near a kink of max(., 0) it can overshoot)
            for alpha in 0.5 ** np.arange(6):
                trial = problem.evaluate_banded(x + alpha * d, check=False)
                g_new, s_new = state.gradient(trial)
                if np.max(np.abs(g_new), initial=0.0) < gnorm:
                    break
            else:
                return x, ev, steps  # no progress left at floating-point resolution
            x, ev, grad, scale = x + alpha * d, trial, g_new, s_new
            continue
        alpha = 1.0
        while True:  # the full step is tried with Jacobians: it is usually accepted
            trial = problem.evaluate_banded(x + alpha * d, jacobians=alpha == 1.0, check=False)
            if state.value(trial) <= A0 + 1e-4 * alpha * slope:
                break
            alpha *= 0.5
            if alpha < 1e-10:
                return x, ev, steps  # no decrease left at floating-point resolution
        x_new = x + alpha * d
        ev = trial if trial.blocks is not None else problem.evaluate_banded(x_new, check=False)
        if np.max(np.abs(x_new - x)) <= 1e-15 * (1.0 + np.max(np.abs(x))):
            return x_new, ev, steps
        x = x_new
        grad, scale = state.gradient(ev)
    return x, ev, steps


def solve_al(problem: KOMOProblem, x0: np.ndarray | None = None, *, tol: float = 1e-9,
             mu0: float = 1.0, nu0: float = 1.0, growth: float = 10.0, shrink: float = 0.25,
             penalty_max: float = 1e6, max_outer: int = 100, max_inner: int = 50,
             eps: float = 1e-12, curvature: bool = True, lam0: np.ndarray | None = None,
             kappa0: np.ndarray | None = None, strict: bool = True,
             verbose: bool = False) -> Plan:
    """Solve ``problem`` with the KOMO-style augmented Lagrangian (module docstring).

    Parameters
    ----------
    problem: the KOMO problem (4.2).
    x0: ``(T, n)`` initial guess; default: the last prefix row held constant.
    tol: bound on every scaled KKT residual (:attr:`KKTResiduals.scaled`), in
        ``[1e-14, 1e-2]``.
    mu0, nu0: initial inequality / equality penalties.
    growth, shrink, penalty_max: the penalty schedule (module docstring).
    max_outer, max_inner: iteration limits of the multiplier loop and of each inner solve.
    eps: relative Levenberg damping of the Newton system (scaled by ``1 + max diag``).
    curvature: use second-order terms in the Newton matrix (falls back to Gauss-Newton).
    lam0, kappa0: initial multipliers ``(num_ineq,)`` (``>= 0``) and ``(num_eq,)`` (a warm
        start, e.g. to continue an earlier solve with its ``mu``, ``nu``); default 0.
    strict: raise :class:`SolverError` if ``tol`` is not reached; else return the last
        iterate with ``info["converged"] = False``.
    verbose: print one line per outer iteration.

    Returns a :class:`Plan` with ``method="al"`` and the final ``mu``, ``nu``.
    """
    if not (mu0 > 0 and nu0 > 0 and growth >= 1 and 0 < shrink <= 1):
        raise SolverError(f"bad penalty schedule mu0={mu0}, nu0={nu0}, growth={growth}, "
                          f"shrink={shrink}.",
                          hint="use mu0, nu0 > 0, growth >= 1 and 0 < shrink <= 1.")
    if not (np.isfinite(tol) and 1e-14 <= tol <= 1e-2):
        raise SolverError(f"tol={tol} is outside [1e-14, 1e-2].",
                          hint="the scaled KKT tolerance is relative: 1e-9 is a good value.")
    start = time.perf_counter()
    x = initial_guess(problem, x0)
    state = ALState(initial_multipliers(lam0, problem.num_ineq, "lam0", nonnegative=True),
                    initial_multipliers(kappa0, problem.num_eq, "kappa0", nonnegative=False),
                    float(mu0), float(nu0))
    ev = problem.evaluate_banded(x, jacobians=False)
    viol_g = float(np.max(ev.g, initial=0.0))
    viol_h = float(np.max(np.abs(ev.h), initial=0.0))
    log: list[dict] = []
    converged = False
    outer = 0
    omega = max(0.5 * tol, 1e-2)
    final = False  # the last phase also checks the Newton decrement (see _inner)
    for outer in range(1, max_outer + 1):
        x, ev, steps = _inner(problem, state, x, omega, max_inner, eps, curvature, final)
        lam = np.maximum(state.lam + 2.0 * state.mu * ev.g, 0.0)
        kappa = state.kappa + 2.0 * state.nu * ev.h
        kkt = kkt_residuals(problem, x, lam, kappa, ev)
        log.append({"iter": outer, "inner_steps": steps, "cost": ev.cost, "mu": state.mu,
                    "nu": state.nu, "omega": omega, "form": state.form, **kkt.as_dict(),
                    "scaled_max": kkt.scaled_max})
        if verbose:
            print(f"al {outer:3d} inner {steps:2d} cost {ev.cost:.10e} kkt {kkt.max:.2e} "
                  f"scaled {kkt.scaled_max:.2e} mu {state.mu:.1e} nu {state.nu:.1e}")
        if kkt.scaled_max <= tol:
            if final or _decrement_small(problem, ALState(lam, kappa, state.mu, state.nu,
                                                          state.form), x,
                                         tol, eps, curvature):
                state = ALState(lam, kappa, state.mu, state.nu, state.form)
                converged = True
                break
            final = True
        if _hopeless(log, max_inner, tol) or _no_progress(log):
            break  # reported as not converged below (a SolverError with strict)
        omega = max(0.5 * tol, min(omega, _OMEGA_FACTOR * kkt.scaled_max))
        new_g = float(np.max(ev.g, initial=0.0))
        new_h = float(np.max(np.abs(ev.h), initial=0.0))
        mu = state.mu * growth if new_g > max(shrink * viol_g, tol) else state.mu
        nu = state.nu * growth if new_h > max(shrink * viol_h, tol) else state.nu
        viol_g, viol_h = new_g, new_h
        form = "phr" if state.form == "phr" or _weak_tail(log, tol) else "komo"
        state = ALState(lam, kappa, min(mu, penalty_max), min(nu, penalty_max), form)
        if (state.mu >= penalty_max or state.nu >= penalty_max) and outer > 10 \
                and kkt.primal > 1e3 * max(tol, 1e-6) and _stalled(log):
            raise _infeasible(problem, ev, kkt.primal, outer)
    kkt = kkt_residuals(problem, x, state.lam, state.kappa, ev)
    if not converged and strict:
        if kkt.primal > 1e-4:
            raise _infeasible(problem, ev, kkt.primal, outer)
        why = (f"stalled after {outer} outer iterations" if outer < max_outer
               else f"in {max_outer} outer iterations")
        raise SolverError(f"the augmented Lagrangian did not reach tol={tol:g} {why} "
                          f"(KKT residuals {kkt.as_dict()})." + scaling_note(problem),
                          hint="try another initial guess, raise max_inner/max_outer, loosen "
                               "tol, or try method='sqp'.")
    return Plan(problem=problem, x=x, lam=state.lam, kappa=state.kappa, cost=ev.cost, kkt=kkt,
                method="al", iterations=outer, log=log, mu=state.mu, nu=state.nu,
                solve_time_s=time.perf_counter() - start,
                info={"converged": converged,
                      "inner_steps": int(sum(e["inner_steps"] for e in log))})


def _decrement_small(problem: KOMOProblem, state: ALState, x: np.ndarray, tol: float,
                     eps: float, curvature: bool) -> bool:
    """The Newton decrement of ``A`` at ``x`` is at most ``tol |A|`` (relative)."""
    ev = problem.evaluate_banded(x, check=False)
    grad, _ = state.gradient(ev)
    d, _, _ = _newton_direction(problem, state, ev, grad, eps, curvature)
    return -float(grad @ d) <= tol * max(abs(state.value(ev)), 1e-300)


def _weak_tail(log: list[dict], tol: float, window: int = 3) -> bool:
    """The scaled residual did not halve over ``window`` outer iterations although the
    constraints already hold to ``tol`` or the penalties stayed the same: weakly active
    inequalities (``lambda > 0`` tiny, ``lambda + 2 mu g < 0``) whose KOMO-set rows pull
    ``grad A`` away from ``grad L``; the PHR set ends that tail."""
    if len(log) <= window:
        return False
    last = log[-window:]
    if last[-1]["scaled_max"] <= 0.5 * log[-1 - window]["scaled_max"]:
        return False
    same_penalties = all(e["mu"] == last[0]["mu"] and e["nu"] == last[0]["nu"] for e in last)
    return same_penalties or all(e["primal"] <= tol for e in last)


def _no_progress(log: list[dict], window: int = 8) -> bool:
    """The best scaled KKT residual of the last ``window`` outer iterations is no better
    than the best one before them (the iteration is going nowhere)."""
    if len(log) <= window:
        return False
    best_before = min(e["scaled_max"] for e in log[:-window])
    return min(e["scaled_max"] for e in log[-window:]) >= best_before


def _hopeless(log: list[dict], max_inner: int, tol: float, window: int = 3) -> bool:
    """The last ``window`` inner solves all ran out of steps and the outer iteration made
    no progress over them: the scaled KKT residual did not halve, the penalties were not
    raised and the constraint violation (while above ``tol``) did not halve either. The
    iteration is not converging (e.g. a start that winds the arm around a long horizon);
    stop instead of grinding through ``max_outer`` outer loops.

    An inner solve that runs out of steps is not by itself a sign of failure: a heavily
    weighted cost pulling onto an inequality (task (5.5) at ``xi = 1e6``, where the pull
    weight is as large as ``penalty_max``) makes the KOMO set ``I`` switch on and off along
    the contact at every Newton step, so the inner solves stop at ``max_inner`` while the
    outer loop still halves the violation each iteration and converges in ~35 of them.
    """
    if len(log) <= window:
        return False
    last, before = log[-window:], log[-1 - window]
    if not all(e["inner_steps"] >= max_inner for e in last):
        return False
    if last[-1]["scaled_max"] <= 0.5 * before["scaled_max"]:
        return False
    if any(e["mu"] != before["mu"] or e["nu"] != before["nu"] for e in last):
        return False  # the penalty schedule is still moving (bounded by penalty_max)
    return not (before["primal"] > tol and last[-1]["primal"] <= 0.5 * before["primal"])


def _stalled(log: list[dict], window: int = 5) -> bool:
    """The primal residual has not halved over the last ``window`` outer iterations."""
    if len(log) <= window:
        return False
    return log[-1]["primal"] > 0.5 * log[-1 - window]["primal"]


def _infeasible(problem: KOMOProblem, ev: Evaluation | BandedEvaluation, primal: float,
                outer: int) -> InfeasibleProblemError | SolverError:
    """Name the conflicting terms via the linearised constraints, else a generic error.

    When the constraints linearised at the last iterate do have a solution, nothing shows
    the problem to be infeasible (a heavily weighted cost can keep the iterate off the
    constraints for a while): that is reported as non-convergence, never as infeasibility.
    """
    dense = problem.evaluate(ev.x)
    if linearisation_feasible(problem, dense):
        return SolverError(
            f"the augmented Lagrangian did not converge within {outer} outer iterations "
            f"(constraint violation still {primal:.2e}); the constraints linearised at the "
            "last iterate have a solution: this is a convergence failure, nothing shows the "
            "constraints to contradict each other." + scaling_note(problem),
            hint="try another initial guess, raise max_inner/max_outer, try method='sqp', "
                 "or reduce the spread of the cost weights.")
    err = diagnose_infeasibility(problem, dense)
    if err.term is not None:
        return err
    return InfeasibleProblemError(
        f"the augmented Lagrangian cannot reduce the constraint violation below {primal:.2e}.",
        hint="the constraints are probably contradictory; remove or relax one.")
