"""A small nonlinear KOMO problem for the MPC tests: a 2D point that must stay above a curve.

``x_s = (a, y)``; the curve is ``y = c(a) = 0.8 - a^2``. Acceleration cost at every step, a
pull-to-curve cost ``xi (y - c(a))^2`` (the analogue of the pull-to-table cost), the
inequality ``c(a) - y <= 0`` at every step, final position and velocity equalities. The
straight line from ``(-1, 0.5)`` to ``(1, 0.5)`` cuts the curve, so the inequality is active
in the middle of the plan.
"""

from __future__ import annotations

import numpy as np

from acmpc_lib.komo import (
    KOMOProblem,
    PointFeature,
    acceleration,
    cost,
    equality,
    inequality,
    position,
    velocity,
)


def curve_gap(sign: float = 1.0, name: str = "curve_gap") -> PointFeature:
    """``sign * (y - c(a))`` with analytic Jacobian and Hessian."""

    def fun(q):
        return sign * (q[:, 1] - 0.8 + q[:, 0] ** 2)[:, None]

    def jac(q):
        return sign * np.stack([2.0 * q[:, 0], np.ones(len(q))], axis=1)[:, None, :]

    def hess(q):
        h = np.zeros((len(q), 1, 2, 2))
        h[:, 0, 0, 0] = 2.0 * sign
        return h

    return PointFeature(fun, jac, hess=hess, n=2, dim=1, name=name)


def curve_problem(T: int = 12, xi: float = 0.1) -> KOMOProblem:
    """The toy problem with ``T`` steps (k = 2, n = 2)."""
    steps = np.arange(T)
    prefix = np.array([[-1.0, 0.5], [-1.0, 0.5]])
    terms = [
        cost("acceleration", acceleration(2), steps),
        cost("pull_to_curve", curve_gap(), steps, weight=xi),
        inequality("above_curve", curve_gap(-1.0, "below_curve"), steps),
        equality("final_position", position(2), T - 1, target=np.array([1.0, 0.5])),
        equality("final_velocity", velocity(2), T - 1),
    ]
    return KOMOProblem(T, prefix, terms, name="curve")


def curve_guess(T: int = 12) -> np.ndarray:
    """An initial guess above the curve (a straight line in ``a``, lifted over the curve)."""
    a = np.linspace(-1.0, 1.0, T + 1)[1:]
    return np.stack([a, np.maximum(0.5, 0.9 - a ** 2)], axis=1)
