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
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from acmpc_lib.komo.problem import Evaluation, KOMOProblem


@dataclass(frozen=True)
class KKTResiduals:
    """Infinity-norm KKT residuals of ``(x, lambda, kappa)`` (see module docstring)."""

    stationarity: float
    primal: float
    dual: float
    complementarity: float

    @property
    def max(self) -> float:
        """The largest of the four residuals."""
        return max(self.stationarity, self.primal, self.dual, self.complementarity)

    def as_dict(self) -> dict[str, float]:
        return {"stationarity": self.stationarity, "primal": self.primal,
                "dual": self.dual, "complementarity": self.complementarity}


def kkt_residuals(problem: KOMOProblem, x: np.ndarray, lam: np.ndarray, kappa: np.ndarray,
                  evaluation: Evaluation | None = None) -> KKTResiduals:
    """KKT residuals of a candidate primal-dual point of ``problem``.

    ``x``: ``(T, n)``; ``lam``: ``(problem.num_ineq,)``; ``kappa``: ``(problem.num_eq,)``.
    """
    ev = problem.evaluate(x) if evaluation is None else evaluation
    lam = np.asarray(lam, dtype=float).reshape(problem.num_ineq)
    kappa = np.asarray(kappa, dtype=float).reshape(problem.num_eq)
    grad = ev.cost_gradient + ev.Jg.T @ lam + ev.Jh.T @ kappa
    return KKTResiduals(
        stationarity=float(np.max(np.abs(grad), initial=0.0)),
        primal=float(max(np.max(ev.g, initial=0.0), np.max(np.abs(ev.h), initial=0.0))),
        dual=float(np.max(-lam, initial=0.0)),
        complementarity=float(np.max(np.abs(lam * ev.g), initial=0.0)),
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
                "kkt": self.kkt.as_dict(), "mu": self.mu, "nu": self.nu,
                "solve_time_s": self.solve_time_s}
