"""Exercise checks of chapter 12 (a six-axis arm wipes a table).

* 12.1 :func:`check_level_tool` - a cost term that keeps the UR5's tool pointing straight
  down while it wipes (at most :data:`TILT_TARGET_DEG` of tilt at every step), without
  giving up the sliding.
* 12.2 :func:`check_wipe_period` - the shortest control period, to the millisecond, at
  which the wipe's planned torques stay within every joint's rating.

Both plan the wipe here (one solve from the straight line, about half a second each); the
tilt comes from the arm's own frame orientation, never from the student's feature.
"""

from __future__ import annotations

import numpy as np

from acmpc_lib.errors import ACMPCError
from acmpc_lib.exercises import ExerciseFeedback, correct, handover, not_yet
from acmpc_lib.exercises.answers import AnswerError, parse_number, require_type
from acmpc_lib.komo import Term, TermKind

#: 12.1: the largest tilt of the tool from straight down the plan may have [deg].
TILT_TARGET_DEG = 2.0
#: 12.1: the share of the wipe's sliding steps that a levelled plan must keep.
SLIDING_KEPT = 0.5
#: 12.1: the largest weight the level term may have, relative to the acceleration cost's (1):
#: beyond it the acceleration cost is below the solver's tolerance beside the term, the
#: term acts as a hard constraint and whether the plan converges depends on rounding (a
#: weight of 1e12 converged on one machine and not on another).
MAX_WEIGHT = 1e8
#: 12.2: the resolution of the period asked for [s] (one millisecond).
PERIOD_STEP = 1e-3
#: 12.2: periods outside this range [s] are no answer for a 50-step wipe (0.1 s to 10 s).
PERIOD_RANGE = (0.002, 0.2)

_TERMS = ("acceleration", "pull_to_table", "table", "final_position", "final_velocity")


def _wipe_plan(problem):
    """The plan of ``problem`` from the straight line (the wipe's one guess)."""
    from acmpc_lib.solvers import solve, straight_line_guess
    from acmpc_lib.tasks.ur5 import TARGET

    return solve(problem, method="al", x0=straight_line_guess(problem, np.asarray(TARGET)))


def _tilt_deg(arm, x: np.ndarray) -> np.ndarray:
    from acmpc_lib.tasks.ur5 import tool_tilt

    return np.degrees(tool_tilt(arm, x))


@handover
def check_level_tool(term: Term) -> ExerciseFeedback:
    """12.1: does the wipe with ``term`` added keep the tool within
    :data:`TILT_TARGET_DEG` of straight down at every step and still slide (at least
    :data:`SLIDING_KEPT` of the plain wipe's sliding steps)?

    ``term``: a cost term (e.g. ``cost("tool_level", AffineFeature(...), steps,
    weight=...)``) over the UR5's six joint angles. The check adds it to the course's wipe
    problem, plans, and measures the tilt from the tool frame's orientation; a weight above
    :data:`MAX_WEIGHT` is refused before planning (a hard constraint in disguise)."""
    ex = "12.1 level tool"
    try:
        require_type(term, "level_term", Term, "cost('tool_level', feature, steps, weight=...)")
    except AnswerError as err:
        return err.feedback(ex)
    if term.kind is not TermKind.COST:
        return not_yet(ex, f"the term is a{'n' if term.kind.value[0] in 'aeiou' else ''} "
                       f"{term.kind.value} term; the exercise asks for a cost.",
                       "build it with cost(...): a soft preference the plan trades against "
                       "smoothness, not a hard constraint.")
    if term.name in _TERMS:
        return not_yet(ex, f"the term is called '{term.name}', the name of one of the wipe's "
                       "own terms: it would replace that term instead of adding one.",
                       "give your term a name of its own, e.g. 'tool_level'.")
    if not term.weight > 0:
        return not_yet(ex, f"the term's weight is {term.weight:g}: zero switches it off and a "
                       "negative weight would reward a tilted tool.",
                       "give the term a positive weight.")
    if not term.weight <= MAX_WEIGHT:
        return not_yet(ex, f"the term's weight is {term.weight:g}, more than {MAX_WEIGHT:g} "
                       "times the acceleration cost's: beside it the smoothness of the wipe "
                       "is lost in rounding, so the term dwarfs every other and acts as a hard "
                       "constraint, and whether the plan converges depends on the machine.",
                       "the exercise asks for a cost the plan trades against smoothness: a "
                       "weight comparable to the acceleration cost's is enough.")
    from acmpc_lib.arm.pinocchio_arm import course_robot
    from acmpc_lib.tasks.sliding import KKT_TOLERANCE, contact_summary, table_task
    from acmpc_lib.tasks.ur5 import ur5_wipe_task

    config = ur5_wipe_task(course_robot("ur5"))  # the chapter's wipe (its period)
    base = table_task(config)
    try:
        problem = base.add(term)
        plan = _wipe_plan(problem)
        reference = _wipe_plan(base)
    except ACMPCError as err:
        return not_yet(ex, f"the wipe with your term cannot be planned: {err}",
                       "check the feature's shape (one row per quantity, six columns, "
                       "order=0, n=6), the steps (0 .. T-1) and that the weight does not "
                       "dwarf every other term.")
    if not plan.kkt.scaled_max <= KKT_TOLERANCE:  # a plan the solver did not finish
        return not_yet(ex, f"the wipe with your term does not converge (scaled KKT residual "
                       f"{plan.kkt.scaled_max:.1e}, the course asks {KKT_TOLERANCE:g}): its "
                       "weight dwarfs every other term.",
                       "a weight comparable to the acceleration cost's is enough.")
    tilt, tilt0 = _tilt_deg(config.arm, plan.x), _tilt_deg(config.arm, reference.x)
    slide = contact_summary(plan, tau=config.tau)
    slide0 = contact_summary(reference, tau=config.tau)
    acc = base.with_terms([base.term("acceleration")])
    rise = acc.cost(plan.x) / acc.cost(reference.x) - 1.0
    worst = int(np.argmax(tilt))
    if tilt[worst] > TILT_TARGET_DEG:
        better = tilt[worst] < tilt0.max() - 0.05
        return not_yet(ex, f"the tool still leans up to {tilt[worst]:.1f} deg (at step "
                       f"{worst}, {(worst + 1) * config.tau:.2f} s); without your term "
                       f"{tilt0.max():.1f} deg, the target is {TILT_TARGET_DEG:g} deg."
                       + ("" if better else " Your term does not straighten the tool."),
                       "the term should be zero exactly when the tool points straight down "
                       "and grow with the tilt; then weigh it against the acceleration cost."
                       if not better else "the term works; its weight decides how much "
                       "smoothness the plan gives up for a level tool.")
    if slide.sliding_steps < SLIDING_KEPT * slide0.sliding_steps:
        return not_yet(ex, f"the tool is level (at most {tilt.max():.2f} deg) but the wipe "
                       f"slides only {slide.sliding_steps} steps, of the plain wipe's "
                       f"{slide0.sliding_steps}: the term fights the wipe itself.",
                       "penalise only what tilts the tool, not the joint angles that carry "
                       "it along and down to the table.")
    return correct(ex, f"The tool leans at most {tilt.max():.2f} deg (without your term "
                   f"{tilt0.max():.1f} deg); the wipe slides {slide.sliding_steps} steps "
                   f"(plain: {slide0.sliding_steps}) and its acceleration cost rises by "
                   f"{100 * rise:.1f} %: what a level pad costs in smoothness.")


