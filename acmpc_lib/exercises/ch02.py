"""Exercise checks of chapter 2 (the Bellman derivation of the cost-to-go, thesis 4.2).

* 2.1 :func:`check_jerk_cost_to_go` - a jerk penalty makes the separator, and ``V_t``, 3n x 3n.
* 2.2 :func:`check_definite_E` - which ingredient keeps every ``E_t`` positive definite?
"""

from __future__ import annotations

import numpy as np

from acmpc_lib.errors import ACMPCError, NotPositiveDefiniteError
from acmpc_lib.exercises import ExerciseFeedback, correct, handover, not_yet
from acmpc_lib.exercises.answers import AnswerError, parse_choice, parse_number, require_type
from acmpc_lib.exercises.ch01 import _difference_costs, task_switched_off
from acmpc_lib.komo import KOMOProblem
from acmpc_lib.mpc.cost_to_go import CostToGo, build_cost_to_go
from acmpc_lib.solvers import solve

MODES = ("fixed", "penalised", "exact")
#: 2.2: largest ratio of the eigenvalues of all ``E_t`` (largest over smallest) that counts as
#: well scaled; beyond it the policy ``-E_t^{-1}(C_t^T z + e_t)`` loses most of its digits.
MAX_CONDITION = 1e10
#: 2.2: the smallest penalty that dominates the unit-weight acceleration cost.
MIN_PENALTY = 1.0


@handover
def check_jerk_cost_to_go(problem: KOMOProblem, ctg: CostToGo) -> ExerciseFeedback:
    """Exercise 2.1: a jerk penalty (k = 3) makes the separator, and ``V_t``, 3n x 3n.

    Solved when ``problem`` is the 1D task of order 3 with a jerk cost (and no acceleration
    cost), ``ctg`` was built for it with curvature (not the flat fixed Lagrangian), every
    ``V_t`` is ``3n x 3n`` and symmetric PSD, and the recursion agrees with the dense
    parametric solve of the remaining problems.
    """
    ex = "2.1 jerk cost"
    try:
        require_type(problem, "problem_ex", KOMOProblem, "oned_problem(...)")
        require_type(ctg, "ctg_ex", CostToGo, "build_cost_to_go(...)")
    except AnswerError as err:
        return err.feedback(ex)
    off = task_switched_off(problem)
    if off:
        return not_yet(ex, off, "change only the order of the smoothness penalty.")
    if problem.k != 3:
        return not_yet(ex, f"the problem has order k={problem.k}, so the separator "
                       f"x_{{t-k:t-1}} holds {problem.k} configurations and V_t is "
                       f"{problem.k * problem.n}x{problem.k * problem.n}.",
                       "a jerk is a third difference: how many past configurations does a "
                       "term need to see it?")
    if not _difference_costs(problem, 3):
        names = [t.feature.name for t in problem.terms]
        return not_yet(ex, f"the cost terms are {names}; none is a jerk.",
                       "the smoothness cost should be the third difference of the positions.")
    if _difference_costs(problem, 2):
        return not_yet(ex, "the acceleration cost is still there next to the jerk.",
                       "replace the smoothness penalty, do not add a second one.")
    if ctg.k != problem.k or ctg.V.shape[1:] != (3 * problem.n, 3 * problem.n):
        return not_yet(ex, f"the cost-to-go has V_t of shape {ctg.V.shape[1:]}, built for "
                       f"k={ctg.k}.", "rebuild the cost-to-go from the new problem and plan.")
    if ctg.mode == "fixed":
        return not_yet(ex, "with mode='fixed' every V_t of this linear-quadratic problem is zero "
                       "(section 4 of this chapter): the shape is right, but the cost-to-go is "
                       "a plane and says nothing.", "keep the chapter's penalised cost-to-go.")
    lam_min = min(float(np.linalg.eigvalsh(V)[0]) for V in ctg.V)
    if lam_min < -1e-9 * max(1.0, float(np.abs(ctg.V).max())):
        return not_yet(ex, f"a V_t has a negative eigenvalue ({lam_min:.2e}).",
                       "a convex problem has a convex cost-to-go; rebuild it from this "
                       "problem's own plan.")
    plan = solve(problem, "sqp")
    dense = build_cost_to_go(problem, plan, mode=ctg.mode, mu=ctg.mu, nu=ctg.nu,
                             method="dense" if ctg.mode != "exact" else None)
    err = float(np.max(np.abs(dense.V - ctg.V)) / max(1.0, float(np.abs(dense.V).max())))
    if err > 1e-6:
        return not_yet(ex, f"V_t differs from the brute-force cost-to-go by {err:.1e}.",
                       "build the cost-to-go from the plan of this very problem.")
    return correct(ex, f"V_t is now {3 * problem.n}x{3 * problem.n}: the future depends on "
                   "the last three configurations (position, velocity and acceleration at "
                   "the separator). Largest eigenvalue of V_t at mid-motion "
                   f"(t = {problem.T // 2}): {np.linalg.eigvalsh(ctg.V[problem.T // 2])[-1]:.4g}.")


