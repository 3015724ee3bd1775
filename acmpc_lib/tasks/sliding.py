"""The two-link sliding task (thesis 5.2.2, problem (5.5)) and trajectory generation.

The task moves the arm in ``T`` steps of ``tau`` from ``start`` (stretched to the right) to
``target`` (link 1 left, link 2 down) with zero velocity at both ends, as smoothly as
possible, while the end-effector centre stays above the table ``y = table_height`` and is
pulled towards it with weight ``xi``::

    min_x  sum_s ||x_{s-2} - 2 x_{s-1} + x_s||^2 + xi * D_c(x_s)^2
    s.t.   -D_c(x_s) <= 0                      for s = 0..T-1      ("table")
           x_{T-1} = target, x_{T-1} - x_{T-2} = 0                 ("final_position/velocity")

with ``x_{-2} = x_{-1} = start`` as the prefix and ``D_c(q) = p_y(q) - table_height`` [m].

The robot model supplies only plain functions (``table_distance`` and its derivatives); this
module wraps them into :class:`~acmpc_lib.komo.PointFeature` objects, so the optimiser sees
features and the robot never sees the optimiser.

The problem is non-convex (the table is a non-convex obstacle in joint space), so
:func:`generate_trajectory` solves it from several documented initial guesses
(:func:`initial_guesses`), labels the local optimum each one reached
(:func:`classify_optimum`) and keeps the cheapest converged one.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.optimize import brentq

from acmpc_lib.arm.model import ArmModel
from acmpc_lib.arm.robot import TwoLinkArm
from acmpc_lib.errors import ACMPCError, ProblemDefinitionError, SolverError, require_real
from acmpc_lib.komo import (
    KOMOProblem,
    PointFeature,
    acceleration,
    cost,
    equality,
    inequality,
    position,
    velocity,
)
from acmpc_lib.solvers import Plan, solve

#: KKT tolerance a candidate must reach to count as converged: the largest *scaled* KKT
#: residual (:attr:`~acmpc_lib.solvers.plan.KKTResiduals.scaled`, the solvers' own test).
#: An absolute bound would depend on the units of the cost: at ``xi = 1e6`` the gradient
#: terms that cancel at the optimum are ~1e5, so an absolute 1e-8 asks for 1e-13 relative.
KKT_TOLERANCE = 1e-8

#: Names of the local optima :func:`classify_optimum` distinguishes.
OPTIMA = ("elbow-down", "elbow-up", "winding")


@dataclass(frozen=True)
class TaskConfig:
    """Parameters of the sliding task (5.5).

    Attributes
    ----------
    xi: pull-to-table weight (``>= 0``) [1/m^2, the acceleration term is in rad^2].
    T: number of time steps (decision variables ``x_0 .. x_{T-1}``).
    tau: time step [s]; ``x_s`` is reached at ``(s + 1) tau``.
    table_height: height of the table surface for the end-effector centre [m].
    start: ``(n,)`` joint angles [rad] of the prefix ``x_{-2} = x_{-1}`` (``n = arm.n``;
        the default is the two-link arm's ``(q1, q2)``).
    target: ``(n,)`` joint angles [rad] of ``x_{T-2} = x_{T-1}``.
    arm: the robot model (any :class:`~acmpc_lib.arm.model.ArmModel`; default the exact
        two-link arm) providing ``table_distance`` and its derivatives; the stages after the
        plan (cost-to-go, seam, simulator, controllers) use the same model.
    """

    xi: float = 0.025
    T: int = 50
    tau: float = 0.01
    table_height: float = -0.65
    start: tuple[float, ...] = (math.pi / 2, 0.0)
    target: tuple[float, ...] = (-math.pi / 2, math.pi / 2)
    arm: ArmModel = field(default_factory=TwoLinkArm)

    def __post_init__(self) -> None:
        require_real(self.xi, "xi", term="pull_to_table", hint="the thesis uses xi = 0.025.")
        require_real(self.T, "T", term="TaskConfig", integer=True, hint="the thesis uses T = 50.")
        require_real(self.tau, "tau", term="TaskConfig", hint="the thesis uses tau = 0.01 s.")
        if not (math.isfinite(self.xi) and self.xi >= 0):
            raise ProblemDefinitionError(
                f"xi must be a finite number >= 0, got {self.xi}.", term="pull_to_table",
                hint="xi = 0 switches the pull-to-table term off; the thesis uses 0.025.")
        if int(self.T) < 3:
            raise ProblemDefinitionError(
                f"T must be at least 3 (two final steps plus one free step), got {self.T}.")
        if not (math.isfinite(self.tau) and self.tau > 0):
            raise ProblemDefinitionError(f"tau must be positive, got {self.tau} s.")
        n = int(self.arm.n)
        if n < 2:
            raise ProblemDefinitionError(
                f"the sliding task needs an arm of at least two joints, {self.arm!r} has {n}.",
                term="TaskConfig", hint="one joint swings the contact point on a circle: it "
                "can touch the table, not slide along it.")
        for name in ("start", "target"):
            q = np.asarray(getattr(self, name), dtype=float)
            if q.shape != (n,) or not np.all(np.isfinite(q)):
                raise ProblemDefinitionError(
                    f"{name} must be {n} finite joint angles [rad] (one per joint of "
                    f"{self.arm!r}), got {getattr(self, name)}.", term="TaskConfig",
                    hint="pass start and target with arm.n entries each.")

    @property
    def times_s(self) -> np.ndarray:
        """Time [s] at which each ``x_s``, ``s = 0..T-1``, is reached: ``(s + 1) tau``."""
        return (np.arange(self.T) + 1) * self.tau

    @property
    def prefix(self) -> np.ndarray:
        """``x_{-2:-1}``, shape ``(k, n) = (2, n)`` (the arm rests at ``start``)."""
        return np.tile(np.asarray(self.start, dtype=float), (2, 1))


# --------------------------------------------------------------------------- features
class TableDistanceFeature(PointFeature):
    """``sign * D_c(x_t)`` as a point feature (dim 1) [m], defined by its parameters.

    ``arm`` (the robot model), ``table_height`` [m] and ``sign`` (``+1``: the distance,
    ``-1``: the penetration) are kept as attributes, so the feature can be described (and
    rebuilt) by them alone, e.g. when an exercise hands a problem to the grader.
    """

    def __init__(self, arm: ArmModel, table_height: float, *, sign: float = 1.0,
                 name: str = "table_distance") -> None:
        s, height, n = float(sign), table_height, int(arm.n)

        def fun(q: np.ndarray) -> np.ndarray:
            return s * np.asarray(arm.table_distance(q, height), float).reshape(len(q), 1)

        def jac(q: np.ndarray) -> np.ndarray:
            return s * np.asarray(arm.table_distance_jacobian(q), float).reshape(len(q), 1, n)

        def hess(q: np.ndarray) -> np.ndarray:
            return s * np.asarray(arm.table_distance_hessian(q), float).reshape(len(q), 1, n,
                                                                                n)

        super().__init__(fun, jac, hess=hess, n=n, dim=1, name=name)
        self.arm, self.table_height, self.sign = arm, table_height, s


def chosen_task(arm: ArmModel | None, robot: str, n: int, dim: int, what: str,
                fields: dict, term: str) -> TaskConfig:
    """A task chosen for one arm (:mod:`acmpc_lib.tasks.three_link`,
    :mod:`acmpc_lib.tasks.ur5`): ``TaskConfig(arm=arm, **fields)`` after checking that
    ``arm`` (default a fresh ``course_robot(robot)``) has ``n`` joints and a ``dim``-D contact
    point (``what`` names such an arm in the message), and before returning it that neither
    the start nor the target puts the contact point below the table or outside the joint
    limits. Raises :class:`ProblemDefinitionError` (``term``) otherwise."""
    if arm is None:
        from acmpc_lib.arm.pinocchio_arm import course_robot

        arm = course_robot(robot)
    if int(arm.n) != n or int(arm.dim) != dim:
        raise ProblemDefinitionError(
            f"the task needs {what}, got n = {arm.n}, dim = {arm.dim} ({arm!r}).", term=term,
            hint=f"pass course_robot({robot!r}), or build your own TaskConfig.")
    config = TaskConfig(arm=arm, **fields)
    limits = arm.joint_limits
    for name in ("start", "target"):
        q = np.asarray(getattr(config, name), float)
        gap = float(np.asarray(arm.table_distance(q, config.table_height)))
        if gap < 0:
            raise ProblemDefinitionError(
                f"the {name} {np.round(q, 4).tolist()} rad puts the contact point "
                f"{-gap:.3f} m below the table (height {config.table_height} m).",
                term=term, hint=f"choose another {name} or a lower table.")
        if np.any(limits.violation(q) > 0):
            raise ProblemDefinitionError(
                f"the {name} {np.round(q, 4).tolist()} rad is outside the joint limits "
                f"[{limits.lower.tolist()}, {limits.upper.tolist()}] rad.",
                term=term, hint=f"choose a {name} inside the limits.")
    return config


def table_distance_feature(arm: ArmModel, table_height: float, *, sign: float = 1.0,
                           name: str = "table_distance") -> TableDistanceFeature:
    """``sign * D_c(x_t)`` as a point feature (dim 1) [m].

    ``D_c(q) = p_y(q) - table_height`` is negative when the end-effector centre is below
    the table. ``sign=-1`` gives the penetration ``-D_c`` used by the inequality
    ``-D_c <= 0``. Value, Jacobian and Hessian come from the robot's ``table_distance``,
    ``table_distance_jacobian`` and ``table_distance_hessian``.
    """
    return TableDistanceFeature(arm, table_height, sign=sign, name=name)


def table_task(config: TaskConfig | None = None, *,
               table_times: Iterable[int] | None = None) -> KOMOProblem:
    """Problem (5.5) as a :class:`KOMOProblem` with ``T`` steps, ``k = 2``, ``n = arm.n``.

    ``table_times`` restricts the table inequality to some steps (default: all ``0..T-1``),
    e.g. to replace it by an equality during a window (Exercise 5.2).

    Terms (names are stable; multipliers are looked up by them):

    * ``"acceleration"`` cost ``||x_{s-2} - 2 x_{s-1} + x_s||^2`` [rad^2], ``s = 0..T-1``;
    * ``"pull_to_table"`` cost ``xi * D_c(x_s)^2``, ``s = 0..T-1``;
    * ``"table"`` inequality ``-D_c(x_s) <= 0`` [m], ``s = 0..T-1``;
    * ``"final_position"`` equality ``x_{T-1} = target``;
    * ``"final_velocity"`` equality ``x_{T-1} - x_{T-2} = 0``.
    """
    c = TaskConfig() if config is None else config
    T, steps, n = int(c.T), np.arange(int(c.T)), int(c.arm.n)
    terms = [
        cost("acceleration", acceleration(n), steps),
        cost("pull_to_table", table_distance_feature(c.arm, c.table_height), steps,
             weight=c.xi),
        inequality("table", table_distance_feature(c.arm, c.table_height, sign=-1.0,
                                                   name="table_penetration"),
                   steps if table_times is None else np.asarray(list(table_times), int)),
        equality("final_position", position(n), T - 1, target=np.asarray(c.target, float)),
        equality("final_velocity", velocity(n), T - 1),
    ]
    return KOMOProblem(T, c.prefix, terms, name=f"sliding task (xi={c.xi:g})")


# --------------------------------------------------------------------------- guesses
def _contact_elbow_angle(config: TaskConfig, q1: float, q2_range: tuple[float, float]) -> float:
    """``q2`` in ``q2_range`` with ``D_c(q1, q2, 0, .., 0) = 0`` (joints after the second
    stretched); the range midpoint if none exists."""
    def dist(q2: float) -> float:
        return float(np.asarray(config.arm.table_distance(_pose(config, q1, q2),
                                                          config.table_height)).ravel()[0])

    a, b = q2_range
    if dist(a) * dist(b) < 0:
        return float(brentq(dist, a, b, xtol=1e-12))
    return 0.5 * (a + b)


def _pose(config: TaskConfig, q1: float, q2: float) -> np.ndarray:
    """``(n,)`` the pose ``(q1, q2, 0, .., 0)``: joints after the second stretched."""
    q = np.zeros(int(config.arm.n))
    q[:2] = q1, q2
    return q


def _through(config: TaskConfig, via: np.ndarray) -> np.ndarray:
    """Piecewise-linear joint path ``start -> via (at T/2) -> target``, shape ``(T, n)``."""
    T = int(config.T)
    s = np.arange(1, T + 1) / T
    start, target = np.asarray(config.start, float), np.asarray(config.target, float)
    first = start + (via - start) * np.minimum(2 * s, 1.0)[:, None]
    return np.where((s <= 0.5)[:, None], first,
                    via + (target - via) * np.maximum(2 * s - 1, 0.0)[:, None])


def initial_guesses(config: TaskConfig | None = None) -> dict[str, np.ndarray]:
    """The documented initial guesses of the multistart, each ``(T, n)`` [rad].

    Written for the two-link arm; on a planar arm with more joints the via points below
    bend joint 2 (the "elbow") and keep every later joint stretched (angle 0). An arm with a
    3-D contact point gets the straight line only: the via poses are planar ones (link 1
    pointing down through the table's plane), which mean nothing to an arm that turns about
    a vertical axis, such as the UR5's wipe (there they cost 4x the time of the straight
    line and end on the same plan).

    * ``"straight_line"``: linear interpolation from ``start`` to ``target`` in joint
      space. It passes *through* the table (near ``q = (0, pi/4)`` the arm points down),
      so the solver must decide on which side of the obstacle to go.
    * ``"elbow_down"``: piecewise linear through the configuration with link 1 pointing
      straight down (``q1 = 0``) and the end-effector on the table with ``q2 > 0`` (the
      elbow bent the same way as at the target), reached at ``T/2``.
    * ``"elbow_up"``: the same via point with the elbow bent the other way (``q2 < 0``).
    * ``"winding"``: the elbow-up pose reached with ``q2`` wound one full turn forward
      (``q2 + 2 pi``), i.e. link 2 swings once around the elbow.
    """
    c = TaskConfig() if config is None else config
    start, target = np.asarray(c.start, float), np.asarray(c.target, float)
    T = int(c.T)
    s = (np.arange(1, T + 1) / T)[:, None]
    if int(c.arm.dim) == 3:
        return {"straight_line": start + (target - start) * s}
    q2_down = _contact_elbow_angle(c, 0.0, (0.0, math.pi))
    q2_up = _contact_elbow_angle(c, 0.0, (-math.pi, 0.0))
    return {
        "straight_line": start + (target - start) * s,
        "elbow_down": _through(c, _pose(c, 0.0, q2_down)),
        "elbow_up": _through(c, _pose(c, 0.0, q2_up)),
        "winding": _through(c, _pose(c, 0.0, q2_up + 2 * math.pi)),
    }


def classify_optimum(config: TaskConfig, x: np.ndarray) -> str:
    """Which kind of local optimum ``x (T, n)`` is: one of :data:`OPTIMA`.

    The arm must swing link 1 through ``q1 = 0`` (pointing down) to go from ``start`` to
    ``target``; the table forbids doing so with a nearly stretched elbow. The label is read
    from the elbow angle when ``q1`` crosses zero:

    * ``"winding"``: link 2 swings past a half turn somewhere (``|q2| >= pi``, it folds
      over link 1; on a longer arm: any joint after the first), or link 1 swings down more
      than once (``q1`` crosses zero 3+ times), or never;
    * otherwise ``"elbow-down"`` if ``q2 > 0`` at the crossing (bent as at the target),
      ``"elbow-up"`` if ``q2 < 0``.
    """
    X = np.vstack([config.prefix, np.asarray(x, float)])
    q1 = X[:, 0]
    above = q1 > 0
    cross = np.nonzero(above[:-1] != above[1:])[0]
    if cross.size != 1 or np.max(np.abs(X[:, 1:])) >= math.pi:
        return "winding"
    i = int(cross[0])
    w = q1[i] / (q1[i] - q1[i + 1]) if q1[i] != q1[i + 1] else 0.0
    q2 = X[i, 1] + w * (X[i + 1, 1] - X[i, 1])
    if 0.0 < q2 < math.pi:
        return "elbow-down"
    if -math.pi < q2 < 0.0:
        return "elbow-up"
    return "winding"


# --------------------------------------------------------------------------- contact
@dataclass(frozen=True)
class ContactSummary:
    """Where a plan touches the table.

    Attributes
    ----------
    active_steps: ``(m,)`` steps ``s`` with ``D_c(x_s) <= tol`` (contact).
    first_contact_step, last_contact_step: first/last active step (``None`` if none).
    sliding_steps: length of the sliding phase ``last - first + 1`` in steps (0 if none);
        it can contain a few steps where the end-effector lifts off by a fraction of a
        millimetre, see ``active_steps``.
    first_contact_time_s: ``(first + 1) tau`` [s] (``None`` if no contact).
    sliding_time_s: ``sliding_steps * tau`` [s].
    distance: ``(T,)`` ``D_c(x_s)`` [m].
    multiplier: ``(T,)`` multiplier ``lambda_s >= 0`` of the ``"table"`` inequality.
    """

    active_steps: np.ndarray
    first_contact_step: int | None
    last_contact_step: int | None
    sliding_steps: int
    first_contact_time_s: float | None
    sliding_time_s: float
    distance: np.ndarray
    multiplier: np.ndarray

    @property
    def num_active(self) -> int:
        """Number of steps in contact."""
        return int(self.active_steps.size)


def contact_summary(plan: Plan, *, tau: float = 0.01, tol: float = 1e-6) -> ContactSummary:
    """Contact of a plan of :func:`table_task`: active table steps, first contact, sliding.

    ``tol`` [m] is the distance below which a step counts as in contact.
    """
    problem = plan.problem
    ev = problem.evaluate(plan.x, jacobians=False)
    distance = -problem.split(ev.g, "ineq")["table"][:, 0]
    times = problem.term("table").times
    full = np.full(problem.T, np.inf)
    full[times] = distance
    lam = np.zeros(problem.T)
    lam[times] = plan.multipliers("table")[:, 0]
    active = np.nonzero(full <= tol)[0]
    if active.size == 0:
        return ContactSummary(active, None, None, 0, None, 0.0, full, lam)
    first, last = int(active[0]), int(active[-1])
    steps = last - first + 1
    return ContactSummary(active, first, last, steps, (first + 1) * tau, steps * tau, full, lam)


# --------------------------------------------------------------------------- multistart
@dataclass
class Candidate:
    """One start of the multistart.

    Attributes
    ----------
    guess: name of the initial guess (a key of :func:`initial_guesses`).
    plan: the solver's plan, ``None`` if the solver raised.
    cost: objective at the plan (``inf`` if it failed).
    kkt_residual: max absolute KKT residual (``inf`` if it failed).
    optimum: label from :func:`classify_optimum` (``"failed"`` if it failed).
    converged: ``kkt_scaled <= tol``.
    error: the solver's message when it raised.
    kkt_scaled: max scaled KKT residual (``inf`` if it failed).
    """

    guess: str
    plan: Plan | None
    cost: float
    kkt_residual: float
    optimum: str
    converged: bool
    error: str | None = None
    kkt_scaled: float = math.inf


@dataclass
class TrajectoryResult:
    """The outcome of :func:`generate_trajectory`.

    Attributes
    ----------
    config: the task.
    problem: the :class:`KOMOProblem` solved.
    plan: the best converged plan (lowest cost).
    best: the name of the guess that produced it.
    optimum: its label (see :func:`classify_optimum`).
    contact: its :class:`ContactSummary`.
    candidates: every start, best or not.
    """

    config: TaskConfig
    problem: KOMOProblem
    plan: Plan
    best: str
    optimum: str
    contact: ContactSummary
    candidates: list[Candidate]

    @property
    def distinct_optima(self) -> dict[str, float]:
        """Lowest cost reached per optimum label among converged candidates."""
        out: dict[str, float] = {}
        for c in self.candidates:
            if c.converged:
                out[c.optimum] = min(out.get(c.optimum, math.inf), c.cost)
        return out

    def table(self) -> list[dict[str, object]]:
        """One row per candidate (guess, optimum, cost, KKT residual, converged)."""
        return [{"guess": c.guess, "optimum": c.optimum, "cost": c.cost,
                 "kkt_residual": c.kkt_residual, "kkt_scaled": c.kkt_scaled,
                 "converged": c.converged,
                 "best": c.guess == self.best} for c in self.candidates]


def generate_trajectory(config: TaskConfig | None = None, method: str = "al",
                        guesses: dict[str, np.ndarray] | None = None, *,
                        tol: float = KKT_TOLERANCE) -> TrajectoryResult:
    """Solve (5.5) from every initial guess and keep the cheapest converged plan.

    Parameters
    ----------
    config: the task (default :class:`TaskConfig`).
    method: ``"al"`` (default: fast, and its plan carries the penalties ``mu``, ``nu`` the
        fixed augmented Lagrangian (5.2) reuses) or ``"sqp"`` (see
        :func:`acmpc_lib.solvers.solve`).
    guesses: ``{name: (T, 2)}`` initial trajectories [rad]; default :func:`initial_guesses`.
    tol: KKT tolerance a candidate must reach to be eligible.

    Raises
    ------
    SolverError: when no start converges to ``tol``.
    """
    c = TaskConfig() if config is None else config
    problem = table_task(c)
    guesses = initial_guesses(c) if guesses is None else guesses
    if not guesses:
        raise ProblemDefinitionError("no initial guess given.",
                                     hint="pass None to use initial_guesses(config).")
    candidates = []
    for name, x0 in guesses.items():
        x0 = problem.check_trajectory(x0)
        try:
            plan = solve(problem, method=method, x0=x0)
        except ACMPCError as exc:
            candidates.append(Candidate(name, None, math.inf, math.inf, "failed", False,
                                        str(exc)))
            continue
        scaled = float(plan.kkt.scaled_max)
        candidates.append(Candidate(name, plan, float(plan.cost), float(plan.kkt.max),
                                    classify_optimum(c, plan.x), bool(scaled <= tol),
                                    kkt_scaled=scaled))
    ok = [cand for cand in candidates if cand.converged]
    if not ok:
        closest = min(candidates, key=lambda cand: cand.kkt_scaled)
        if math.isfinite(closest.kkt_scaled):
            best = (f"best scaled residual {closest.kkt_scaled:.2e} from "
                    f"'{closest.guess}'")
        else:
            best = f"every start failed; '{closest.guess}': {closest.error}"
        raise SolverError(
            f"no initial guess converged to scaled KKT <= {tol:g} ({best}).", term="table",
            hint="try another method ('sqp'/'al'), a smaller xi, or your own guess.")
    # ties (several guesses reaching the same optimum, costs equal to solver precision)
    # go to the first guess listed, so the choice does not flicker with round-off
    lowest = min(cand.cost for cand in ok)
    best = next(cand for cand in ok if cand.cost <= lowest + 1e-9 * (1.0 + abs(lowest)))
    assert best.plan is not None
    return TrajectoryResult(c, problem, best.plan, best.guess, best.optimum,
                            contact_summary(best.plan, tau=c.tau), candidates)


def sweep_xi(xis: Sequence[float], config: TaskConfig | None = None, method: str = "al",
             ) -> list[TrajectoryResult]:
    """:func:`generate_trajectory` (full multistart) for each pull-to-table weight in ``xis``.

    ``config`` supplies everything but ``xi``. Nothing is cached: every call re-solves.
    """
    base = TaskConfig() if config is None else config
    return [generate_trajectory(replace(base, xi=float(xi)), method=method) for xi in xis]