@handover
def check_wipe_period(tau: float) -> ExerciseFeedback:
    """12.2: is ``tau`` [s] the shortest period, to :data:`PERIOD_STEP`, at which the plan's
    torques (centred inverse dynamics, :func:`~acmpc_lib.studies.wipe.torque_use`) stay
    within every joint's rated torque?"""
    ex = "12.2 wipe period"
    lo, hi = PERIOD_RANGE
    try:
        tau = parse_number(tau, "tau", low=0.0, low_open=True, unit=" [s]",
                           why="tau is the control period.")
    except AnswerError as err:
        return err.feedback(ex)
    from acmpc_lib.studies.scenarios import plan_task
    from acmpc_lib.studies.wipe import torque_use
    from acmpc_lib.tasks.ur5 import ur5_wipe_task

    config = ur5_wipe_task()  # planned below, only for a period in range
    T = int(config.T)
    if not lo <= tau <= hi:
        return not_yet(ex, f"tau = {tau:g} s makes the {T}-step wipe last {T * tau:.3g} s: "
                       + ("no motor follows a torque that changes that often, and the "
                          "torques grow as 1/tau^2." if tau < lo else
                          "a wipe that slow is no answer to how fast the arm can wipe."),
                       f"look between {lo:g} s and {hi:g} s.")
    planned = plan_task(config)
    use = torque_use(planned, tau)
    ratings = np.asarray(planned.task.config.arm.joint_limits.torque, float)
    j = int(np.argmax(use))
    if use[j] > 1.0:
        return not_yet(ex, f"at tau = {1e3 * tau:.4g} ms joint {j + 1} asks "
                       f"{use[j] * ratings[j]:.0f} N m, {100 * use[j]:.0f} % of its rating "
                       f"({ratings[j]:g} N m).",
                       "the torques that accelerate the arm scale as 1/tau^2, gravity's "
                       "does not: a longer period lowers the first.")
    shorter = tau - PERIOD_STEP
    if shorter > 0 and torque_use(planned, shorter).max() <= 1.0:
        return not_yet(ex, f"at tau = {1e3 * tau:.4g} ms every joint stays within its rating "
                       f"(the busiest, joint {j + 1}, at {100 * use[j]:.0f} %), but a period "
                       f"{1e3 * PERIOD_STEP:g} ms shorter does too.",
                       "the exercise asks for the shortest period, to the millisecond.")
    return correct(ex, f"tau = {1e3 * tau:.4g} ms: the wipe takes {T * tau:.3g} s and the "
                   f"busiest joint, joint {j + 1}, uses {100 * use[j]:.0f} % of its "
                   f"{ratings[j]:g} N m; {1e3 * PERIOD_STEP:g} ms less would exceed a rating.")