@handover
def check_definite_E(problem: KOMOProblem, *, mode: str,
                     nu: float | None = None) -> ExerciseFeedback:
    """Exercise 2.2: which ingredient keeps every ``E_t`` positive definite?

    Solves ``problem`` tightly, builds the cost-to-go with ``mode``/``nu`` and reports whether
    the recursion went through with every ``E_t`` positive definite and well conditioned
    (condition number below :data:`MAX_CONDITION`); on failure it explains the
    :class:`NotPositiveDefiniteError`. The 1D task itself (start, target, final equalities)
    must stay as it is.
    """
    ex = "2.2 positive definite E_t"
    try:
        require_type(problem, "problem_e", KOMOProblem, "KOMOProblem(T, prefix, terms)")
        mode = parse_choice(mode, "mode_ex", MODES)
        if mode == "penalised":
            if nu is None:
                raise AnswerError("mode_ex = 'penalised' needs a penalty nu_ex, but nu_ex is "
                                  "None.", "set nu_ex to a positive number.")
            nu = parse_number(nu, "nu_ex", low=0.0, low_open=True,
                              why="nu is the stiffness of the penalty nu ||h||^2.")
    except AnswerError as err:
        return err.feedback(ex)
    off = task_switched_off(problem)
    if off:
        return not_yet(ex, off, "keep the task; change the mode or the cost's time steps.")
    try:
        plan = solve(problem, "sqp")
        ctg = build_cost_to_go(problem, plan, mode=mode, nu=nu if mode == "penalised" else None)
    except NotPositiveDefiniteError as err:
        return not_yet(ex, f"the recursion stopped at t={err.time_step}: E_t, the curvature "
                       "of the one-step problem in x_t, is singular. With the plain fixed "
                       "Lagrangian a linear constraint adds only a linear term, so nothing "
                       "but the step's cost can curve the problem in x_t.",
                       "which ingredient of the cost-to-go (section 4 of this chapter), or of "
                       "the cost itself, puts curvature on x_t at that step?")
    except ACMPCError as err:
        return not_yet(ex, f"the cost-to-go could not be built: {err}",
                       "change one ingredient only: the mode (with its penalty) or the time "
                       "steps of the acceleration cost.")
    eig = np.array([np.linalg.eigvalsh(E)[[0, -1]] for E in ctg.E])
    t = int(np.argmin(eig[:, 0]))
    lam, top = float(eig[t, 0]), float(eig[:, 1].max())
    if mode == "exact" and lam <= MAX_CONDITION ** -1 * top:
        return not_yet(ex, f"the exact recursion goes through, but E_t at t={t} has eigenvalue "
                       f"{lam:.2e}: the hard final equalities fix x_t there instead of curving "
                       "the one-step problem, so E_t is still singular.",
                       "the exercise asks for a positive definite E_t: which ingredient adds "
                       "curvature in x_t?")
    if lam <= 0:
        return not_yet(ex, f"E_t has a non-positive eigenvalue ({lam:.2e} at t={t}).",
                       "the curvature in x_t must come from somewhere: a cost on x_t or a "
                       "penalty on the constraints that contain it.")
    worst = top / lam
    if nu is not None and nu < MIN_PENALTY:
        return not_yet(ex, f"nu_ex = {nu:g} is weaker than the unit-weight acceleration cost: "
                       f"E_t at t={t} is only {lam:.2e}, the final equalities are barely "
                       "enforced, and the cost-to-go no longer stands for the constrained "
                       "remaining problem.",
                       "a penalty is meant to dominate the cost it sits next to.")
    if worst > MAX_CONDITION:
        return not_yet(ex, f"nu_ex = {nu:g} makes the E_t badly scaled: their eigenvalues span "
                       f"{lam:.2e} .. {top:.2e} (ratio {worst:.1e}), so the policy "
                       "-E_t^-1 (C_t^T z + e_t) and V_t lose most of their digits.",
                       "a stiffer spring is not always better; the thesis's penalty is about "
                       "1e6.")
    return correct(ex, f"Every E_t is positive definite (smallest eigenvalue {lam:.3g} at "
                   f"t={t}, eigenvalue ratio over all t {worst:.1e}). With "
                   f"mode='{ctg.mode}' the curvature in x_t comes from "
                   + ("the penalty nu ||h||^2 of the final constraint."
                      if ctg.mode == "penalised" else "the stage cost."))
