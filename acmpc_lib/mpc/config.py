"""Configuration of the approximate constrained MPC step (thesis 4.1, Algorithm 4.1)."""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from acmpc_lib.errors import ProblemDefinitionError
from acmpc_lib.mpc.backends import check_solver_options

LINEARIZATIONS = ("plan", "previous")
#: tube weight cap (the CLI's --rho cap is the same)
RHO_MAX = 1e6
RHO_REASON = "a larger tube weight swamps the task's unit-scale cost in double precision"
BACKENDS = ("cvxpy", "clarabel", "qpsolvers")


@dataclass(frozen=True)
class MPCConfig:
    """How one ACMPC step is posed and solved.

    Attributes
    ----------
    H:
        Prediction horizon (number of decision steps), ``1 <= H <= T``. ``H = 1`` is the
        approximate constrained LQR, ``H = T`` complete replanning. When ``t + H >= T`` the
        step solves the remaining problem ``x_{t:T-1}`` with the final constraints and
        without cost-to-go or tube term (shrinking horizon, Algorithm 4.1 lines 8-9).
    rho:
        Tube weight ``rho >= 0`` of ``rho ||x*_{t+H-1} - x_{t+H-1}||^2`` (unitless, like
        the costs; ``x`` in the problem's units, e.g. rad).
    linearization:
        Point about which nonlinear features are linearized: ``"plan"`` (the offline plan
        ``x*``, all precomputed at ``setup()``) or ``"previous"`` (the previous step's
        prediction shifted by one step, the plan filling the new last slot).
    sqp_iterations:
        QPs per step (``>= 1``). Iteration ``i > 1`` re-linearizes about the solution of
        iteration ``i - 1`` (a Gauss-Newton SQP step on the horizon problem).
    sqp_tolerance:
        Stop the SQP iterations early when ``max |x_new - x_old|`` falls below this.
    backend:
        ``"cvxpy"`` (teaching path and default: one DPP cvxpy problem per step structure,
        its compiled parameter maps driven directly, cvxpy's auxiliary residual variables
        eliminated exactly before a persistent Clarabel solver per step sees the QP),
        ``"clarabel"`` (the same QP assembled directly as sparse matrices, persistent
        Clarabel solver per step) or ``"qpsolvers"`` (the
        same matrices for solver ``solver``; ``"daqp"`` is the fast path: a persistent
        ``daqp.Model`` per step, other solvers go through ``qpsolvers.solve_problem``).
    solver:
        solver name for ``backend="qpsolvers"`` (e.g. ``"daqp"``, ``"piqp"``).
    slack_weight:
        Weight of the exact L1 penalty on the inequality slacks. ``None`` picks
        ``max(1e3, 10 max lambda*)`` from the plan's multipliers (an exact penalty must
        exceed the multipliers of the QP).
    slack_quadratic:
        Small quadratic weight on the slacks (keeps the QP strictly convex for active-set
        solvers; does not change the answer while the slacks are zero).
    tolerance:
        Solver tolerance (Clarabel gap/feasibility, DAQP primal/dual; floored for
        first-order solvers, see :func:`acmpc_lib.mpc.backends.default_solver_options`).
    extra_cost:
        Optional student term for the cvxpy back-end: a function of the horizon variable
        ``x`` (a ``cp.Variable`` of shape ``(L, n)``, rows ``x_t .. x_{t+L-1}``) returning a
        scalar convex cvxpy expression that is added to every step's objective. A concave or
        non-DCP term raises :class:`~acmpc_lib.errors.NonConvexTermError` with an explanation.
    solver_options:
        Extra keyword options for the solver (override the defaults above). For Clarabel
        (``backend`` ``"cvxpy"``/``"clarabel"``) and DAQP the names are checked here; an
        unknown one raises :class:`~acmpc_lib.errors.ProblemDefinitionError` listing the
        valid ones.
    """

    H: int
    rho: float = 1.0
    linearization: str = "plan"
    sqp_iterations: int = 1
    sqp_tolerance: float = 1e-10
    backend: str = "cvxpy"
    solver: str = "clarabel"
    slack_weight: float | None = None
    slack_quadratic: float = 1e-6
    tolerance: float = 1e-12
    solver_options: dict[str, Any] = field(default_factory=dict)
    extra_cost: Callable[[Any], Any] | None = None

    def __post_init__(self) -> None:
        import qpsolvers
        self._check_types()
        if self.extra_cost is not None:
            if not callable(self.extra_cost):
                raise ProblemDefinitionError(
                    "extra_cost must be a function x -> cvxpy expression.", term="extra_cost",
                    hint="e.g. extra_cost=lambda x: 0.1 * cp.sum_squares(x[:, 0]) "
                         "(x has shape (L, n)).")
            if self.backend != "cvxpy":
                raise ProblemDefinitionError(
                    f"a cvxpy extra_cost needs backend='cvxpy', got '{self.backend}'.",
                    term="extra_cost", hint="use backend='cvxpy' (the teaching path).")
        if self.H < 1:
            raise ProblemDefinitionError(
                f"the horizon H must be an integer >= 1, got {self.H}.", term="H",
                hint="H = 1 is the approximate constrained LQR, H = T full replanning.")
        if not self.rho >= 0:
            raise ProblemDefinitionError(
                f"the tube weight rho must be >= 0, got {self.rho}.", term="rho",
                hint="a negative tube weight rewards leaving the plan; use rho >= 0.")
        if not math.isfinite(self.rho):
            raise ProblemDefinitionError(
                f"the tube weight rho must be finite, got {self.rho}.", term="rho",
                hint="an infinite weight pins x_{t+H-1} to the plan; use a large finite "
                     "rho (e.g. 1e3) instead.")
        if self.rho > RHO_MAX:
            raise ProblemDefinitionError(
                f"the tube weight rho = {self.rho:g} is above the cap {RHO_MAX:g} ({RHO_REASON}).",
                term="rho", hint="rho = 1 is the thesis's; 1e3 already pins the tube end.")
        if self.linearization not in LINEARIZATIONS:
            raise ProblemDefinitionError(
                f"unknown linearization '{self.linearization}'.", term="linearization",
                hint=f"choose one of {LINEARIZATIONS}.")
        if self.sqp_iterations < 1:
            raise ProblemDefinitionError(
                f"sqp_iterations must be an integer >= 1, got {self.sqp_iterations}.",
                term="sqp_iterations", hint="1 solves one QP per step.")
        if self.backend not in BACKENDS:
            raise ProblemDefinitionError(
                f"unknown backend '{self.backend}'.", term="backend",
                hint=f"choose one of {BACKENDS}.")
        if self.backend == "qpsolvers" and self.solver not in qpsolvers.available_solvers:
            raise ProblemDefinitionError(
                f"qpsolvers solver '{self.solver}' is not installed.", term="solver",
                hint=f"installed: {sorted(qpsolvers.available_solvers)}.")
        if self.slack_weight is not None and not 0 < self.slack_weight < math.inf:
            raise ProblemDefinitionError(
                f"slack_weight must be positive and finite, got {self.slack_weight}.",
                term="slack_weight", hint="use None for the automatic choice (an infinite "
                "weight would make the softened constraints hard again).")
        if not 0 <= self.slack_quadratic < math.inf:
            raise ProblemDefinitionError(
                f"slack_quadratic must be >= 0 and finite, got {self.slack_quadratic}.",
                term="slack_quadratic")
        if not 0 < self.tolerance < math.inf:
            raise ProblemDefinitionError(
                f"tolerance must be positive and finite, got {self.tolerance}.",
                term="tolerance", hint="e.g. 1e-12 (the default) .. 1e-6.")
        if not (math.isfinite(self.sqp_tolerance) and self.sqp_tolerance >= 0):
            raise ProblemDefinitionError(
                f"sqp_tolerance must be >= 0 and finite, got {self.sqp_tolerance}.",
                term="sqp_tolerance")
        if not isinstance(self.solver_options, dict):
            raise ProblemDefinitionError(
                f"solver_options must be a dict, got {type(self.solver_options).__name__}.",
                term="solver_options", hint="e.g. solver_options={'max_iter': 50}.")
        check_solver_options("clarabel" if self.backend != "qpsolvers" else self.solver,
                             self.solver_options)

    def _check_types(self) -> None:
        """Numbers must be numbers (not strings, not booleans), whole where they count;
        whole floats (``H=5.0``) become ints. Names the field and what it got."""
        hints = {"H": "e.g. H=5 (a whole number of steps).", "rho": "e.g. rho=1.0.",
                 "sqp_iterations": "e.g. sqp_iterations=1.", "tolerance": "e.g. 1e-12.",
                 "sqp_tolerance": "e.g. 1e-10.", "slack_weight": "a number > 0, or None.",
                 "slack_quadratic": "e.g. 1e-6."}
        for name, hint in hints.items():
            value = getattr(self, name)
            if name == "slack_weight" and value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise ProblemDefinitionError(
                    f"{name} must be a number, got {value!r} ({type(value).__name__}).",
                    term=name, hint=hint)
            if name in ("H", "sqp_iterations"):
                if not (math.isfinite(value) and float(value).is_integer()):
                    raise ProblemDefinitionError(
                        f"{name} must be a whole number, got {value!r}.", term=name, hint=hint)
                object.__setattr__(self, name, int(value))
            else:
                object.__setattr__(self, name, float(value))
        for name in ("linearization", "backend", "solver"):
            if not isinstance(getattr(self, name), str):
                raise ProblemDefinitionError(
                    f"{name} must be a string, got {getattr(self, name)!r}.", term=name,
                    hint=f"choose one of {LINEARIZATIONS if name == 'linearization' else BACKENDS}"
                    if name != "solver" else "e.g. solver='daqp'.")
