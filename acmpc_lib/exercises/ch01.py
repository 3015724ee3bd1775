"""Exercise checks of chapter 1 (KOMO structure, the 1D example).

* 1.1 :func:`check_jerk_penalty` - swap the acceleration penalty for a jerk penalty (``k = 3``).
* 1.2 :func:`check_velocity_penalty` - add a positive-weight velocity cost at every step.

Both refuse problems in which the task itself was switched off (final constraints removed,
start moved), because then "smaller velocities" or "a wider band" prove nothing.
"""

from __future__ import annotations

import numpy as np

from acmpc_lib.exercises import ExerciseFeedback, correct, handover, not_yet
from acmpc_lib.exercises.answers import AnswerError, require_type
from acmpc_lib.komo import Difference, KOMOProblem, TermKind
from acmpc_lib.solvers import Plan, solve

_CONVERGED = 1e-8
#: 1.2: a velocity weight above this makes the velocity term outweigh the acceleration term
#: by orders of magnitude (the plan becomes a ramp with jumps in acceleration).
MAX_VELOCITY_WEIGHT = 100.0


#: 1.2: the smallest relative drop of the squared velocities that counts as a visible effect.
MIN_RELATIVE_DROP = 1e-3


def _difference_costs(problem: KOMOProblem, order: int):
    return [t for t in problem.terms if t.kind is TermKind.COST
            and isinstance(t.feature, Difference) and t.feature.order == order and t.weight > 0]


