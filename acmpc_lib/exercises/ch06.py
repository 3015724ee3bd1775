"""Exercise checks of chapter 6 (forward shooting on the sliding task)."""

from __future__ import annotations

import numpy as np

from acmpc_lib.exercises import ExerciseFeedback, correct, handover, not_yet
from acmpc_lib.exercises.answers import AnswerError, parse_integer, parse_number, require_type
from acmpc_lib.studies.shooting_task import ShootingCurve, shoot_task
from acmpc_lib.tasks.sliding import TrajectoryResult

#: The perturbed start of both exercises [rad] (scenario 2's initial condition).
PERTURBED_START = (1.3, -0.26)

#: Horizon of Exercise 6.1 [steps].
TUBE_HORIZON = 2

#: Tube weight of Exercise 6.2.
TUBE_RHO = 1.0

#: "Close to the direct cost" in both exercises (relative).
REL_TOL = 0.01


def _excess(curve: ShootingCurve, i: int) -> float:
    """Relative excess of run ``i``, recomputed from its trajectory (not from ``cost``)."""
    cost = curve.direct.problem.cost(curve.sweep.results[i].x)
    return (cost - curve.direct.plan.cost) / curve.direct.plan.cost


@handover
def check_tube_term(curve: ShootingCurve) -> ExerciseFeedback:
    """Exercise 6.1: from the perturbed start, a tube weight that lets ``H = 2`` come within
    1 % of the direct optimum (from the same start).

    The cost is recomputed from the shot trajectory with the task's objective.
    """
    ex = "6.1 tube term"
    try:
        require_type(curve, "curve_6_1", ShootingCurve, "shoot_task(...)")
        parse_number(curve.rho, "rho_exercise", low=0.0,
                     why="a negative tube weight would reward leaving the plan.")
    except AnswerError as err:
        return err.feedback(ex)
    if not np.allclose(curve.start, PERTURBED_START, atol=1e-9):
        return not_yet(ex, f"the shooting starts at {curve.start}, not at the perturbed "
                       f"start {PERTURBED_START}.",
                       f"keep start={PERTURBED_START} in the call to shoot_task.")
    hits = np.nonzero(curve.Hs == TUBE_HORIZON)[0]
    if hits.size == 0:
        return not_yet(ex, f"the curve has no run with H = {TUBE_HORIZON}.",
                       f"shoot with Hs=[{TUBE_HORIZON}] (or a list containing it).")
    i = int(hits[0])
    rel = _excess(curve, i)
    if not curve.feasible()[i]:
        return not_yet(ex, f"the H = {TUBE_HORIZON} run violates a true constraint (table "
                       f"{curve.table_violation[i]:.1e} m, final {curve.final_violation[i]:.1e})"
                       ".", "change only rho; keep the default cost-to-go and linearization.")
    if abs(rel) > REL_TOL:
        return not_yet(
            ex, f"with rho = {curve.rho:g} the H = {TUBE_HORIZON} shooting costs "
            f"{100 * rel:.1f} % more than the direct optimum from the same start.",
            "the tube term rho ||x*_{t+H-1} - x_{t+H-1}||^2 pulls the end of a short horizon "
            "onto the *plan*, which started somewhere else. What happens if it pulls less, or "
            "not at all?")
    return correct(ex, f"With rho = {curve.rho:g} the H = {TUBE_HORIZON} shooting is within "
                   f"{100 * abs(rel):.2f} % of the direct optimum. With a short horizon the "
                   "tube acts on the very next configurations: it drags the arm back to the "
                   "plan's path within two steps (large accelerations), while the cost-to-go "
                   "alone already knows how to join the plan smoothly. For long horizons the "
                   "tube acts far ahead and barely matters.")


@handover
def check_smallest_horizon(H_choice: int, plan_result: TrajectoryResult, *,
                           direct: TrajectoryResult | None = None, rho: float = 1.0,
                           ) -> ExerciseFeedback:
    """Exercise 6.2: the smallest ``H`` whose shooting from the perturbed start (tube weight
    ``rho``) costs at most 1 % more than the direct optimum from that start.

    The check shoots ``H = 1 .. H_choice`` itself (cheap: short horizons are fast).
    """
    ex = "6.2 smallest horizon"
    try:
        H_choice = parse_integer(H_choice, "H_choice", low=1, high=50)
        rho = parse_number(rho, "rho")
        require_type(plan_result, "base", TrajectoryResult, "generate_trajectory(...)")
    except AnswerError as err:
        return err.feedback(ex)
    if rho != TUBE_RHO:
        return not_yet(ex, f"rho = {rho:g}: the exercise keeps the tube weight at {TUBE_RHO:g}; "
                       "changing it answers another question (that of exercise 6.1).",
                       f"keep rho={TUBE_RHO:g} in the call.")
    curve = shoot_task(plan_result, range(1, H_choice + 1), rho=rho, start=PERTURBED_START,
                       direct=direct)
    rel = np.array([_excess(curve, i) for i in range(len(curve.Hs))])
    ok = (np.abs(rel) <= REL_TOL) & curve.feasible()
    if not ok[-1]:
        return not_yet(ex, f"H = {H_choice} still costs {100 * rel[-1]:.2f} % more than the "
                       "direct optimum.",
                       "a longer horizon lets the step QP plan further before the tube and "
                       "the cost-to-go take over; shoot a few longer horizons and compare "
                       "their costs.")
    if np.any(ok[:-1]):
        first = int(curve.Hs[np.nonzero(ok)[0][0]])
        return not_yet(ex, f"H = {H_choice} is within 1 %, but a shorter horizon already is "
                       f"(H = {first} gives {100 * rel[first - 1]:.2f} %).",
                       "the exercise asks for the smallest such H: every step of horizon "
                       "costs computation time online.")
    where = (f"({100 * rel[-1]:.2f} %; H = {H_choice - 1} gives {100 * rel[-2]:.2f} %)"
             if H_choice > 1 else f"({100 * rel[0]:.2f} %)")
    return correct(ex, f"H = {H_choice} is the smallest horizon within 1 % {where}. Each "
                   "extra step lets the QP spread the way back to the plan over more steps "
                   "before the tube pulls at x_{t+H-1}: the excess falls roughly "
                   "geometrically with H.")
