"""Exercise checks of chapter 3 (the 1D example, thesis 5.1).

* 3.1 :func:`check_end_eigenvalue` - predict the largest eigenvalue of ``V_{T-1}`` for ``nu``.
* 3.2 :func:`check_other_start` - shoot with ``H = 1`` from another start and meet that
  start's direct solution.
"""

from __future__ import annotations

import numpy as np

from acmpc_lib.exercises import ExerciseFeedback, correct, handover, not_yet
from acmpc_lib.exercises.answers import AnswerError, parse_integer, parse_number, require_type
from acmpc_lib.exercises.ch01 import task_switched_off
from acmpc_lib.komo import KOMOProblem
from acmpc_lib.mpc import ACMPC, MPCConfig
from acmpc_lib.mpc.cost_to_go import CostToGo, build_cost_to_go
from acmpc_lib.solvers import Plan, solve
from acmpc_lib.studies.shooting import forward_shoot
from acmpc_lib.tasks.oned import oned_problem

#: 3.1: penalties for which the prediction is checked (below 1 the penalty does not dominate
#: the acceleration cost; above 1e10 the recursion loses its digits).
NU_RANGE = (1.0, 1e10)
#: 3.1: relative tolerance of the prediction.
PREDICTION_TOL = 0.02
#: 3.2: the horizon of the exercise (the cost-to-go must do the work, not the horizon).
SHOOT_HORIZON = 1
#: 3.2: a start this close to the plan's start (0) is the nominal start.
MIN_START_OFFSET = 1e-3


def end_eigenvalue(nu: float, T: int = 50) -> float:
    """Largest eigenvalue of ``V_{T-1}`` of the penalised cost-to-go of the 1D example."""
    problem = oned_problem(T=T, k=2)
    ctg = build_cost_to_go(problem, solve(problem, "sqp"), mode="penalised", nu=nu)
    return float(np.linalg.eigvalsh(ctg.V[T - 1])[-1])


@handover
def check_end_eigenvalue(nu: float | None, prediction: float | None) -> ExerciseFeedback:
    """Exercise 3.1: predict the largest eigenvalue of ``V_{T-1}`` for a penalty ``nu``.

    Solved when ``prediction`` is within 2 % of the computed value. ``nu`` must lie in
    :data:`NU_RANGE`; both may be any real number type (numpy scalars included).
    """
    ex = "3.1 end eigenvalue"
    try:
        nu = parse_number(nu, "nu_ex", low=NU_RANGE[0], high=NU_RANGE[1],
                          why="Below 1 the penalty does not dominate the acceleration cost; "
                              "above 1e10 the recursion loses its digits.")
        if prediction is None:
            return not_yet(ex, "no prediction yet.",
                           "write down the window model at t = T-1 and eliminate x_{T-1}: "
                           "which penalty terms still act on the separator, and how much of "
                           "them survives the minimisation over x_{T-1}?")
        prediction = parse_number(prediction, "prediction")
    except AnswerError as err:
        return err.feedback(ex)
    actual = end_eigenvalue(nu)
    if prediction <= 0:
        return not_yet(ex, f"your prediction {prediction:g} is not positive, but V_{{T-1}} is "
                       "the curvature of a cost that the penalty makes steep.",
                       "a sum of squares has non-negative curvature; how steep does the "
                       "penalty make it?")
    rel = abs(prediction - actual) / actual
    if rel <= PREDICTION_TOL:
        return correct(ex, f"For nu = {nu:g} the largest eigenvalue of V_{{T-1}} is "
                       f"{actual:.6g} (your prediction {prediction:.6g}). Eliminating x_{{T-1}} "
                       "leaves about nu/2 on x_{T-2}: half of the two penalties nu(x_{T-1}-1)^2 "
                       "+ nu(x_{T-1}-x_{T-2})^2 survives the minimisation over x_{T-1}.")
    if abs(prediction - 2 * actual) / actual < 0.05:
        hint = ("you kept both final penalties at full strength. x_{T-1} is still free at this "
                "step: where does it settle between the two springs, and what is left?")
    elif abs(prediction - 524290.0) < 1.0 and abs(nu - 2.0 ** 20) > 1.0:
        hint = ("524290 is the thesis's value for the thesis's penalty; yours is different. "
                "How does the value scale with nu?")
    elif abs(prediction - actual / 2) / actual < 0.05:
        hint = ("you are off by a factor 2: the thesis writes J = z^T V z (no factor 1/2), so "
                "V is half the Hessian of J.")
    else:
        hint = ("the value grows linearly in nu. Eliminate x_{T-1} from the two final "
                "penalties and read off the coefficient of x_{T-2}^2 (thesis notation "
                "J = z^T V z + ..., no factor 1/2).")
    return not_yet(ex, f"your prediction {prediction:.6g} is {100 * rel:.0f} % off the value "
                   f"for nu = {nu:g}.", hint)


