"""Exercise checks of chapter 11 (ACMPC against nonlinear MPC: what the linearisation drops)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from acmpc_lib.exercises import ExerciseFeedback, correct, not_yet
from acmpc_lib.exercises.answers import AnswerError, call_student

#: Configurations [rad] at which 11.1 is checked: above, on and below the table (default arm).
CHECK_CONFIGURATIONS = np.array([[1.3, -0.26], [0.78, 0.2], [0.3, 0.9], [-0.4, 1.2],
                                 [0.05, 0.4]])


def _full_hessian(arm: Any, table_height: float, xi: float, q: np.ndarray,
                  h: float = 1e-6) -> np.ndarray:
    """Hessian of ``xi D_c(q)^2`` by central differences of its analytic gradient."""
    def grad(p: np.ndarray) -> np.ndarray:
        d = float(arm.table_distance(p, table_height))
        return 2.0 * xi * d * np.asarray(arm.table_distance_jacobian(p), float)

    H = np.empty((2, 2))
    for j in range(2):
        e = np.zeros(2)
        e[j] = h
        H[:, j] = (grad(q + e) - grad(q - e)) / (2 * h)
    return 0.5 * (H + H.T)


def check_dropped_curvature(dropped: Callable[[np.ndarray], np.ndarray | None], arm: Any,
                            table_height: float, xi: float) -> ExerciseFeedback:
    """Exercise 11.1: the part of the Hessian of ``xi D_c(q)^2`` that Gauss-Newton drops.

    ``dropped(q)`` returns a ``(2, 2)`` array for a configuration ``q (2,)`` [rad]. Checked
    against (finite-difference Hessian of the cost) minus (the Gauss-Newton part
    ``2 xi grad D_c grad D_c^T``) at :data:`CHECK_CONFIGURATIONS`.
    """
    ex = "11.1 the curvature Gauss-Newton drops"
    for q in CHECK_CONFIGURATIONS:
        try:
            got = call_student(dropped, (q.copy(),), call=f"dropped({q.tolist()})",
                               stub="dropped(q)", returns="a 2x2 numpy array",
                               default_hint="differentiate xi D_c(q)^2 twice: 2 xi (grad D "
                               "grad D^T + D_c Hess D_c); Gauss-Newton keeps the first part "
                               "only.")
        except AnswerError as err:
            return err.feedback(ex)
        got = np.asarray(got, float)
        if got.shape != (2, 2):
            return not_yet(ex, f"dropped(q) has shape {got.shape}.",
                           "return the 2x2 matrix (one row and column per joint).")
        g = np.asarray(arm.table_distance_jacobian(q), float)
        gn = 2.0 * xi * np.outer(g, g)
        want = _full_hessian(arm, table_height, xi, q) - gn
        scale = max(float(np.max(np.abs(want))), 1e-12)
        err = float(np.max(np.abs(got - want)))
        if err <= 1e-5 * scale + 1e-9:
            continue
        if np.allclose(got, gn, atol=1e-5 * scale):
            return not_yet(ex, f"at q = {q.tolist()} you return the Gauss-Newton part "
                           "2 xi grad D grad D^T.", "that is the part the QP keeps; the "
                           "exercise asks for the other one.")
        if np.allclose(2 * got, want, atol=1e-5 * scale):
            return not_yet(ex, f"at q = {q.tolist()} your matrix is half the dropped part.",
                           "the cost is xi D_c^2, its second derivative carries a factor 2.")
        if np.allclose(-got, want, atol=1e-5 * scale):
            return not_yet(ex, f"at q = {q.tolist()} your matrix has the wrong sign.",
                           "D_c is the signed distance (negative below the table).")
        return not_yet(ex, f"at q = {q.tolist()} your matrix is off by {err:.2e} (entries "
                       f"up to {scale:.2e}).", "use arm.table_distance(q, table_height) and "
                       "arm.table_distance_hessian(q).")
    return correct(ex, "2 xi D_c(q) grad^2 D_c(q) vanishes on the table (D_c = 0) and grows "
                   "with the distance: Gauss-Newton is exact during sliding and only "
                   "approximate in free flight, which is why ACMPC and NMPC agree to second "
                   "order in contact and to first order before it.")


def check_second_order_distance(predict: Callable[[np.ndarray, np.ndarray], float | None],
                                arm: Any, table_height: float,
                                pairs: Sequence[tuple[np.ndarray, np.ndarray]]
                                ) -> ExerciseFeedback:
    """Exercise 11.2: predict the true table distance at an ACMPC answer ``q`` from the
    linearisation point ``q_bar`` (second-order Taylor model).

    ``predict(q_bar, q)`` returns ``D_c(q)`` estimated from derivatives at ``q_bar`` [m].
    Solved when at every pair whose linear model is off by more than 1e-9 m the estimate
    removes at least 75 % of the linear model's error (the rest is third order).
    """
    ex = "11.2 the true distance of a linearised answer"
    if not pairs:
        return not_yet(ex, "no (q_bar, q) pairs given.", "pass the pairs built in the "
                       "notebook cell.")
    checked = 0
    for q_bar, q in pairs:
        q_bar, q = np.asarray(q_bar, float), np.asarray(q, float)
        try:
            got = call_student(predict, (q_bar.copy(), q.copy()), call="predict",
                               stub="predict", returns="one number (metres)",
                               default_hint="D_c(q_bar) + grad D_c(q_bar) d + 1/2 d^T Hess "
                               "D_c(q_bar) d with d = q - q_bar.")
        except AnswerError as err:
            return err.feedback(ex)
        true = float(arm.table_distance(q, table_height))
        d = q - q_bar
        lin = float(arm.table_distance(q_bar, table_height)
                    + np.asarray(arm.table_distance_jacobian(q_bar), float) @ d)
        if abs(true - lin) <= 1e-9:
            continue
        checked += 1
        err = abs(float(got) - true)
        if err > 0.25 * abs(true - lin):
            quad = float(d @ np.asarray(arm.table_distance_hessian(q_bar), float) @ d)
            full = lin + quad
            hint = ("the Taylor term is 1/2 d^T H d, not d^T H d." if
                    abs(float(got) - full) < 0.05 * abs(quad) else
                    "start from the linear model the QP used and add the curvature term.")
            return not_yet(ex, f"at |d| = {np.linalg.norm(d):.1e} rad your estimate is off "
                           f"by {err:.2e} m, the linear model by {abs(true - lin):.2e} m.", hint)
    if checked == 0:
        return not_yet(ex, "every pair is reproduced by the linear model already.",
                       "use pairs where ACMPC's answer differs from the plan.")
    return correct(ex, f"on {checked} answers the curvature term explains the gap between the "
                   "table ACMPC saw and the true one: it is second order in the distance from "
                   "the plan, so it matters after a push, not along the plan.")
