"""The result of an offline solve: the plan ``x*`` with all its multipliers (thesis 4.2).

:class:`Plan` is the typed object on the arrow "offline solve -> cost-to-go": it holds the
trajectory, the multiplier of every inequality (``lambda >= 0``) and every equality
(``kappa``) at every time step, the KKT residuals that certify it, and, for the augmented
Lagrangian solver, the final penalty parameters ``mu`` and ``nu`` that the fixed augmented
Lagrangian (5.2) reuses.

Conventions (the Lagrangian is ``L = f + lambda^T g + kappa^T h``):

* stationarity   ``|| grad f + Jg^T lambda + Jh^T kappa ||_inf``
* primal         ``max(max(g, 0), |h|)``
* dual           ``max(-lambda, 0)``
* complementarity ``max |lambda_i g_i|``

Convergence is judged on the *scaled* residuals (:attr:`KKTResiduals.scaled`), so that a
problem whose cost is 1e-10 is solved as accurately as one whose cost is 1 (issue 17.2):

* stationarity over the gradient scale ``S_d = max(||grad f||, ||Jg^T lambda||,
  ||Jh^T kappa||)`` (the magnitudes that must cancel), after subtracting the floating-point
  noise of its own computation ``8 eps (2 |Jr|^T (|r| + |Jr| 1 max(1, ||x||)) + |Jg|^T
  |lambda| + |Jh|^T |kappa|)`` (a residual below the resolution of the arithmetic counts
  as zero; without that allowance a 1e-10 cost could never be certified);
* primal violation in the constraints' own units (as written by the terms, unscaled);
* dual over ``max(||lambda||, eps)``; complementarity over ``max(|f|, eps)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from acmpc_lib.komo.problem import BandedEvaluation, Evaluation, KOMOProblem
from acmpc_lib.komo.terms import TermKind

_EPS = float(np.finfo(float).eps)


@dataclass(frozen=True)
class KKTResiduals:
    """Infinity-norm KKT residuals of ``(x, lambda, kappa)`` (see module docstring).

    The four residuals are absolute; ``gradient_scale`` (``S_d``), ``noise``,
    ``multiplier_scale`` and ``cost_scale`` turn them into the scaled residuals
    :attr:`scaled` on which the solvers decide convergence.
    """

    stationarity: float
    primal: float
    dual: float
    complementarity: float
    gradient_scale: float = 1.0
    noise: float = 0.0
    multiplier_scale: float = 1.0
    cost_scale: float = 1.0

    @property
    def max(self) -> float:
        """The largest of the four absolute residuals."""
        return max(self.stationarity, self.primal, self.dual, self.complementarity)

    @property
    def scaled(self) -> dict[str, float]:
        """The residuals relative to the problem's scale (module docstring)."""
        tiny = 1e-300
        return {"stationarity": max(self.stationarity - self.noise, 0.0)
                / max(self.gradient_scale, tiny),
                "primal": self.primal,
                "dual": self.dual / max(self.multiplier_scale, _EPS),
                "complementarity": self.complementarity / max(self.cost_scale, _EPS)}

    @property
    def scaled_max(self) -> float:
        """The largest scaled residual; a solve has converged when it is ``<= tol``."""
        return max(self.scaled.values())

    def as_dict(self) -> dict[str, float]:
        return {"stationarity": self.stationarity, "primal": self.primal,
                "dual": self.dual, "complementarity": self.complementarity}


