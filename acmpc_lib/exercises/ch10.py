"""Exercise checks of chapter 10 (solvers and speed: the QP of one ACMPC step)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import qpsolvers

from acmpc_lib.bench.qp_compare import as_qp_problem, qp_size, solve_clarabel_bare
from acmpc_lib.exercises import ExerciseFeedback, correct, not_yet

SIZE_KEYS = ("variables", "inequalities", "equalities")


def check_qp_size(predict: Callable[[int], Mapping[str, int] | None],
                  qps: Mapping[int, Any]) -> ExerciseFeedback:
    """Exercise 10.1: predict the size of the step QP at ``t = 0`` from the horizon ``H < T``.

    ``predict(H)`` returns ``{"variables": ..., "inequalities": ..., "equalities": ...}``
    (rows of ``G`` and of ``A``); ``qps`` maps each ``H`` to its step QP (a ``StepQP`` or a
    ``qpsolvers.Problem``). Solved when every prediction matches.
    """
    ex = "10.1 size of the step QP"
    for H in sorted(qps):
        try:
            guess = predict(H)
        except Exception as exc:  # a student's formula may raise anything
            return not_yet(ex, f"predict({H}) raised {type(exc).__name__}: {exc}.",
                           "return a dict with the three sizes as integers.")
        if guess is None:
            return not_yet(ex, "predict(H) returns None (the default).",
                           "count what one step decides: H configurations of n = 2 joint "
                           "angles, plus one slack per table inequality.")
        missing = [k for k in SIZE_KEYS if k not in guess]
        if missing:
            return not_yet(ex, f"predict({H}) has no entry {missing}.",
                           f"return the keys {list(SIZE_KEYS)}.")
        size = qp_size(as_qp_problem(qps[H]))
        actual = {"variables": size.n, "inequalities": size.m_ineq,
                  "equalities": size.m_eq}
        wrong = {k: (int(guess[k]), actual[k]) for k in SIZE_KEYS if int(guess[k]) != actual[k]}
        if wrong:
            what = ", ".join(f"{k}: you said {g}, the QP has {a}" for k, (g, a) in wrong.items())
            return not_yet(ex, f"at H = {H}: {what}.",
                           "each table inequality gets its own slack s, and s >= 0 is itself "
                           "a row of G; equalities only enter once the horizon reaches the "
                           "end of the task.")
    hs = sorted(qps)
    return correct(ex, f"your formula matches the QP for H = {hs}. The QP grows linearly in H "
                   "and stays banded, which is why a sparse interior-point or an active-set "
                   "solver handles even H = T in milliseconds.")


def check_osqp_accuracy(problem: Any, settings: Mapping[str, Any], *,
                        tol: float = 1e-6) -> ExerciseFeedback:
    """Exercise 10.2: settings with which OSQP agrees with Clarabel to ``tol`` (inf-norm).

    ``problem`` is a step QP (``StepQP`` or ``qpsolvers.Problem``); ``settings`` are OSQP
    options passed through qpsolvers (``eps_abs``, ``eps_rel``, ``max_iter``, ...).
    """
    ex = "10.2 OSQP accuracy"
    if "osqp" not in qpsolvers.available_solvers:
        return not_yet(ex, "OSQP is not installed here.", "pip install -r environment.txt.")
    pb = as_qp_problem(problem)
    x_ref, _, _ = solve_clarabel_bare(pb)
    try:
        sol = qpsolvers.solve_problem(pb, solver="osqp", **dict(settings))
    except (TypeError, ValueError) as exc:
        return not_yet(ex, f"OSQP rejected the settings: {exc}.",
                       "use OSQP option names such as eps_abs, eps_rel, max_iter.")
    if not sol.found or sol.x is None:
        return not_yet(ex, "OSQP did not report a solution with these settings.",
                       "raise max_iter when you tighten the tolerances.")
    err = float(np.max(np.abs(sol.x - x_ref)))
    info = sol.extras.get("info") if isinstance(sol.extras, dict) else None
    iters = getattr(info, "iter", None)
    if err > tol:
        return not_yet(ex, f"OSQP's answer is {err:.1e} away from Clarabel's (in rad), more "
                       f"than {tol:g}; it stopped after {iters} iterations.",
                       "OSQP is a first-order method that stops at eps_abs/eps_rel "
                       "(default 1e-3): tighten both and allow more iterations.")
    return correct(ex, f"OSQP now agrees with Clarabel to {err:.1e} after {iters} iterations. "
                   "First-order methods pay for accuracy in iterations; an interior point "
                   "or active-set solver gets there in a few factorizations.")
