"""The augmented Lagrangian's first outer iterations, then SQP from its iterate (``"al_sqp"``).

Plain SQP identifies the active set of task (5.5) slowly on long horizons: pulled towards the
table, the plan at T = 200 stays within 0.1 mm of it on 153 of its 200 steps, but only 40 of
those rows carry a multiplier above 1e-6 of the largest (``D_c = 0`` is also where the pull
cost is smallest), so which rows are active is a near tie, and each QP changes the predicted
active set by a few rows only (3-8 per iteration; 25 iterations there against 6 at T = 50,
``acmpc bench``). The augmented
Lagrangian's penalty Newton steps find the contact in one or two outer iterations but then
converge only linearly.
:func:`solve_al_sqp` takes the best of both: ``al_outer`` outer iterations of
:func:`~acmpc_lib.solvers.augmented_lagrangian.solve_al`, then :func:`solve_sqp` started
from the AL's trajectory and multipliers (``lam0``, ``kappa0``), which converges in a few
Newton-SQP iterations. The answer is certified by the same scaled KKT residuals as either.

:func:`choose_method` is the library's choice for ``solve(method="auto")``.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import replace
from typing import Any

import numpy as np

from acmpc_lib.errors import (
    FallbackWarning,
    InfeasibleProblemError,
    ProblemDefinitionError,
    SolverError,
)
from acmpc_lib.komo import KOMOProblem
from acmpc_lib.solvers.augmented_lagrangian import solve_al
from acmpc_lib.solvers.plan import Plan
from acmpc_lib.solvers.sqp import solve_sqp

#: problems with at most this many variables are solved by SQP alone ("auto"); measured
#: (``acmpc bench``, T = 50, 100, 200): SQP alone was faster only on the two-link task at
#: T = 50 (100 variables: 7.5 against 9.2 ms), AL-then-SQP on the two-link arm from T = 100,
#: and on the three-link (150+) and six-joint (300+) arms, where plain SQP needed up to 19
#: iterations and did not converge at all on the six-joint arm at T = 200
AUTO_SQP_MAX_VARS = 100


def solve_al_sqp(problem: KOMOProblem, x0: np.ndarray | None = None, *, tol: float = 1e-9,
                 al_outer: int = 2, max_iter: int = 25, stall: int = 5, strict: bool = True,
                 verbose: bool = False, **sqp_opts: Any) -> Plan:
    """``al_outer`` outer iterations of the augmented Lagrangian, then SQP (module doc).

    Parameters
    ----------
    problem, x0, tol, strict, verbose: as for :func:`~acmpc_lib.solvers.sqp.solve_sqp`
        (``x0 (T, n)``; ``tol`` bounds every scaled KKT residual of the final answer).
    al_outer: outer iterations of the augmented Lagrangian before SQP takes over (>= 1).
    max_iter, stall: iterations the SQP phase may take, and how many it may go without
        halving its scaled KKT residual. Started near the answer it needs a few; when it
        does not converge in ``max_iter``, stalls, or a QP fails (a badly scaled problem,
        e.g. task (5.5) at ``xi = 1e6``), :func:`solve_al` solves the problem from ``x0``
        instead, so ``al_sqp`` answers wherever the AL does, with the AL's plan; a
        :class:`~acmpc_lib.errors.FallbackWarning` says so and ``info["fallback"] = "al"``.
    sqp_opts: further options of :func:`solve_sqp` (``qp_solver``, ``hessian``, ...).

    Returns a :class:`Plan` with ``method="al_sqp"``; ``iterations`` counts the iterations
    of the phase that answered (SQP's, or the AL's outer ones), ``info`` holds
    ``al_outer``, ``al_inner_steps``, ``sqp_iterations``, ``sqp_stalled``, ``fallback``
    (``None`` or ``"al"``) and the answering solver's own entries; ``log`` is the phases'
    logs in order (each entry tagged ``"phase"``: ``"al"``, ``"sqp"``, ``"al-from-start"``).
    When the augmented Lagrangian converges within ``al_outer`` iterations its plan is
    returned (``iterations = 0``). ``mu`` and ``nu`` are those of an AL that converged, else
    ``None`` as for SQP (the AL phase stops before its penalties settle).
    """
    for name, value in (("al_outer", al_outer), ("max_iter", max_iter), ("stall", stall)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ProblemDefinitionError(f"{name} must be an integer >= 1, got {value!r}.",
                                         term=name, hint="the defaults are al_outer=2, "
                                         "max_iter=25, stall=5.")
    start = time.perf_counter()
    al = solve_al(problem, x0, tol=tol, max_outer=al_outer, strict=False,
                  verbose=verbose)
    log = [{**e, "phase": "al"} for e in al.log]
    info: dict[str, Any] = {"al_outer": al.iterations, "al_inner_steps": al.info["inner_steps"],
                            "sqp_iterations": 0, "sqp_stalled": False, "fallback": None}
    if al.info["converged"]:
        return replace(al, method="al_sqp", iterations=0, log=log,
                       solve_time_s=time.perf_counter() - start, info={**al.info, **info})
    try:
        sqp = solve_sqp(problem, al.x, tol=tol, lam0=al.lam, kappa0=al.kappa,
                        max_iter=max_iter, stall=stall, strict=False, verbose=verbose,
                        **sqp_opts)
    except (SolverError, InfeasibleProblemError) as exc:
        # a QP failed on both solvers, or a linearisation had no solution
        status, why = "qp failed", f"stopped ({exc})"
    else:
        log += [{**e, "phase": "sqp"} for e in sqp.log]
        info["sqp_iterations"], info["sqp_stalled"] = sqp.iterations, sqp.info["stalled"]
        if sqp.info["converged"]:
            return replace(sqp, method="al_sqp", log=log, mu=None, nu=None,
                           solve_time_s=time.perf_counter() - start,
                           info={**sqp.info, **info})
        status = "stalled" if sqp.info["stalled"] else "max_iter"
        how = (f"stalled after {sqp.iterations} iterations" if sqp.info["stalled"]
               else f"did not reach tol={tol:g} in {sqp.iterations} iterations")
        why = f"{how} (scaled KKT residual {sqp.kkt.scaled_max:.1e})"
    warnings.warn(FallbackWarning(
        f"SQP from the augmented Lagrangian's iterate {why}; the augmented Lagrangian "
        "solved the problem from the start instead (plan.info['fallback'] = 'al').",
        kind="al_sqp", status=status), stacklevel=2)
    rest = solve_al(problem, x0, tol=tol, strict=strict, verbose=verbose)
    log += [{**e, "phase": "al-from-start"} for e in rest.log]
    info["fallback"] = "al"
    return replace(rest, method="al_sqp", log=log, solve_time_s=time.perf_counter() - start,
                   info={**rest.info, **info})


def choose_method(problem: KOMOProblem) -> str:
    """The library's solver for ``problem``: ``"sqp"`` for at most
    :data:`AUTO_SQP_MAX_VARS` variables, else ``"al_sqp"`` (plain SQP's active-set search
    grows with the horizon and the arm; see the constant)."""
    return "sqp" if problem.num_vars <= AUTO_SQP_MAX_VARS else "al_sqp"