def kkt_residuals(problem: KOMOProblem, x: np.ndarray, lam: np.ndarray, kappa: np.ndarray,
                  evaluation: Evaluation | BandedEvaluation | None = None) -> KKTResiduals:
    """KKT residuals of a candidate primal-dual point of ``problem``.

    ``x``: ``(T, n)``; ``lam``: ``(problem.num_ineq,)``; ``kappa``: ``(problem.num_eq,)``.
    ``evaluation``: a :class:`BandedEvaluation` with Jacobians at ``x`` to reuse (anything
    else is ignored and ``x`` evaluated afresh).
    """
    ev = evaluation
    if ev is None or not isinstance(ev, BandedEvaluation) or ev.blocks is None:
        ev = problem.evaluate_banded(x)
    lam = np.asarray(lam, dtype=float).reshape(problem.num_ineq)
    kappa = np.asarray(kappa, dtype=float).reshape(problem.num_eq)
    gf, gg, gh = ev.jt_parts([2.0 * ev.r, lam, kappa], [TermKind.COST, TermKind.INEQ,
                                                         TermKind.EQ])
    grad = gf + gg + gh
    xm = max(1.0, float(np.max(np.abs(ev.X), initial=0.0)))
    rows = [np.abs(J).sum(axis=2).ravel() for J in ev.blocks[TermKind.COST]]
    row_abs = np.concatenate(rows) if rows else np.zeros(0)
    noise = 8.0 * _EPS * float(np.max(
        ev.jt({TermKind.COST: 2.0 * (np.abs(ev.r) + xm * row_abs),
               TermKind.INEQ: np.abs(lam), TermKind.EQ: np.abs(kappa)}, absolute=True),
        initial=0.0))
    inf = (lambda v: float(np.max(np.abs(v), initial=0.0)))  # noqa: E731
    return KKTResiduals(
        stationarity=inf(grad),
        primal=float(max(np.max(ev.g, initial=0.0), np.max(np.abs(ev.h), initial=0.0))),
        dual=float(np.max(-lam, initial=0.0)),
        complementarity=inf(lam * ev.g),
        gradient_scale=max(inf(gf), inf(gg), inf(gh)),
        noise=noise,
        multiplier_scale=inf(lam),
        cost_scale=abs(ev.cost),
    )


@dataclass
class Plan:
    """A solved KOMO problem.

    Attributes
    ----------
    problem: the :class:`KOMOProblem` that was solved.
    x: ``(T, n)`` optimal trajectory ``x*``.
    lam: ``(num_ineq,)`` inequality multipliers (``>= 0``), stacked like ``g``.
    kappa: ``(num_eq,)`` equality multipliers, stacked like ``h``.
    cost: objective value at ``x``.
    kkt: :class:`KKTResiduals` at ``(x, lam, kappa)``.
    method: ``"sqp"`` or ``"al"`` (or another solver's name).
    iterations: outer iterations used.
    log: one dict per iteration (cost, residuals, step length, penalties...).
    mu, nu: final augmented-Lagrangian penalties (``None`` for SQP).
    solve_time_s: wall time of the solve [s].
    info: anything else a solver reports.
    """

    problem: KOMOProblem
    x: np.ndarray
    lam: np.ndarray
    kappa: np.ndarray
    cost: float
    kkt: KKTResiduals
    method: str
    iterations: int = 0
    log: list[dict[str, Any]] = field(default_factory=list)
    mu: float | None = None
    nu: float | None = None
    solve_time_s: float = 0.0
    info: dict[str, Any] = field(default_factory=dict)

    def multipliers(self, term: str) -> np.ndarray:
        """Multipliers of one term, ``(len(times), d)`` (inequality or equality)."""
        kind = self.problem.term(term).kind.value
        vec = self.lam if kind == "ineq" else self.kappa
        if kind == "cost":
            raise ValueError(f"term '{term}' is a cost term; it has no multiplier.")
        return self.problem.split(vec, kind)[term]

    def active_inequalities(self, tol: float = 1e-6) -> np.ndarray:
        """Boolean mask over the stacked ``g``: ``lambda > tol`` or ``g > -tol``."""
        g = self.problem.evaluate(self.x, jacobians=False).g
        return (self.lam > tol) | (g > -tol)

    def summary(self) -> dict[str, Any]:
        """Plain-dict summary (for printing and the CLI)."""
        return {"method": self.method, "cost": self.cost, "iterations": self.iterations,
                "kkt": self.kkt.as_dict(), "kkt_scaled": self.kkt.scaled,
                "converged": self.info.get("converged"), "mu": self.mu, "nu": self.nu,
                "solve_time_s": self.solve_time_s}
