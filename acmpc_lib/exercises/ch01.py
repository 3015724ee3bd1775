"""Exercise checks of chapter 1 (KOMO structure, the 1D example)."""

from __future__ import annotations

import numpy as np

from acmpc_lib.exercises import ExerciseFeedback, correct, not_yet
from acmpc_lib.komo import Difference, KOMOProblem, TermKind
from acmpc_lib.solvers import Plan, solve

_CONVERGED = 1e-8


def _difference_costs(problem: KOMOProblem, order: int):
    return [t for t in problem.terms if t.kind is TermKind.COST
            and isinstance(t.feature, Difference) and t.feature.order == order and t.weight > 0]


def _block_bandwidth(problem: KOMOProblem) -> int:
    ev = problem.evaluate(np.repeat(problem.prefix[-1:], problem.T, axis=0))
    H = ev.gauss_newton_hessian().tocoo()
    n = problem.n
    return int(np.max(np.abs(H.row // n - H.col // n), initial=0))


def check_jerk_penalty(problem: KOMOProblem) -> ExerciseFeedback:
    """Exercise 1.1: the 1D problem with a jerk (third difference) penalty, ``k = 3``.

    Recomputes the block bandwidth of the Gauss-Newton Hessian from the problem itself.
    """
    ex = "1.1 jerk penalty"
    if not _difference_costs(problem, 3):
        return not_yet(ex, f"the problem penalises no jerk (its order is k = {problem.k}).",
                       "build the problem with oned_problem(T, k=3): the prefix then has 3 "
                       "rows and the cost is the third difference.")
    if _difference_costs(problem, 2):
        return not_yet(ex, "the acceleration penalty is still there next to the jerk.",
                       "swap the penalty, do not add one: oned_problem(T, k=3).")
    band = _block_bandwidth(problem)
    return correct(ex, f"k = {problem.k}: every term sees x_(t-3:t), so the Hessian couples "
                   f"steps up to {band} apart (block half-bandwidth {band}).")


def check_velocity_penalty(problem: KOMOProblem, plan: Plan) -> ExerciseFeedback:
    """Exercise 1.2: add a positive-weight velocity cost at every step and re-solve.

    Solves the problem again without the velocity term and checks that the plan's sum of
    squared velocities went down (a computed comparison, not a stored number).
    """
    ex = "1.2 velocity penalty"
    terms = _difference_costs(problem, 1)
    if not terms:
        return not_yet(ex, "the problem has no velocity cost term with a positive weight.",
                       "add cost('velocity_penalty', velocity(1), range(T), weight=...) to "
                       "the problem's terms (problem.add(...)).")
    term = terms[0]
    if len(term.times) != problem.T:
        return not_yet(ex, f"the velocity cost acts on {len(term.times)} of {problem.T} steps.",
                       "use times=range(T) so every step is penalised.")
    if plan.problem is not problem or plan.kkt.max > _CONVERGED:
        return not_yet(ex, "the plan does not belong to this problem or is not converged.",
                       "solve the edited problem: plan = solve(problem, 'sqp').")
    base = solve(problem.with_terms([t for t in problem.terms if t is not term]), "sqp")

    def energy(x: np.ndarray) -> float:
        X = np.vstack([problem.prefix[-1:], x])
        return float(np.sum(np.diff(X, axis=0) ** 2))

    e_new, e_old = energy(plan.x), energy(base.x)
    if e_new >= e_old:
        return not_yet(ex, "the velocities did not get smaller.", "use a larger weight.")
    return correct(ex, f"with weight {term.weight:g} the sum of squared velocities drops from "
                   f"{e_old:.3e} to {e_new:.3e}; the cost trades smoothness for slowness.")
