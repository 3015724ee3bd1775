"""Exercise checks of chapter 5 (trajectory generation for the sliding task).

* 5.1 :func:`check_sliding_phase` - a pull-to-table weight ``xi`` whose plan slides at least
  0.30 s, without giving up the smoothness of the motion.
* 5.2 :func:`check_forced_contact` - the table as an *equality* on a window: where would the
  table have to pull?
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable

import numpy as np

from acmpc_lib.exercises import ExerciseFeedback, correct, handover, not_yet
from acmpc_lib.exercises.answers import AnswerError, describe, require_type
from acmpc_lib.komo import TermKind
from acmpc_lib.solvers import Plan
from acmpc_lib.tasks.sliding import TaskConfig, TrajectoryResult, contact_summary

#: Sliding phase Exercise 5.1 asks for [s].
SLIDING_TARGET_S = 0.30
#: 5.1: the largest sensible pull-to-table weight: at xi = 1 the plan already costs ten times
#: the default one and the pull, not the smoothness, shapes the motion.
XI_MAX = 1.0
#: 5.2: the window of the forced contact (time steps s).
FORCED_WINDOW = tuple(range(15, 41))

_CONVERGED = 1e-6


def _changed_fields(config: TaskConfig, allowed: tuple[str, ...] = ("xi",)) -> list[str]:
    ref = TaskConfig()
    out = []
    for f in dataclasses.fields(TaskConfig):
        if f.name in allowed or f.name == "arm":
            continue
        if not np.allclose(np.asarray(getattr(config, f.name), float),
                           np.asarray(getattr(ref, f.name), float)):
            out.append(f"{f.name} = {getattr(config, f.name)}")
    if config.arm.params != ref.arm.params:
        out.append("the arm")
    return out


@handover
def check_sliding_phase(result: TrajectoryResult,
                        min_time_s: float = SLIDING_TARGET_S) -> ExerciseFeedback:
    """Exercise 5.1: a plan whose sliding phase (first to last contact) lasts ``min_time_s``.

    The contact is recomputed from the plan itself, so the check cannot be fooled by an
    edited summary. Only ``xi`` may differ from the default task, and ``xi`` must lie in
    ``(0, XI_MAX]``.
    """
    ex = "5.1 sliding phase"
    try:
        require_type(result, "exercise_result", TrajectoryResult,
                     "generate_trajectory(TaskConfig(xi=...))")
    except AnswerError as err:
        return err.feedback(ex)
    if not min_time_s >= SLIDING_TARGET_S:
        return not_yet(ex, f"min_time_s = {min_time_s!r}: the exercise asks for a sliding phase "
                       f"of at least {SLIDING_TARGET_S:.2f} s.", "leave min_time_s out.")
    changed = _changed_fields(result.config)
    if changed:
        return not_yet(ex, f"the task itself was changed ({', '.join(changed)}): moving the "
                       "table or the start changes the question, not the answer.",
                       "change only the pull-to-table weight xi.")
    plan, tau, xi = result.plan, result.config.tau, float(result.config.xi)
    if xi > XI_MAX:
        return not_yet(ex, f"xi = {xi:g} is far beyond the useful range (at most {XI_MAX:g}): the "
                       f"plan costs {plan.cost:.4g}, so the pull-to-table term, not smoothness, "
                       "decides the motion; the exercise asks for the trade-off, not for "
                       "giving up smoothness.",
                       "look at the sliding phase vs xi plot above: which is the smallest xi "
                       "that gives the phase you need?")
    if plan.kkt.max > _CONVERGED:
        return not_yet(ex, f"the plan is not converged (KKT residual {plan.kkt.max:.1e}).",
                       "use generate_trajectory(TaskConfig(xi=...)) unchanged apart from xi.")
    c = contact_summary(plan, tau=tau)
    target = float(min_time_s)  # at least SLIDING_TARGET_S (checked above); a teacher may raise it
    if c.sliding_time_s + 1e-12 < target:
        return not_yet(
            ex, f"with xi = {xi:g} the sliding phase lasts {c.sliding_time_s:.2f} s"
            f" ({c.sliding_steps} steps), less than {target:.2f} s.",
            "what does a larger pull-to-table weight trade against the acceleration cost, "
            "and what does that do to the first and the last contact?")
    return correct(ex, f"xi = {xi:g} gives a sliding phase of "
                   f"{c.sliding_time_s:.2f} s (first contact at "
                   f"{c.first_contact_time_s:.2f} s, {c.num_active} steps in contact); the "
                   f"plan's cost is {plan.cost:.4g}.")


@handover
def check_forced_contact(plan: Plan, config: TaskConfig,
                         window: Iterable[int]) -> ExerciseFeedback:
    """Exercise 5.2: the table as an *equality* ``D_c(x_s) = 0`` on ``window``.

    Solved when the plan converged, the end-effector is on the table at every step of the
    window (from the kinematics) and above it everywhere else, some equality term covers the
    window, and the table inequality was removed there (otherwise the two constraints
    duplicate each other and the multipliers are not unique). The message reports where the
    equality multiplier ``kappa_s > 0``: there the table would have to *pull* the arm down.
    """
    ex = "5.2 forced contact"
    try:
        require_type(plan, "plan_ex", Plan, "solve(problem_ex, ...)")
        require_type(config, "config_ex", TaskConfig, "TaskConfig(...)")
        if isinstance(window, (str, bytes)) or not isinstance(window, Iterable):
            raise AnswerError(f"window is {describe(window)}, not a range of time steps.",
                              "keep window = range(15, 41).")
        steps = np.array(sorted(set(int(s) for s in window)))
    except AnswerError as err:
        return err.feedback(ex)
    except (TypeError, ValueError):
        return not_yet(ex, "window holds something that is not a time step.",
                       "keep window = range(15, 41).")
    if tuple(steps) != FORCED_WINDOW:
        return not_yet(ex, f"the window is {describe(list(steps))} "
                       f"({'empty' if not steps.size else f's = {steps[0]}..{steps[-1]}'}); "
                       f"the exercise forces contact on s = {FORCED_WINDOW[0]}.."
                       f"{FORCED_WINDOW[-1]}.", "keep window = range(15, 41).")
    problem = plan.problem
    if plan.kkt.max > _CONVERGED:
        return not_yet(ex, f"the plan is not converged (KKT residual {plan.kkt.max:.1e}).",
                       "solve the edited problem, starting from the unedited plan.")
    height = config.arm.forward_kinematics(plan.x)[:, 1] - config.table_height
    off = steps[np.abs(height[steps]) > 1e-6]
    if off.size:
        return not_yet(ex, f"the end-effector is off the table at {off.size} steps of the "
                       f"window (from s = {off[0]}, up to {height[steps].max() * 1e3:.2f} mm "
                       "above it).",
                       "a constraint that holds the end-effector *on* the table is an "
                       "equality on the table-distance feature over the window.")
    outside = np.setdiff1d(np.arange(problem.T), steps)
    below = outside[height[outside] < -1e-6]
    if below.size:
        return not_yet(ex, f"outside the window the end-effector goes through the table at "
                       f"{below.size} steps (first at s = {below[0]}, "
                       f"{-height[below].max() * 1e3:.2f} mm deep).",
                       "the table inequality must stay on every step outside the window.")
    eq_terms = [t for t in problem.terms if t.kind is TermKind.EQ
                and set(steps) <= set(int(s) for s in t.times)]
    if not eq_terms:
        return not_yet(ex, "the plan touches the table on the window, but no equality term "
                       "covers it, so nothing forces the contact.",
                       "the exercise is to impose D_c(x_s) = 0 as an equality term.")
    table_steps = set(int(s) for s in problem.term("table").times) if any(
        t.name == "table" for t in problem.terms) else set()
    dup = sorted(table_steps & set(steps))
    if dup:
        return not_yet(ex, f"the table inequality is still imposed on {len(dup)} steps of "
                       "the window, next to the equality: the two constraints are the same "
                       "there and their multipliers are not unique.",
                       "table_task can leave the inequality out on chosen time steps.")
    kappa = plan.multipliers(eq_terms[0].name)[:, 0]
    times = np.asarray(eq_terms[0].times)
    in_win = np.isin(times, steps)
    pulls = times[in_win][kappa[in_win] > 1e-6]
    return correct(ex, f"The arm slides on the table for s = {steps[0]}..{steps[-1]}; the "
                   f"cost rose to {plan.cost:.4g}. The equality multiplier is positive at "
                   f"{pulls.size} of {steps.size} steps: there the table would have to pull "
                   "the end-effector down, which a real table cannot do; that is why the "
                   "task models contact as an inequality.")
