"""Exercise checks of chapter 5 (trajectory generation for the sliding task)."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from acmpc_lib.exercises import ExerciseFeedback, correct, not_yet
from acmpc_lib.komo import TermKind
from acmpc_lib.solvers import Plan
from acmpc_lib.tasks.sliding import TaskConfig, TrajectoryResult, contact_summary

#: Sliding phase Exercise 5.1 asks for [s].
SLIDING_TARGET_S = 0.30

_CONVERGED = 1e-6


def check_sliding_phase(result: TrajectoryResult,
                        min_time_s: float = SLIDING_TARGET_S) -> ExerciseFeedback:
    """Exercise 5.1: a plan whose sliding phase (first to last contact) lasts ``min_time_s``.

    The contact is recomputed from the plan itself, so the check cannot be fooled by an
    edited summary.
    """
    ex = "5.1 sliding phase"
    plan, tau = result.plan, result.config.tau
    if plan.kkt.max > _CONVERGED:
        return not_yet(ex, f"the plan is not converged (KKT residual {plan.kkt.max:.1e}).",
                       "use generate_trajectory(TaskConfig(xi=...)) unchanged apart from xi.")
    c = contact_summary(plan, tau=tau)
    if c.sliding_time_s + 1e-12 < min_time_s:
        return not_yet(
            ex, f"with xi = {result.config.xi:g} the sliding phase lasts {c.sliding_time_s:.2f} s"
            f" ({c.sliding_steps} steps), less than {min_time_s:.2f} s.",
            "a larger pull-to-table weight xi makes the optimiser accept more acceleration "
            "to reach the table earlier and leave it later.")
    return correct(ex, f"xi = {result.config.xi:g} gives a sliding phase of "
                   f"{c.sliding_time_s:.2f} s (first contact at "
                   f"{c.first_contact_time_s:.2f} s, {c.num_active} steps in contact); the "
                   f"plan's cost is {plan.cost:.4g}.")


def check_forced_contact(plan: Plan, config: TaskConfig,
                         window: Iterable[int]) -> ExerciseFeedback:
    """Exercise 5.2: the table as an *equality* ``D_c(x_s) = 0`` on ``window``.

    Solved when the plan converged, the end-effector is on the table at every step of the
    window (from the kinematics), some equality term covers the window, and the table
    inequality was removed there (otherwise the two constraints duplicate each other and
    the multipliers are not unique). The message reports where the equality multiplier
    ``kappa_s > 0``: there the table would have to *pull* the arm down.
    """
    ex = "5.2 forced contact"
    steps = np.array(sorted(set(int(s) for s in window)))
    problem = plan.problem
    if plan.kkt.max > _CONVERGED:
        return not_yet(ex, f"the plan is not converged (KKT residual {plan.kkt.max:.1e}).",
                       "solve the edited problem, starting from the unedited plan.")
    height = config.arm.forward_kinematics(plan.x[steps])[:, 1] - config.table_height
    off = steps[np.abs(height) > 1e-6]
    if off.size:
        return not_yet(ex, f"the end-effector is off the table at {off.size} steps of the "
                       f"window (first at s = {off[0]}, {height.max() * 1e3:.2f} mm above).",
                       "add equality('table_contact', table_distance_feature(arm, "
                       "table_height), window) to the problem.")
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
                       "build the problem with table_task(config, table_times=[s for s in "
                       "range(T) if s not in window]).")
    kappa = plan.multipliers(eq_terms[0].name)[:, 0]
    times = np.asarray(eq_terms[0].times)
    in_win = np.isin(times, steps)
    pulls = times[in_win][kappa[in_win] > 1e-6]
    return correct(ex, f"The arm slides on the table for s = {steps[0]}..{steps[-1]}; the "
                   f"cost rose to {plan.cost:.4g}. The equality multiplier is positive at "
                   f"{pulls.size} of {steps.size} steps: there the table would have to pull "
                   "the end-effector down, which a real table cannot do; that is why the "
                   "task models contact as an inequality.")
