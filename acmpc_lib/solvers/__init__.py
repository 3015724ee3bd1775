"""Offline optimal control solvers returning a :class:`Plan` with multipliers (thesis 4.2).

* :func:`solve_sqp`: SQP; one PIQP (or Clarabel) QP of fixed banded structure, updated every
  iteration (no cvxpy in the loop), multipliers from the QP duals.
* :func:`solve_al`: KOMO-style augmented Lagrangian (banded Newton steps), also returns the
  final penalties ``mu``, ``nu`` that the fixed augmented Lagrangian (5.2) needs.
* :func:`solve_al_sqp`: the augmented Lagrangian's first outer iterations, then SQP from
  its iterate and multipliers (long horizons).
* :func:`solve`: pick one by name; ``method="auto"`` lets :func:`choose_method` pick.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from acmpc_lib.errors import ProblemDefinitionError
from acmpc_lib.komo import KOMOProblem
from acmpc_lib.solvers.augmented_lagrangian import solve_al
from acmpc_lib.solvers.hybrid import choose_method, solve_al_sqp
from acmpc_lib.solvers.plan import KKTResiduals, Plan, kkt_residuals
from acmpc_lib.solvers.sqp import solve_sqp

METHODS = {"sqp": solve_sqp, "al": solve_al, "al_sqp": solve_al_sqp}


def solve(problem: KOMOProblem, method: str = "sqp", x0: np.ndarray | None = None,
          **opts: Any) -> Plan:
    """Solve ``problem`` with ``method`` ``"sqp"``, ``"al"``, ``"al_sqp"`` or ``"auto"``
    (:func:`choose_method`); ``opts`` go to the solver."""
    if method == "auto":
        method = choose_method(problem)
    if method not in METHODS:
        raise ProblemDefinitionError(f"unknown solver method '{method}'.", term="method",
                                     hint=f"use one of {sorted(METHODS) + ['auto']}.")
    return METHODS[method](problem, x0, **opts)


def straight_line_guess(problem: KOMOProblem, target: np.ndarray) -> np.ndarray:
    """Linear interpolation from the last prefix row ``x_{-1}`` to ``target`` at ``T-1``.

    ``x_t = x_{-1} + (t+1)/T (target - x_{-1})``; returns ``(T, n)``.
    """
    target = np.asarray(target, dtype=float).ravel()
    if target.shape != (problem.n,) or not np.all(np.isfinite(target)):
        raise ProblemDefinitionError(
            f"the straight-line target must be {problem.n} finite numbers, got {target}.",
            term="straight_line_guess", hint="pass one configuration of size n.")
    start = problem.prefix[-1]
    s = (np.arange(problem.T) + 1.0) / problem.T
    return start + s[:, None] * (target - start)


__all__ = ["METHODS", "KKTResiduals", "Plan", "choose_method", "kkt_residuals", "solve",
           "solve_al", "solve_al_sqp", "solve_sqp", "straight_line_guess"]