@handover
def check_other_start(problem: KOMOProblem, plan: Plan, ctg: CostToGo, *, H: int,
                      start: float = -0.5) -> ExerciseFeedback:
    """Exercise 3.2: shoot from another start at rest and meet that start's direct solution.

    Runs forward shooting (5.3) with horizon ``H`` (which must stay 1: a longer horizon
    replaces the cost-to-go by the real problem) from ``x_{-2} = x_{-1} = start`` using the
    cost-to-go ``ctg`` of the nominal ``plan``; solved when the shot trajectory is within
    ``1e-6`` of the direct solution from that start and satisfies the final constraints.
    """
    ex = "3.2 shooting from another start"
    try:
        require_type(problem, "problem", KOMOProblem, "oned_problem(...)")
        require_type(plan, "plan", Plan, "solve(problem, 'sqp')")
        require_type(ctg, "ctg_ex", CostToGo, "build_cost_to_go(problem, plan, ...)")
        H = parse_integer(H, "H", low=1, high=problem.T)
        start = parse_number(start, "start", low=-10.0, high=10.0)
    except AnswerError as err:
        return err.feedback(ex)
    off = task_switched_off(problem)
    if off:
        return not_yet(ex, off, "keep the chapter's problem; change only the cost-to-go.")
    if H != SHOOT_HORIZON:
        return not_yet(ex, f"H = {H}: the exercise keeps H = {SHOOT_HORIZON}. With a longer "
                       "horizon the last H steps are solved with the real final constraints "
                       "(shrinking horizon), so the shooting no longer tests the cost-to-go.",
                       f"set H back to {SHOOT_HORIZON} and change the cost-to-go instead.")
    if abs(start - float(problem.prefix[-1, 0])) < MIN_START_OFFSET:
        return not_yet(ex, f"start = {start:g} is the plan's own start: there the shooting "
                       "meets the plan with any cost-to-go, which proves nothing.",
                       "keep the other start, x_{-1} = -0.5.")
    if plan.problem is not problem and not np.allclose(plan.x, solve(problem, "sqp").x,
                                                       atol=1e-8):
        return not_yet(ex, "the plan is not the solution of this problem from its own start.",
                       "the cost-to-go must come from the nominal plan; what changes is how "
                       "it treats the final constraints.")
    if ctg.k != problem.k or ctg.V.shape[0] != problem.T + 1:
        return not_yet(ex, f"the cost-to-go was built for another problem (k = {ctg.k}, "
                       f"{ctg.V.shape[0] - 1} steps).", "build it from problem and plan.")
    ref = build_cost_to_go(problem, plan, mode=ctg.mode, mu=ctg.mu, nu=ctg.nu)
    scale = max(1.0, float(np.abs(ref.V).max()))
    if (np.abs(ref.V - ctg.V).max() > 1e-6 * scale
            or np.abs(ref.v - ctg.v).max() > 1e-6 * max(1.0, float(np.abs(ref.v).max()))):
        return not_yet(ex, "ctg_ex is not the cost-to-go of the nominal plan (its V_t or v_t "
                       "differ): a cost-to-go built from the other start's own solution "
                       "would be cheating, it already knows the answer.",
                       "build the cost-to-go from the nominal problem and plan.")
    prefix = np.full((problem.k, problem.n), start)
    direct = solve(problem.with_terms(problem.terms, prefix=prefix), "sqp")
    # shoot with the check's own cost-to-go (equal to ctg_ex in V_t and v_t, checked above):
    # the student's other arrays (policy, theta) never enter the verdict
    shot = forward_shoot(ACMPC(plan, ref, MPCConfig(H=H, rho=0.0, backend="clarabel",
                                                    tolerance=1e-12)), prefix)
    err = float(np.max(np.abs(shot.x - direct.x)))
    summary = (f"H={H}, mode='{ctg.mode}'" + (f", nu={ctg.nu:g}" if ctg.nu else "")
               + f": max |x_shoot - x_direct| = {err:.1e}, shooting cost - direct cost = "
               f"{shot.cost - direct.cost:.1e}, constraint violation "
               f"{shot.max_constraint_violation:.1e}.")
    if err < 1e-6 and shot.max_constraint_violation < 1e-6:
        why = ("the exact cost-to-go is the true optimal cost of the rest of the problem for "
               "any separator, so Bellman's principle holds exactly from every start."
               if ctg.mode == "exact" else
               f"the penalty nu = {ctg.nu:g} is stiff enough that the spring nu h^2 acts like "
               "the rod of the exact cost-to-go: the error it leaves shrinks like 1/nu, and "
               "with it the effect of the nominal multipliers.")
        return correct(ex, summary + " Why: " + why)
    return not_yet(ex, summary, "what makes the penalised cost-to-go differ from the true "
                   "cost of the rest of the problem from another start? Think of the spring nu "
                   "and of the exact alternative in Chapter 2 (The cost-to-go from Bellman's "
                   "principle), section 4.")