def _block_bandwidth(problem: KOMOProblem) -> int:
    ev = problem.evaluate(np.repeat(problem.prefix[-1:], problem.T, axis=0))
    H = ev.gauss_newton_hessian().tocoo()
    n = problem.n
    return int(np.max(np.abs(H.row // n - H.col // n), initial=0))


def task_switched_off(problem: KOMOProblem, *, start: float | None = 0.0,
                      target: float = 1.0) -> str | None:
    """Why ``problem`` is no longer the 1D task (5.1), or ``None`` if it still is.

    The 1D task moves one coordinate from rest at ``start`` to rest at ``target``: it needs
    ``n = 1``, the equalities ``final_position`` (target ``target``) and ``final_velocity`` at
    ``T-1``, and a prefix at rest at ``start`` (``start=None`` skips the prefix test).
    """
    if problem.n != 1:
        return f"the problem has n = {problem.n} coordinates; the 1D task has one."
    names = {t.name: t for t in problem.terms if t.kind is TermKind.EQ}
    for name in ("final_position", "final_velocity"):
        if name not in names or int(problem.T - 1) not in set(int(s) for s in names[name].times):
            return (f"the equality '{name}' at the last step is missing: without it the "
                    "motion no longer has to arrive at rest at the target, so the task is "
                    "switched off rather than solved.")
    goal = float(np.ravel(names["final_position"].targets())[-1])
    if not np.isclose(goal, target):
        return f"the target was moved to {goal:g}; the task goes to {target:g}."
    if start is not None and not np.allclose(problem.prefix, start):
        return (f"the prefix (start) is {np.ravel(problem.prefix)}; the task starts at rest at "
                f"{start:g}.")
    return None


@handover
def check_jerk_penalty(problem: KOMOProblem) -> ExerciseFeedback:
    """Exercise 1.1: the 1D problem with a jerk (third difference) penalty, ``k = 3``.

    Recomputes the block bandwidth of the Gauss-Newton Hessian from the problem itself.
    """
    ex = "1.1 jerk penalty"
    try:
        require_type(problem, "problem", KOMOProblem, "oned_problem(...)")
    except AnswerError as err:
        return err.feedback(ex)
    off = task_switched_off(problem)
    if off:
        return not_yet(ex, off, "change only the order of the penalised difference; keep the "
                       "start, the target and the two final equalities.")
    if not _difference_costs(problem, 3):
        return not_yet(ex, f"the problem penalises no jerk (third difference); its order is "
                       f"k = {problem.k}.",
                       "the jerk is the third difference of the positions; which order k does "
                       "a term need to see it, and which argument of oned_problem sets it?")
    if _difference_costs(problem, 2):
        return not_yet(ex, "the acceleration penalty is still there next to the jerk.",
                       "the exercise swaps the penalty: the problem should penalise only one "
                       "difference order.")
    if problem.k != 3:
        return not_yet(ex, f"the problem has order k = {problem.k}, but a jerk needs only "
                       "k = 3: the extra prefix rows and the wider window carry nothing.",
                       "the order of the problem should be the order of its highest "
                       "difference.")
    band = _block_bandwidth(problem)
    return correct(ex, f"k = {problem.k}: every term sees x_(t-3:t), so the Hessian couples "
                   f"steps up to {band} apart (block half-bandwidth {band}).")


@handover
def check_velocity_penalty(problem: KOMOProblem, plan: Plan) -> ExerciseFeedback:
    """Exercise 1.2: add a positive-weight velocity cost at every step and re-solve.

    Solves the problem again without the velocity term and checks that the plan's sum of
    squared velocities went down (a computed comparison, not a stored number).
    """
    ex = "1.2 velocity penalty"
    try:
        require_type(problem, "problem_12", KOMOProblem, "problem.add(...)")
        require_type(plan, "plan_12", Plan, "solve(problem_12, 'sqp')")
    except AnswerError as err:
        return err.feedback(ex)
    off = task_switched_off(problem)
    if off:
        return not_yet(ex, off, "only add a term; keep every term of the original problem.")
    if not _difference_costs(problem, 2):
        return not_yet(ex, "the acceleration cost is gone: the exercise adds a velocity cost "
                       "to it, it does not replace it.",
                       "start from the chapter's problem and add one term.")
    firsts = [t for t in problem.terms if t.kind is TermKind.COST
              and isinstance(t.feature, Difference) and t.feature.order == 1]
    if not firsts:
        return not_yet(ex, "the problem has no velocity (first difference) cost term.",
                       "a velocity is a first difference of the positions; the library has "
                       "a feature for it and cost(...) turns a feature into a cost term.")
    term = firsts[0]
    if not term.weight > 0:
        return not_yet(ex, f"the velocity term has weight {term.weight:g}: a zero weight "
                       "switches it off, and a negative one would reward speed.",
                       "give the velocity cost a positive weight.")
    if term.weight > MAX_VELOCITY_WEIGHT:
        return not_yet(ex, f"the weight {term.weight:g} is more than {MAX_VELOCITY_WEIGHT:g} "
                       "times the acceleration weight: the velocity term then decides alone "
                       "and the comparison with the acceleration penalty says nothing.",
                       "a weight well below 1 already shows the trade-off.")
    if np.any(np.abs(term.targets()) > 0):
        return not_yet(ex, "the velocity term has a non-zero target: it asks for a given "
                       "speed instead of penalising speed.", "leave the target at zero.")
    if len(set(int(s) for s in term.times)) != problem.T:
        return not_yet(ex, f"the velocity cost acts on {len(term.times)} of {problem.T} steps.",
                       "the exercise penalises the velocity at every step of the horizon.")
    if plan.problem is not problem or plan.kkt.max > _CONVERGED:
        return not_yet(ex, "the plan does not belong to this problem or is not converged "
                       f"(KKT residual {plan.kkt.max:.1e}).",
                       "solve the edited problem again after adding the term.")
    base = solve(problem.with_terms([t for t in problem.terms if t is not term]), "sqp")

    def energy(x: np.ndarray) -> float:
        X = np.vstack([problem.prefix[-1:], x])
        return float(np.sum(np.diff(X, axis=0) ** 2))

    e_new, e_old = energy(plan.x), energy(base.x)
    if e_new >= e_old * (1 - MIN_RELATIVE_DROP):
        return not_yet(ex, f"the velocities barely changed ({e_new:.4e} vs {e_old:.4e} without "
                       f"the term): the weight {term.weight:g} is too small to matter.",
                       "use a larger (still positive) weight.")
    return correct(ex, f"With weight {term.weight:g} the sum of squared velocities drops from "
                   f"{e_old:.3e} to {e_new:.3e}; the cost trades smoothness for slowness.")
