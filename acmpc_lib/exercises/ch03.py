"""Exercise checks of chapter 3 (the Bellman derivation of the cost-to-go, thesis 4.2)."""

from __future__ import annotations

import numpy as np

from acmpc_lib.errors import ACMPCError, NotPositiveDefiniteError
from acmpc_lib.exercises import ExerciseFeedback, correct, not_yet
from acmpc_lib.komo import KOMOProblem
from acmpc_lib.mpc.cost_to_go import CostToGo, build_cost_to_go
from acmpc_lib.solvers import solve


def check_jerk_cost_to_go(problem: KOMOProblem, ctg: CostToGo) -> ExerciseFeedback:
    """Exercise 3.1: a jerk penalty (k = 3) makes the separator, and ``V_t``, 3n x 3n.

    Solved when ``problem`` is of order 3 with a jerk cost, ``ctg`` was built for it, every
    ``V_t`` is ``3n x 3n`` and symmetric PSD, and the recursion agrees with the dense
    parametric solve of the remaining problems.
    """
    ex = "3.1 jerk cost"
    if problem.k != 3:
        return not_yet(ex, f"the problem has order k={problem.k}, so the separator "
                       f"x_{{t-k:t-1}} holds {problem.k} configurations and V_t is "
                       f"{problem.k * problem.n}x{problem.k * problem.n}.",
                       "build the problem with k=3 (a jerk penalty needs x_{t-3:t}).")
    if ctg.k != problem.k or ctg.V.shape[1:] != (3 * problem.n, 3 * problem.n):
        return not_yet(ex, f"the cost-to-go has V_t of shape {ctg.V.shape[1:]}, built for "
                       f"k={ctg.k}.", "rebuild the cost-to-go from the new problem and plan.")
    names = [t.feature.name for t in problem.terms]
    if "jerk" not in names:
        return not_yet(ex, f"the cost terms are {names}; none is a jerk.",
                       "use the jerk feature (third difference) as the smoothness cost.")
    lam_min = min(float(np.linalg.eigvalsh(V)[0]) for V in ctg.V)
    if lam_min < -1e-9 * max(1.0, float(np.abs(ctg.V).max())):
        return not_yet(ex, f"a V_t has a negative eigenvalue ({lam_min:.2e}).",
                       "use mode='penalised' or 'exact' on a convex problem.")
    plan = solve(problem, "sqp")
    dense = build_cost_to_go(problem, plan, mode=ctg.mode, mu=ctg.mu, nu=ctg.nu,
                             method="dense" if ctg.mode != "exact" else None)
    err = float(np.max(np.abs(dense.V - ctg.V)) / max(1.0, float(np.abs(dense.V).max())))
    if err > 1e-6:
        return not_yet(ex, f"V_t differs from the brute-force cost-to-go by {err:.1e}.",
                       "build the cost-to-go from the plan of this very problem.")
    return correct(ex, f"V_t is now {3 * problem.n}x{3 * problem.n}: the future depends on "
                   "the last three configurations (position, velocity and acceleration at "
                   f"the separator). Largest eigenvalue of V_{{T-1}}: "
                   f"{np.linalg.eigvalsh(ctg.V[-2])[-1]:.4g}.")


def check_definite_E(problem: KOMOProblem, *, mode: str,
                     nu: float | None = None) -> ExerciseFeedback:
    """Exercise 3.2: which ingredient keeps every ``E_t`` positive definite?

    Solves ``problem`` tightly, builds the cost-to-go with ``mode``/``nu`` and reports whether
    the recursion went through; on failure it explains the :class:`NotPositiveDefiniteError`.
    """
    ex = "3.2 positive definite E_t"
    try:
        plan = solve(problem, "sqp")
        ctg = build_cost_to_go(problem, plan, mode=mode, nu=nu)
    except NotPositiveDefiniteError as err:
        return not_yet(ex, f"the recursion stopped at t={err.time_step}: E_t, the curvature "
                       "of the one-step problem in x_t, is singular. With the plain fixed "
                       "Lagrangian a linear constraint adds only a linear term, so nothing "
                       "but the step's cost can curve the problem in x_t.",
                       "switch to the augmented Lagrangian (mode='penalised' with nu > 0) or "
                       "give the cost a term on x_t at that step.")
    except ACMPCError as err:
        return not_yet(ex, f"the cost-to-go could not be built: {err}",
                       "use mode='penalised' with a positive nu.")
    eig = np.array([np.linalg.eigvalsh(E)[0] for E in ctg.E])
    if np.min(eig) <= 0:
        return not_yet(ex, f"E_t has a non-positive eigenvalue ({np.min(eig):.2e}).",
                       "increase nu.")
    t = int(np.argmin(eig))
    return correct(ex, f"every E_t is positive definite (smallest eigenvalue {eig[t]:.3g} at "
                   f"t={t}). With mode='{ctg.mode}' the curvature in x_t comes from "
                   + ("the penalty nu ||h||^2 of the final constraint."
                      if ctg.mode == "penalised" else "the stage cost."))
