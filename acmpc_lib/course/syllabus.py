"""What the course website says about the course: citation and learning objectives.

Kept short and at the level of "what a student can do after the chapter", so it stays
true while the chapters are edited. A chapter without an entry gets none on the site.
"""

from __future__ import annotations

TITLE = "Approximate constrained MPC of compliant motion: the course"

CITATION = ("Approximate constrained model predictive control of compliant motion involving "
            "contact. Master thesis.")

OBJECTIVES: dict[str, list[str]] = {
    "01": ["Write a motion problem as k-order costs and constraints on a window of "
           "configurations (KOMO) and explain why its Jacobian and Hessian are banded.",
           "Recover torques from a planned path by inverse dynamics.",
           "Solve a constrained plan with SQP and the augmented Lagrangian and read its KKT "
           "residuals and multipliers."],
    "02": ["Compare the direct solution of the 1D example with forward shooting on a "
           "cost-to-go.", "Explain the jump of the cost-to-go's eigenvalues at the end."],
    "03": ["Derive the quadratic cost-to-go of the fixed Lagrangian by Bellman's recursion.",
           "Check every block of the recursion against a brute-force solve."],
    "04": ["Build the two-link arm's Lagrangian dynamics and its table contact model.",
           "Test a simulator against energy conservation and stability bounds."],
    "05": ["Plan the sliding task with its table multipliers and study the effect of xi.",
           "Recognise local optima of the offline problem."],
    "06": ["Run forward shooting over horizons H and choose the tube weight rho.",
           "Decide how long a horizon the approximate MPC needs."],
    "07": ["Run the controller in closed loop with noise, pushes and a misplaced table.",
           "Measure compliance (eta_c) and compare the MPC with a PID controller."],
    "08": ["Compute the stiffness the controller implies along the plan, in joint and "
           "Cartesian space.", "Explain why classical stability is the wrong question for a "
           "finite-time task."],
    "09": ["Extend the controller so the arm slides on a table that is not where it was "
           "planned, by projection or adaptation."],
    "10": ["Size the QP of one MPC step and compare solvers against a 10 ms control period.",
           "Weigh the accuracy of a first-order QP solver against its speed."],
}
