"""Exercise checks of chapter 2 (the 1D example, thesis 5.1)."""

from __future__ import annotations

import numpy as np

from acmpc_lib.exercises import ExerciseFeedback, correct, not_yet
from acmpc_lib.komo import KOMOProblem
from acmpc_lib.mpc import ACMPC, MPCConfig
from acmpc_lib.mpc.cost_to_go import CostToGo, build_cost_to_go
from acmpc_lib.solvers import Plan, solve
from acmpc_lib.studies.shooting import forward_shoot
from acmpc_lib.tasks.oned import oned_problem


def end_eigenvalue(nu: float, T: int = 50) -> float:
    """Largest eigenvalue of ``V_{T-1}`` of the penalised cost-to-go of the 1D example."""
    problem = oned_problem(T=T, k=2)
    ctg = build_cost_to_go(problem, solve(problem, "sqp"), mode="penalised", nu=nu)
    return float(np.linalg.eigvalsh(ctg.V[T - 1])[-1])


def check_end_eigenvalue(nu: float | None, prediction: float | None) -> ExerciseFeedback:
    """Exercise 2.1: predict the largest eigenvalue of ``V_{T-1}`` for a penalty ``nu``.

    Solved when ``prediction`` is within 2 % of the computed value.
    """
    ex = "2.1 end eigenvalue"
    if nu is None or not np.isfinite(nu) or nu <= 0:
        return not_yet(ex, f"nu = {nu} is not a positive penalty.", "set nu_ex to e.g. 1e4.")
    if prediction is None:
        return not_yet(ex, "no prediction yet.",
                       "write down the window model at t = T-1 and eliminate x_{T-1}: which "
                       "penalty terms still act on the separator, and with which factor?")
    actual = end_eigenvalue(nu)
    rel = abs(prediction - actual) / actual
    if rel <= 0.02:
        return correct(ex, f"For nu = {nu:g} the largest eigenvalue of V_{{T-1}} is "
                       f"{actual:.6g} (your prediction {prediction:.6g}). Eliminating x_{{T-1}} "
                       "leaves about nu/2 on x_{T-2}: half of the two penalties nu(x_{T-1}-1)^2 "
                       "+ nu(x_{T-1}-x_{T-2})^2 survives the minimisation over x_{T-1}.")
    hint = ("the value is about nu/2, not nu: x_{T-1} can split the difference between the "
            "two final penalties." if abs(prediction - 2 * actual) / actual < 0.05 else
            "it grows linearly in nu; eliminate x_{T-1} from nu(x_{T-1}-1)^2 + "
            "nu(x_{T-1}-x_{T-2})^2 and look at the coefficient of x_{T-2}^2 (thesis notation "
            "J = z^T V z + ..., no factor 1/2).")
    return not_yet(ex, f"your prediction {prediction:.6g} is {100 * rel:.0f} % off the value "
                   f"for nu = {nu:g}.", hint)


def check_other_start(problem: KOMOProblem, plan: Plan, ctg: CostToGo, *, H: int,
                      start: float = -0.5) -> ExerciseFeedback:
    """Exercise 2.2: shoot from another start at rest and meet that start's direct solution.

    Runs forward shooting (5.3) with horizon ``H`` from ``x_{-2} = x_{-1} = start`` using the
    cost-to-go ``ctg`` of the nominal ``plan``; solved when the shot trajectory is within
    ``1e-6`` of the direct solution from that start and satisfies the final constraints.
    """
    ex = "2.2 shooting from another start"
    prefix = np.full((problem.k, problem.n), float(start))
    direct = solve(problem.with_terms(problem.terms, prefix=prefix), "sqp")
    shot = forward_shoot(ACMPC(plan, ctg, MPCConfig(H=H, rho=0.0, backend="clarabel",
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
               "a large penalty makes the cost-to-go close to the exact one, so the wrong "
               "multipliers (those of the nominal start) matter less and less.")
        return correct(ex, summary + " Why: " + why)
    return not_yet(ex, summary, "the penalised cost-to-go carries the multipliers kappa* of "
                   "the nominal start and a finite spring nu; make the cost-to-go exact "
                   "(mode='exact') or much stiffer (larger nu).")
