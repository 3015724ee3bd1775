"""Forward shooting on the sliding task against the direct solution (thesis 5.2.3, Figs 5.4/5.5).

:mod:`acmpc_lib.studies.shooting` runs the ACMPC step on a perfect model; this module puts it to
work on the two-link sliding task (5.5) and scores every shot trajectory against the
problem it approximates:

* its cost with the task's own objective (the plan's problem, the shooting's start);
* its worst **true** table penetration ``max_s -D_c(x_s)`` [m] from the robot's
  kinematics. The step QPs only see the table *linearized* (about the plan or the previous
  prediction), so a shot trajectory can dip into the real table by a little;
* its error in the final equalities (target position and zero velocity), which the
  penalised cost-to-go and the L1-softened step QPs only approximately enforce;
* the direct optimum of the same task from the same start.

A shot trajectory that satisfies every true constraint (within a tolerance) is a feasible
point of (5.5), so it cannot be cheaper than the local optimum it stays next to by more than
what the tolerances allow (:func:`check_direct_is_lower_bound`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from acmpc_lib.errors import ProblemDefinitionError
from acmpc_lib.mpc import LINEARIZATIONS
from acmpc_lib.mpc.cost_to_go import MODES, build_cost_to_go
from acmpc_lib.studies.shooting import ShootingSweep, shooting_sweep
from acmpc_lib.tasks.sliding import TaskConfig, TrajectoryResult, generate_trajectory

#: Constraint tolerance [m for the table, rad for the final equalities] under which a
#: shot trajectory counts as feasible for (5.5).
FEASIBILITY_TOL = 1e-6

#: Every horizon of the thesis's sweep: 1-step optimisation .. complete replanning.
ALL_HORIZONS = tuple(range(1, 51))
#: the horizons chapter 6 shoots by default: every one up to 8, then 10 to 50 in growing steps
#: (a third of the sweep's cost; the rest of ALL_HORIZONS is shot in ``tests/studies``)
HORIZON_GRID = (1, 2, 3, 4, 5, 6, 7, 8, 10, 12, 15, 20, 25, 30, 40, 50)


def table_penetration(config: TaskConfig, x: np.ndarray) -> np.ndarray:
    """``-D_c(x_s)`` [m] for every row of ``x (T, 2)``: positive where the end-effector
    centre is below the table, negative (the clearance) above it. Shape ``(T,)``."""
    x = np.asarray(x, dtype=float)
    return -np.asarray(config.arm.table_distance(x, config.table_height), float).reshape(len(x))


@dataclass
class ShootingCurve:
    """Forward shooting of the sliding task over several horizons, scored against (5.5).

    Attributes
    ----------
    label: a short name for legends.
    config: the task the plan was solved for (its ``xi``, table, target).
    start: ``(n,)`` [rad] at rest where the shooting starts (the plan's start, or a
        perturbed one).
    rho: tube weight; ``cost_to_go``: cost-to-go mode; ``linearization``: ``"plan"`` or
        ``"previous"``; ``backend``: the QP back-end.
    Hs: ``(m,)`` horizons.
    cost: ``(m,)`` cost of each shot trajectory (objective of (5.5) from ``start``).
    table_violation: ``(m,)`` worst true penetration ``max(0, max_s -D_c(x_s))`` [m].
    final_violation: ``(m,)`` ``max |h|`` of the final position/velocity equalities [rad].
    fallbacks: ``(m,)`` steps answered by the controller's fallback.
    direct_cost: the direct optimum of (5.5) from ``start``.
    direct: that direct solution (multistart result).
    sweep: the raw :class:`~acmpc_lib.studies.shooting.ShootingSweep` (trajectories, stats).
    plan_result, solver, mpc_options: the rest of :func:`shoot_task`'s arguments, so that the
        curve is described by its parameters (``plan_result`` ``None``: built by hand).
    """

    label: str
    config: TaskConfig
    start: tuple[float, ...]
    rho: float
    cost_to_go: str
    linearization: str
    backend: str
    Hs: np.ndarray
    cost: np.ndarray
    table_violation: np.ndarray
    final_violation: np.ndarray
    fallbacks: np.ndarray
    direct_cost: float
    direct: TrajectoryResult
    sweep: ShootingSweep
    plan_result: TrajectoryResult | None = None
    solver: str = "clarabel"
    mpc_options: dict[str, Any] = field(default_factory=dict)

    @property
    def relative_excess(self) -> np.ndarray:
        """``(cost - direct_cost) / direct_cost``, shape ``(m,)``."""
        return (self.cost - self.direct_cost) / self.direct_cost

    def feasible(self, tol: float = FEASIBILITY_TOL) -> np.ndarray:
        """``(m,)`` bool: table and final equalities hold within ``tol``."""
        return (self.table_violation <= tol) & (self.final_violation <= tol)

    def smallest_horizon_within(self, rel_tol: float = 0.01) -> int | None:
        """The smallest ``H`` whose cost is within ``rel_tol`` of the direct cost (and
        feasible); ``None`` if none is."""
        ok = (np.abs(self.relative_excess) <= rel_tol) & self.feasible()
        idx = np.nonzero(ok)[0]
        return int(self.Hs[idx[0]]) if idx.size else None

    def as_dict(self) -> dict[str, Any]:
        """Plain lists/floats (the ``acmpc shoot --json`` payload)."""
        return {"H": self.Hs.tolist(), "cost": self.cost.tolist(),
                "max_table_violation": self.table_violation.tolist(),
                "final_violation": self.final_violation.tolist(),
                "relative_excess": self.relative_excess.tolist(),
                "feasible": self.feasible().tolist(),
                "direct_cost": self.direct_cost, "fallbacks": self.fallbacks.tolist(),
                "xi": self.config.xi, "rho": self.rho, "start": list(self.start),
                "cost_to_go": self.cost_to_go, "linearization": self.linearization,
                "backend": self.backend}


def shoot_task(plan_result: TrajectoryResult, Hs: Iterable[int] = ALL_HORIZONS, *,
               rho: float = 0.0, cost_to_go: str = "penalised", linearization: str = "plan",
               start: tuple[float, ...] | None = None,
               direct: TrajectoryResult | None = None, backend: str = "cvxpy",
               solver: str = "clarabel", label: str | None = None,
               compiled: Any = None, **mpc_options: Any) -> ShootingCurve:
    """Forward-shoot the sliding task for every horizon in ``Hs`` and score each run.

    Parameters
    ----------
    plan_result: the offline solution (:func:`~acmpc_lib.tasks.sliding.generate_trajectory`); its
        plan and multipliers give the cost-to-go and the step linearizations.
    Hs: horizons (default ``1 .. 50``, the thesis's sweep).
    rho: tube weight (the thesis's Fig 5.4 uses none: 0).
    cost_to_go: ``"penalised"`` (fixed augmented Lagrangian) or ``"exact"`` (the remaining
        equalities as hard constraints); see :func:`~acmpc_lib.mpc.cost_to_go.build_cost_to_go`.
    linearization: ``"plan"`` or ``"previous"`` (re-linearize about the shifted prediction).
    start: ``(n,)`` [rad] to start from at rest; default the plan's own start.
    direct: the direct solution from ``start`` (solved here with the multistart if not
        given and ``start`` differs from the plan's).
    backend, solver: QP back-end (default the cvxpy teaching path; ``"clarabel"`` the same
        QP assembled directly) and the qpsolvers solver name for ``backend="qpsolvers"``.
    compiled: a :class:`~acmpc_lib.mpc.CompiledSteps` for the cvxpy back-end (see
        :func:`~acmpc_lib.studies.shooting.shooting_sweep`).
    mpc_options: further :class:`~acmpc_lib.mpc.MPCConfig` fields.
    """
    if cost_to_go not in MODES:
        raise ProblemDefinitionError(f"unknown cost-to-go mode {cost_to_go!r}.",
                                     term="cost_to_go", hint=f"use one of {MODES}.")
    if linearization not in LINEARIZATIONS:
        raise ProblemDefinitionError(f"unknown linearization {linearization!r}.",
                                     term="linearization", hint=f"use one of {LINEARIZATIONS}.")
    config = plan_result.config
    q0 = tuple(float(v) for v in (config.start if start is None else start))
    if len(q0) != 2 or not all(math.isfinite(v) for v in q0):
        raise ProblemDefinitionError(f"start must be two finite angles [rad], got {start}.",
                                     term="start", hint="e.g. start=(1.3, -0.26).")
    same_start = np.allclose(q0, config.start, rtol=0.0, atol=1e-15)
    if direct is None:
        direct = plan_result if same_start else generate_trajectory(replace(config, start=q0))
    elif not np.allclose(direct.config.start, q0, rtol=0.0, atol=1e-12):
        raise ProblemDefinitionError(
            f"the direct solution starts at {direct.config.start}, the shooting at {q0}.",
            term="direct", hint="solve the direct problem from the shooting's start.")
    plan = plan_result.plan
    ctg = build_cost_to_go(plan_result.problem, plan, mode=cost_to_go)
    prefix = None if same_start else np.tile(np.asarray(q0), (plan_result.problem.k, 1))
    sweep = shooting_sweep(plan, ctg, Hs, rho=rho, prefix=prefix, linearization=linearization,
                           backend=backend, solver=solver, compiled=compiled, **mpc_options)
    scored = direct.problem
    table = np.array([max(0.0, float(table_penetration(config, r.x).max()))
                      for r in sweep.results])
    final = np.array([float(np.max(np.abs(scored.evaluate(r.x, jacobians=False).h),
                                   initial=0.0)) for r in sweep.results])
    cost = np.array([scored.cost(r.x) for r in sweep.results])
    if label is None:
        label = rf"$\xi$ = {config.xi:g}, $\rho$ = {rho:g}"
    return ShootingCurve(label, config, tuple(float(v) for v in q0), float(rho), cost_to_go,
                         linearization, backend, sweep.Hs, cost, table, final, sweep.fallbacks,
                         float(direct.plan.cost), direct, sweep, plan_result, solver,
                         dict(mpc_options))


@dataclass(frozen=True)
class LowerBoundCheck:
    """Does the direct optimum bound every feasible shot trajectory from below?

    Attributes
    ----------
    feasible: ``(m,)`` which runs satisfy the true constraints within ``violation_tol``.
    excess: ``(m,)`` ``cost - direct_cost``.
    cost_tol: the allowance: ``violation_tol * (sum lambda* + sum |kappa*|)`` (what a
        trajectory violating the constraints by ``violation_tol`` can gain to first order)
        plus ``1e-9 (1 + direct_cost)`` (the direct solve's own precision).
    violation_tol: the feasibility tolerance used.
    holds: no feasible run is cheaper than ``direct_cost - cost_tol``.
    worst: the most negative excess among feasible runs (``nan`` if none is feasible).
    below: ``(j,)`` horizons that are cheaper than the direct cost by more than
        ``cost_tol`` (feasible or not): these must all be infeasible when ``holds``.
    """

    feasible: np.ndarray
    excess: np.ndarray
    cost_tol: float
    violation_tol: float
    holds: bool
    worst: float
    below: np.ndarray


def check_direct_is_lower_bound(curve: ShootingCurve, *,
                                violation_tol: float = FEASIBILITY_TOL) -> LowerBoundCheck:
    """Check that no feasible shot trajectory beats the direct optimum beyond the tolerances.

    The direct plan is a KKT point of (5.5) with second-order sufficiency (our solvers
    converge to ``<= 1e-8``), so it is a strict *local* minimum. A shot trajectory that
    satisfies the true constraints is feasible; near the plan it cannot be cheaper. If it
    violates them by ``eps``, first-order sensitivity allows a gain of at most
    ``eps * (sum lambda + sum |kappa|)``, which is the allowance used here.
    """
    direct = curve.direct.plan
    dual = float(np.sum(np.abs(direct.lam)) + np.sum(np.abs(direct.kappa)))
    cost_tol = violation_tol * dual + 1e-9 * (1.0 + abs(curve.direct_cost))
    feasible = curve.feasible(violation_tol)
    excess = curve.cost - curve.direct_cost
    worst = float(excess[feasible].min()) if np.any(feasible) else float("nan")
    holds = bool(np.all(excess[feasible] >= -cost_tol))
    below = curve.Hs[excess < -cost_tol]
    return LowerBoundCheck(feasible, excess, cost_tol, violation_tol, holds, worst, below)
