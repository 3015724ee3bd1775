"""Exercise checks of chapter 8 (stiffness along the plan, error gains).

* 8.1 :func:`check_cartesian_stiffness` - map a joint stiffness to the end-effector by hand,
  ``K_x = J^{-T} K_q J^{-1}`` [N/m].
* 8.2 :func:`check_soft_start` - pick a horizon ``H`` for which the controller, at step
  ``t = 5`` of the plan, has a direction of *negative* end-effector stiffness: a push along it
  is not pulled back (the controller re-plans around it instead).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from acmpc_lib.exercises import ExerciseFeedback, correct, handover, judged_by, not_yet
from acmpc_lib.exercises.answers import AnswerError, describe, parse_array

#: 8.2: the step at which the end-effector stiffness is inspected.
SOFT_START_STEP = 5


@handover
def check_cartesian_stiffness(K_x: np.ndarray, K_q: np.ndarray, J: np.ndarray
                              ) -> ExerciseFeedback:
    """8.1: is ``K_x`` the end-effector stiffness of the joint stiffness ``K_q`` at ``J``?"""
    ex = "8.1 Cartesian stiffness"
    try:
        K_q = parse_array(K_q, "K_q", (2, 2), unit=" [N m/rad]")
        J = parse_array(J, "J", (2, 2), unit=" [m/rad]")
        K_x = parse_array(K_x, "K_x", (2, 2), unit=" [N/m]")
    except AnswerError as err:
        return err.feedback(ex)
    if abs(np.linalg.det(J)) < 1e-9 * max(1.0, float(np.abs(J).max())) ** 2:
        return not_yet(ex, "J is singular (the arm is stretched or folded): no finite "
                       "Cartesian stiffness reproduces K_q there.",
                       "use the Jacobian of the chapter's pose.")
    Jinv = np.linalg.inv(J)
    expected = Jinv.T @ K_q @ Jinv
    if np.allclose(K_x, expected, rtol=1e-6, atol=1e-6 * np.abs(expected).max()):
        lam = np.linalg.eigvalsh(0.5 * (K_x + K_x.T))
        return correct(ex, f"the end-effector stiffness has eigenvalues {lam[0]:.0f} and "
                       f"{lam[1]:.0f} N/m (virtual work: J^T K_x J = K_q).")
    if np.allclose(K_x, K_q):
        return not_yet(ex, "K_x is still the joint stiffness K_q [N m/rad]: it acts on joint "
                       "angles, not on end-effector displacements [N/m].",
                       "map it through the kinematics: how does a small joint motion move "
                       "the end-effector, and what torque does an end-effector force make?")
    if np.allclose(K_x, Jinv @ K_q @ Jinv.T):
        return not_yet(ex, "the inverse Jacobians are on the wrong sides (J^-1 K_q J^-T).",
                       "write dp = J dq and ask which product turns dq back into a torque: "
                       "the transpose belongs to the force-to-torque map.")
    if np.allclose(K_x, J.T @ K_q @ J) or np.allclose(K_x, J @ K_q @ J.T):
        return not_yet(ex, "that maps the other way (it would take a Cartesian stiffness to "
                       "the joints).", "a displacement is dp = J dq and a force f makes the "
                       "torque J^T f; which K_x turns f = -K_x dp into the torque -K_q dq for "
                       "every dq?")
    return not_yet(ex, "K_x does not reproduce K_q through the kinematics.",
                   "virtual work: whatever K_x is, J^T K_x J must give back K_q.")


def judge_soft_start(point: Any = None, error: list | None = None) -> ExerciseFeedback:
    """8.2, the judgement (the grader runs it on the handed-over point, which it computes
    again from the controller's parameters, see :mod:`acmpc_lib.exercises.objects`):
    ``point`` is the stiffness point at ``t = 5``; ``error`` ``[message, hint]`` when the
    points had none."""
    ex = "8.2 soft start"
    if error is not None:
        return not_yet(ex, str(error[0]), str(error[1]))
    if getattr(point, "ellipse", None) is None:
        return not_yet(ex, f"no end-effector stiffness at t = {SOFT_START_STEP} in the points.",
                       f"compute the stiffness for steps that include t = {SOFT_START_STEP}.")
    lam = np.asarray(point.ellipse.eigenvalues, dtype=float)
    if not np.all(np.isfinite(lam)):
        return not_yet(ex, f"the stiffness at t = {SOFT_START_STEP} is not finite ({lam}): the "
                       "step QP behind it did not give a usable sensitivity.",
                       "check that the controller was set up with the chapter's plan and "
                       "cost-to-go.")
    if lam[0] < 0:
        return correct(ex, f"at t = {SOFT_START_STEP} the smallest end-effector stiffness is "
                       f"{lam[0]:.0f} N/m: a push along that direction is not resisted, the "
                       "controller lets the arm go and re-plans the rest of the motion.")
    return not_yet(ex, f"the smallest end-effector stiffness at t = {SOFT_START_STEP} is still "
                   f"{lam[0]:.0f} N/m > 0: the controller pulls back in every direction.",
                   "a longer horizon lets the step see the cost of the whole motion, not only "
                   "the cost-to-go's pull to the plan.")


@judged_by(judge_soft_start)
def check_soft_start(points: Sequence) -> dict:
    """8.2: do the stiffness points (from
    :func:`acmpc_lib.studies.stiffness.mpc_stiffness_along_plan` with the student's horizon)
    show a negative end-effector stiffness at ``t = 5``?

    In the kernel this picks the point at ``t = 5``; it travels by the parameters it was
    computed from (controller, arm, period) and :func:`judge_soft_start` decides."""
    if isinstance(points, (str, bytes)) or not isinstance(points, Sequence):
        return {"error": [f"points is {describe(points)}, not a list of stiffness points.",
                          "pass what mpc_stiffness_along_plan(...) returns."]}
    at = [p for p in points if getattr(p, "t", None) == SOFT_START_STEP]
    return {"point": at[0] if at else None}
