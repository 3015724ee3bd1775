"""Closed-loop runs: one runner for every controller, and the thesis's scenarios 1-4 (5.2.4).

    result = run_closed_loop(controller, simulator, plan_x, plan_prefix, q0, dq0, tau)
    metrics = evaluate(result, problem, ...)

The runner resets the simulator to ``(q0, dq0)`` and, for ``t = 0 .. T-1``, measures
``q(t tau), dq(t tau)``, asks the controller for a torque, and lets the simulator integrate
one control period (zero-order hold, noise and disturbances are the simulator's business).
It records everything a plot or metric needs in a :class:`ClosedLoopResult`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from acmpc_lib.arm.seam import SEAM_MODES, SMOOTH_WEIGHT, WEIGHT_MAX
from acmpc_lib.arm.transcription import trajectory_torques
from acmpc_lib.controllers.base import Controller
from acmpc_lib.errors import ACMPCError, ProblemDefinitionError
from acmpc_lib.studies.metrics import (
    METRIC_NAMES,
    Metrics,
    closed_loop_cost,
    compliance,
    contact_stats,
    explain_undefined,
    first_contact_time,
    intersample_gap_max,
    max_plan_error,
    settling_time,
    torque_stats,
    tracking_error,
)


@dataclass
class ClosedLoopResult:
    """One closed-loop run.

    Attributes
    ----------
    controller: the controller's name.
    tau: control period [s].
    times: ``(T+1,)`` control instants ``i tau`` [s].
    q, dq: ``(T+1, n)`` measured positions [rad] and velocities [rad/s] at the instants.
    u: ``(T, n)`` torques commanded by the controller [N m] (before noise).
    plan_x: ``(T, n)`` the plan ``x*_{0:T-1}``; plan_prefix: ``(k, n)`` its prefix.
    ee: ``(T+1, dim)`` contact point (end-effector centre) at the instants [m].
    times_fine: ``(N,)`` simulation instants [s] (every RK4 substep).
    q_fine: ``(N, n)`` positions there [rad]; ee_fine: ``(N, dim)`` [m].
    gap_fine: ``(N,)`` the simulator's table distance ``D_c`` [m] (negative: penetration).
    contact_force_fine: ``(N,)`` normal contact force [N] (positive pushes the arm out).
    u_applied: ``(T, n)`` torques the simulator applied, noise included [N m].
    step_time_s: ``(T,)`` wall time of each ``make_step`` [s].
    status: ``T`` solver statuses; fallback: ``(T,)`` bool.
    x_next: ``(T, n)`` positions the controller aimed for (NaN when it does not say).
    plan_ee: ``(T+1, dim)`` the plan's contact point at the instants [m].
    plan_u: ``(T, n)`` the plan's torques ``u*_t`` [N m]: the smooth "centred" inverse
        dynamics of the plan (:func:`~acmpc_lib.arm.transcription.trajectory_torques`), the
        reference a torque plot draws (the exact seam's alternating torques that sample the
        plan exactly are ``ZeroOrderHoldSeam(mode="exact").trajectory``).
    info: anything else (seed, scenario parameters).
    """

    controller: str
    tau: float
    times: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    u: np.ndarray
    plan_x: np.ndarray
    plan_prefix: np.ndarray
    ee: np.ndarray
    times_fine: np.ndarray
    q_fine: np.ndarray
    ee_fine: np.ndarray
    gap_fine: np.ndarray
    contact_force_fine: np.ndarray
    u_applied: np.ndarray
    step_time_s: np.ndarray
    status: list[str]
    fallback: np.ndarray
    x_next: np.ndarray
    plan_ee: np.ndarray
    plan_u: np.ndarray | None = None
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def T(self) -> int:
        return len(self.u)

    @property
    def plan_at_instants(self) -> np.ndarray:
        """``(T+1, n)`` the plan at the control instants: row ``i`` is ``x*_{i-1}``."""
        return np.vstack([self.plan_prefix[-1:], self.plan_x])

    @property
    def gap_instants(self) -> np.ndarray:
        """``(T+1,)`` table distance at the control instants [m]."""
        idx = np.searchsorted(self.times_fine, self.times - 1e-12)
        return self.gap_fine[np.minimum(idx, len(self.gap_fine) - 1)]


# --------------------------------------------------------------------------- the runner
def run_closed_loop(controller: Controller, simulator, plan_x: np.ndarray,
                    plan_prefix: np.ndarray, *, q0: np.ndarray | None = None,
                    dq0: np.ndarray | None = None,
                    info: dict[str, Any] | None = None,
                    plan_u: np.ndarray | None = None) -> ClosedLoopResult:
    """Run ``controller`` on ``simulator`` for the ``T = len(plan_x)`` control steps.

    Parameters
    ----------
    controller: any :class:`~acmpc_lib.controllers.base.Controller` (already ``setup()``).
    simulator: an :class:`acmpc_lib.arm.simulator.Simulator` (its ``arm``, ``tau``, ``contact``,
        ``reset(q0, dq0)``, ``make_step(u) -> (q, dq)``, ``log``); build it with
        ``record_substeps=True`` for contact forces at every RK4 substep.
    plan_x: ``(T, n)`` plan; plan_prefix: ``(k, n)`` its prefix [rad].
    q0, dq0: ``(n,)`` initial state of the simulator; default: the plan's start at rest.
    info: stored in the result.
    plan_u: ``(T, n)`` the plan's torques to store (default: centred inverse dynamics).
    """
    plan_x = np.asarray(plan_x, float)
    plan_prefix = np.asarray(plan_prefix, float)
    if plan_x.ndim != 2 or plan_prefix.ndim != 2 or plan_prefix.shape[1] != plan_x.shape[1]:
        raise ProblemDefinitionError(
            f"plan {plan_x.shape} and prefix {plan_prefix.shape} must be (T, n) and (k, n).",
            term="run_closed_loop", hint="pass plan.x and plan.problem.prefix.")
    T, n = plan_x.shape
    tau = float(simulator.tau)
    arm = simulator.arm
    q0 = plan_prefix[-1].copy() if q0 is None else np.asarray(q0, float)
    dq0 = np.zeros(n) if dq0 is None else np.asarray(dq0, float)
    simulator.reset(q0, dq0)
    controller.reset()

    q = np.empty((T + 1, n))
    dq = np.empty((T + 1, n))
    u = np.empty((T, n))
    x_next = np.full((T, n), np.nan)
    step_time = np.empty(T)
    fallback = np.zeros(T, dtype=bool)
    status: list[str] = []
    q[0], dq[0] = q0, dq0
    for t in range(T):
        start = time.perf_counter()
        u[t] = controller.make_step(t, q[t], dq[t])
        step_time[t] = time.perf_counter() - start
        st = controller.stats
        status.append(st.status)
        fallback[t] = st.fallback
        if st.x_next is not None:
            x_next[t] = st.x_next
        q[t + 1], dq[t + 1] = simulator.make_step(u[t])
    fine = _fine_log(simulator)
    plan_inst = np.vstack([plan_prefix[-1:], plan_x])
    plan_u = (trajectory_torques(arm, plan_prefix, plan_x, tau) if plan_u is None
              else np.asarray(plan_u, float))
    return ClosedLoopResult(
        controller=controller.name, tau=tau, times=np.arange(T + 1) * tau, q=q, dq=dq, u=u,
        plan_x=plan_x, plan_prefix=plan_prefix, ee=arm.forward_kinematics(q),
        times_fine=fine["t"], q_fine=fine["q"], ee_fine=fine["ee"],
        gap_fine=fine["gap"], contact_force_fine=fine["force"], u_applied=fine["u_applied"],
        step_time_s=step_time, status=status, fallback=fallback, x_next=x_next,
        plan_ee=arm.forward_kinematics(plan_inst), plan_u=plan_u, info=dict(info or {}))


def _fine_log(simulator) -> dict[str, np.ndarray]:
    """The simulator's finest log: every RK4 substep if recorded, else the control steps."""
    log = simulator.log
    fine = log.substeps if log.substeps is not None else log.states
    height = simulator.contact.height if simulator.contact is not None else -np.inf
    return {"t": fine.t, "q": fine.q, "ee": fine.ee, "gap": fine.ee[:, -1] - height,
            "force": fine.contact_force, "u_applied": log.applied_torque}


# --------------------------------------------------------------------------- scenarios
#: The PIDs (:mod:`acmpc_lib.controllers.pid`) and their gain schedules: ``pid`` the plain
#: joint PID of thesis 5.2.4, ``pid_ct`` the computed-torque tracker.
PID_SCHEDULES: dict[str, str] = {"pid": "diagonal", "pid_ct": "computed_torque"}
#: Controllers of scenario 3 (Table 5.1) and their horizons (``None``: a PID).
SCENARIO3_CONTROLLERS: dict[str, int | None] = {
    "replanning": 50, "acmpc_h10": 10, "acmpc_h2": 2, "aclqr": 1, "pid": None,
    "pid_ct": None}
#: Horizons of scenario 2 (Fig 5.7).
SCENARIO2_HORIZONS: tuple[int, ...] = (1, 2, 5, 10, 20, 50)


@dataclass(frozen=True)
class ScenarioConfig:
    """Everything that defines a closed-loop experiment (defaults: scenario 1).

    Attributes
    ----------
    xi: pull-to-table weight of the plan (5.5).
    H: ACMPC horizon for the controller named ``"acmpc"``.
    rho: tube weight.
    noise_sigma: std of the torque noise per joint and control period [N m]: one number
        for every joint, or a tuple with one per joint (checked against the arm when the
        simulator is built).
    q0_sim: ``(n,)`` initial positions of the simulator [rad] (``None``: the plan's start);
        the simulator starts at rest.
    disturbance_force: ``(dim,)`` force on the contact point [N] (``None``: none).
    disturbance_window: ``(t_start, t_end)`` [s] of the force.
    table_offset: the simulator's table moved up by this much [m] (the controller's table
        stays where the plan put it).
    clamp_contact: clamp the contact force at zero (``False``: the thesis's raw force).
    tolerance: tolerance band for ``t_b`` [rad in joint space, m in end-effector space].
    tolerance_space: ``"joint"`` or ``"ee"``.
    backend: ACMPC QP backend (see :class:`acmpc_lib.mpc.MPCConfig`; default the cvxpy
        teaching path, its compiled steps kept in :meth:`CompiledSteps.default
        <acmpc_lib.mpc.CompiledSteps.default>`'s folder).
    solver: the qpsolvers solver with ``backend="qpsolvers"`` (e.g. ``"daqp"``, the fast
        path); ``None`` with the other back-ends, which have their own solver.
    pid_omega: natural frequency of the PID's error dynamics [rad/s].
    seam: the controllers' seam mode, ``"smooth"`` or ``"exact"``
        (:class:`~acmpc_lib.arm.seam.ZeroOrderHoldSeam`).
    seam_weight: the smooth seam's velocity weight ``beta`` (ignored by ``"exact"``).
    """

    xi: float = 0.025
    H: int = 5
    rho: float = 1.0
    noise_sigma: float | tuple[float, ...] = 25.0
    q0_sim: tuple[float, ...] | None = None
    disturbance_force: tuple[float, ...] | None = None
    disturbance_window: tuple[float, float] = (0.07, 0.08)
    table_offset: float = 0.0
    clamp_contact: bool = False
    tolerance: float = 0.05
    tolerance_space: str = "joint"
    backend: str = "cvxpy"
    solver: str | None = None
    pid_omega: float = 2 * np.pi * 5.0
    seam: str = "smooth"
    seam_weight: float = SMOOTH_WEIGHT

    def __post_init__(self) -> None:
        sigma = self.noise_sigma
        per_joint = isinstance(sigma, list | tuple | np.ndarray)
        if per_joint:  # one per joint: the simulator checks the count against the arm
            from acmpc_lib.arm.simulator import check_noise_sigma

            values = tuple(np.ravel(np.asarray(sigma, dtype=object)))
            if not values:
                raise ProblemDefinitionError(
                    "noise_sigma = () has no entry.", term="noise_sigma",
                    hint="e.g. 25.0 for every joint, or (1.5, 1.5, 1.5, 0.3, 0.3, 0.3).")
            object.__setattr__(self, "noise_sigma",
                               check_noise_sigma(values, len(values), term="noise_sigma"))
        for name in ("xi", "H", "rho", "table_offset", "tolerance", "pid_omega",
                     *(() if per_joint else ("noise_sigma",))):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float | np.number) \
                    or not np.isfinite(value):
                raise ProblemDefinitionError(f"{name} must be a finite number, got {value!r}.",
                                             term=name, hint="see ScenarioConfig's fields.")
        if self.seam not in SEAM_MODES:
            raise ProblemDefinitionError(f"seam must be one of {SEAM_MODES}, got {self.seam!r}.",
                                         term="seam", hint="'smooth' (default) or 'exact'.")
        w = self.seam_weight
        if isinstance(w, bool) or not isinstance(w, int | float | np.number) \
                or not (np.isfinite(w) and 0 <= w <= WEIGHT_MAX):
            raise ProblemDefinitionError(
                f"seam_weight must be a number in [0, {WEIGHT_MAX:g}], got {w!r}.",
                term="seam_weight", hint=f"the default is {SMOOTH_WEIGHT}.")
        if self.tolerance_space not in ("joint", "ee"):
            raise ProblemDefinitionError(
                f"tolerance_space must be 'joint' or 'ee', got '{self.tolerance_space}'.",
                term="tolerance_space", hint="'joint' measures rad, 'ee' metres.")
        if not np.all(np.asarray(self.noise_sigma) >= 0):
            raise ProblemDefinitionError(f"noise_sigma must be >= 0, got {self.noise_sigma}.",
                                         term="noise_sigma")
        if not self.tolerance > 0:
            raise ProblemDefinitionError(f"tolerance must be > 0, got {self.tolerance}.",
                                         term="tolerance", hint="e.g. 0.05 rad or 0.02 m.")

    @property
    def t_reference(self) -> float:
        """The instant ``t_b`` is measured from [s]: the disturbance start, else 0."""
        return self.disturbance_window[0] if self.disturbance_force is not None else 0.0

    def as_dict(self) -> dict[str, Any]:
        """Plain dict of the parameters (for the CLI's ``params``)."""
        from dataclasses import asdict

        return asdict(self)


@dataclass
class PlannedTask:
    """The offline part shared by every controller of a scenario.

    Attributes
    ----------
    task: the :class:`~acmpc_lib.tasks.sliding.TrajectoryResult` (problem, best plan, contact).
    cost_to_go: the :class:`~acmpc_lib.mpc.cost_to_go.CostToGo` of the plan, made convex by
        :func:`psd_cost_to_go`.
    sliding_steps: planned sliding control steps ``s`` (first..last touching step).
    clipped_eigenvalue: the most negative eigenvalue of any ``V_t`` before clipping (0 when
        the cost-to-go was convex already).
    """

    task: Any
    cost_to_go: Any
    sliding_steps: np.ndarray
    clipped_eigenvalue: float = 0.0

    @property
    def plan(self):
        return self.task.plan

    @property
    def problem(self):
        return self.task.problem


def planned_task(xi: float = 0.025) -> PlannedTask:
    """Plan (5.5) for ``xi`` on the default task (the exact two-link arm) and build its
    cost-to-go, anew on every call (0.1-0.2 s; nothing is kept between calls, so a caller
    who changes the result changes nobody else's). Plan once and pass ``planned=`` to run
    several scenarios on it. Any other task or arm: :func:`plan_task`."""
    from acmpc_lib.tasks.sliding import TaskConfig

    return plan_task(TaskConfig(xi=float(xi)))


def plan_task(config: Any, guesses: dict[str, np.ndarray] | None = None) -> PlannedTask:
    """Plan the sliding task ``config`` (a :class:`~acmpc_lib.tasks.sliding.TaskConfig`, any
    arm model) and build its PSD cost-to-go; nothing is cached (the caller owns the result).

    ``guesses``: ``{name: (T, n)}`` initial trajectories [rad] for the multistart (default:
    :func:`~acmpc_lib.tasks.sliding.initial_guesses`).
    """
    from acmpc_lib.mpc.cost_to_go import build_cost_to_go
    from acmpc_lib.tasks.sliding import generate_trajectory

    task = generate_trajectory(config, guesses=guesses)
    ctg, clipped = psd_cost_to_go(build_cost_to_go(task.problem, task.plan))
    c = task.contact
    steps = (np.zeros(0, dtype=int) if c.first_contact_step is None
             else np.arange(c.first_contact_step, c.last_contact_step + 1))
    return PlannedTask(task, ctg, steps, clipped)


def psd_cost_to_go(ctg):
    """``(ctg with PSD V_t, most negative eigenvalue)``; see :meth:`CostToGo.psd_clipped`."""
    return ctg.psd_clipped()


def make_controller(name: str, planned: PlannedTask, config: ScenarioConfig,
                    horizon: int | None = None, compiled: Any = None,
                    reference: ClosedLoopResult | None = None) -> Controller:
    """Build the controller called ``name`` (``pid``, ``pid_ct``, ``acmpc``, ``acmpc_h<H>``,
    ``acmpc_exact_h<H>``, ``nmpc_h<H>``, ``aclqr``, ``replanning``, ``acmpc_extended``) for
    a planned task; ``horizon`` overrides the name's ``H``. Every controller sees the plant
    through :func:`make_seam`. ``compiled``: a :class:`~acmpc_lib.mpc.CompiledSteps` shared
    with the caller's other controllers of this plan (the cvxpy back-end's compiled step
    problems; the PIDs' reference controller uses it too); default
    :meth:`CompiledSteps.default <acmpc_lib.mpc.CompiledSteps.default>`. ``reference``: a
    PID's :func:`executable_reference` of ``planned`` and ``config`` when the caller has
    already run it (a noise-free closed loop of the whole task: :func:`run_scenario` runs it
    once for all its PIDs); default: run here.
    """
    if compiled is None and config.backend == "cvxpy":
        from acmpc_lib.mpc import CompiledSteps

        compiled = CompiledSteps.default()
    arm = planned.task.config.arm
    tau = planned.task.config.tau
    plan = planned.plan
    if name in PID_SCHEDULES:
        from acmpc_lib.controllers.pid import PIDController, PIDGains

        ref = (executable_reference(planned, config, compiled) if reference is None
               else reference)
        ctrl: Controller = PIDController.from_reference(
            arm, ref.u, ref.q, ref.dq, tau, PIDGains(omega=config.pid_omega), name=name,
            schedule=PID_SCHEDULES[name])
    elif name == "acmpc_extended":  # ACMPC + the sliding extension (thesis 6.2)
        from acmpc_lib.controllers.sliding_extension import SlidingExtension

        inner = make_controller("acmpc", planned, config, horizon, compiled)
        c = planned.task.config
        ctrl = SlidingExtension(inner, arm, plan.x, plan.problem.prefix, c.table_height, tau)
    else:
        H = horizon if horizon is not None else _horizon_of(name, config, plan.problem.T)
        from acmpc_lib.controllers.acmpc_controller import ACMPCController
        from acmpc_lib.mpc import ACMPC, MPCConfig

        mpc_config = MPCConfig(H=check_horizon(name, H, plan.problem.T), rho=config.rho,
                               backend=config.backend,
                               **({} if config.solver is None else {"solver": config.solver}))
        if name.startswith("nmpc_h"):  # nonlinear MPC, same step problem (chapter 11)
            from acmpc_lib.mpc.nmpc import NMPC, sliding_symbolic

            mpc = NMPC(plan, planned.cost_to_go, mpc_config,
                       symbolic=sliding_symbolic(planned.task.config))
        elif name.startswith("acmpc_exact_h"):  # equality-constrained cost-to-go
            from acmpc_lib.mpc.cost_to_go import build_cost_to_go

            mpc = ACMPC(plan, build_cost_to_go(plan.problem, plan, mode="exact"), mpc_config,
                        compiled=compiled)
        else:
            mpc = ACMPC(plan, planned.cost_to_go, mpc_config, compiled=compiled)
        ctrl = ACMPCController(mpc, arm, tau, name=name, seam=make_seam(planned, config))
    ctrl.setup()
    return ctrl


def executable_reference(planned: PlannedTask, config: ScenarioConfig,
                         compiled: Any = None) -> ClosedLoopResult:
    """The PIDs' reference and feed-forward: the plan's own LQR (``aclqr``, ACMPC with
    ``H = 1``) run once noise-free on the nominal table from the plan's start, through the
    seam of ``config``. Its ``u`` ``(T, n)``, ``q`` and ``dq`` ``(T + 1, n)`` are a torque
    sequence and the states the nominal arm reaches under it, so a PID that tracks them has
    zero error without noise. Why not the seam's open-loop ``trajectory`` of the plan: with
    the smooth seam that copy lags the plan after the start from rest and never catches up
    (about 2.3 % above the plan's cost, noise-free), while the LQR pulls the arm back onto the
    plan (under 2 %, as ``tests/studies/test_smooth_loop.py`` checks for both PIDs). With the
    exact seam both are the plan itself."""
    nominal = replace(config, noise_sigma=0.0, disturbance_force=None, table_offset=0.0,
                      q0_sim=None)
    ctrl = make_controller("aclqr", planned, nominal, compiled=compiled)
    sim = _build_simulator(planned, nominal, seed=0)  # not a scenario seed's simulator
    return run_closed_loop(ctrl, sim, planned.plan.x, planned.problem.prefix,
                           info={"reference_of": "pid"})


def make_seam(planned: PlannedTask, config: ScenarioConfig):
    """The controllers' :class:`~acmpc_lib.arm.seam.ZeroOrderHoldSeam` of mode
    ``config.seam``: the planned arm and, for the exact mode, the *nominal* table (the
    controller does not know the simulator's moved table; the smooth mode's map is free
    motion)."""
    from acmpc_lib.arm.contact import TableContact
    from acmpc_lib.arm.seam import ZeroOrderHoldSeam

    c = planned.task.config
    return ZeroOrderHoldSeam(c.arm, TableContact(height=c.table_height,
                                                 clamp=config.clamp_contact), tau=c.tau,
                             mode=config.seam, weight=config.seam_weight)


def _horizon_of(name: str, config: ScenarioConfig, T: int) -> int:
    if name == "acmpc":
        return config.H
    if name == "aclqr":
        return 1
    if name == "replanning":
        return T
    for prefix in HORIZON_PREFIXES:
        digits = name[len(prefix):]
        if name.startswith(prefix) and digits.isascii() and digits.isdigit():
            if len(digits) > HORIZON_DIGITS_MAX:  # int() refuses > 4300 digits anyway
                raise ProblemDefinitionError(
                    f"controller '{name[:len(prefix) + 8]}...': a horizon of {len(digits)} "
                    f"digits is longer than any task (T = {T} steps); it is not clipped.",
                    term="H", hint=f"use {prefix}<H> with 1 <= H <= {T}.")
            return int(digits)
    raise ProblemDefinitionError(
        f"unknown controller '{name[:40]}'.", term="controller",
        hint="use pid, pid_ct, acmpc, acmpc_h<H>, acmpc_exact_h<H>, nmpc_h<H>, aclqr or "
             "replanning.")


def horizon_of(name: str, H: int, T: int) -> int | None:
    """The horizon controller ``name`` runs with (``H``: the horizon of ``"acmpc"`` and
    ``"acmpc_extended"``; ``None`` for a PID), *not* checked against ``T``."""
    if name in PID_SCHEDULES:
        return None
    if name == "acmpc_extended":
        return H
    return _horizon_of(name, ScenarioConfig(H=H), T)


def check_horizon(name: str, H: int, T: int) -> int:
    """``H`` if ``1 <= H <= T``; else :class:`ProblemDefinitionError` (never clipped: a
    horizon beyond the task is rejected like ``--H``)."""
    if not 1 <= H <= T:
        raise ProblemDefinitionError(
            f"controller '{name[:40]}': the horizon H = {H} is "
            + ("below 1" if H < 1 else f"longer than the task (T = {T} steps)")
            + "; it is not clipped.", term="H",
            hint=f"use a horizon between 1 and {T} (H = T is complete replanning).")
    return H


#: Controller names ``<prefix><H>``: ACMPC, ACMPC with the exact cost-to-go, nonlinear MPC.
HORIZON_PREFIXES = ("acmpc_h", "acmpc_exact_h", "nmpc_h")
#: digits of a horizon in a name: more is longer than any task (and beyond int()'s limit)
HORIZON_DIGITS_MAX = 9


def is_horizon_controller(name: str) -> bool:
    """``True`` for ``acmpc_h<H>``, ``acmpc_exact_h<H>`` and ``nmpc_h<H>`` (any scenario)."""
    return any(name.startswith(p) and name[len(p):].isascii() and name[len(p):].isdigit()
               for p in HORIZON_PREFIXES)


def make_simulator(planned: PlannedTask, config: ScenarioConfig, seed: int):
    """The simulator of a scenario: noise, disturbance and the (moved) table."""
    return _build_simulator(planned, config, seed)


def _build_simulator(planned: PlannedTask, config: ScenarioConfig, seed: int):
    from acmpc_lib.arm.contact import TableContact
    from acmpc_lib.arm.simulator import ForceDisturbance, Simulator

    c = planned.task.config
    contact = TableContact(height=c.table_height + config.table_offset,
                           clamp=config.clamp_contact)
    disturbance = None
    if config.disturbance_force is not None:
        disturbance = ForceDisturbance(tuple(map(float, config.disturbance_force)),
                                       *config.disturbance_window)
    sim = Simulator(c.arm, contact, tau=c.tau, noise_sigma=config.noise_sigma, seed=seed,
                    disturbance=disturbance, record_substeps=True)
    sim.setup()
    return sim


def evaluate(result: ClosedLoopResult, planned: PlannedTask,
             config: ScenarioConfig) -> Metrics:
    """All metrics of one run (definitions in :mod:`acmpc_lib.studies.metrics`)."""
    e = error_to_plan(result, config.tolerance_space, planned.task.config.arm)
    t_b = settling_time(result.times, e, config.tolerance, config.t_reference)
    cs = contact_stats(planned.sliding_steps, result.tau, result.gap_instants,
                       result.times_fine, result.gap_fine, result.contact_force_fine)
    u_max, u_rms = torque_stats(result.u)
    return Metrics(
        cost=closed_loop_cost(planned.problem, result.q, result.dq[0], result.tau),
        eta_c=compliance(t_b), t_b=t_b,
        first_contact_time=first_contact_time(result.times_fine, result.gap_fine),
        sliding_fraction=cs.sliding_fraction, contact_force_mean=cs.force_mean,
        contact_force_max=cs.force_max, fallbacks=int(np.sum(result.fallback)),
        max_step_time_s=float(np.max(result.step_time_s)),
        max_plan_error_rad=max_plan_error(result.q, result.plan_at_instants),
        torque_max_nm=u_max, torque_increment_rms_nm=u_rms,
        intersample_gap_max_mm=1e3 * intersample_gap_max(
            planned.sliding_steps, result.tau, result.times_fine, result.gap_fine),
        contact_force_peak_n=float(np.max(result.contact_force_fine, initial=0.0)))


def error_to_plan(result: ClosedLoopResult, space: str, arm) -> np.ndarray:
    """``(T+1,)`` distance to the plan at the control instants: joint [rad] or EE [m]."""
    if space == "joint":
        return tracking_error(result.q, result.plan_at_instants)
    return tracking_error(result.ee, arm.forward_kinematics(result.plan_at_instants))


@dataclass
class ScenarioRun:
    """All runs of one scenario.

    Attributes
    ----------
    scenario: 1..4.
    config: the :class:`ScenarioConfig` used.
    seeds: the seeds run.
    runs: ``{controller: [ClosedLoopResult per seed]}``.
    metrics: ``{controller: [Metrics per seed]}``.
    planned: the shared :class:`PlannedTask`.
    failures: ``{controller: {seed: error message}}`` of the runs that raised a library
        error (e.g. the simulation diverged); ``runs``/``metrics`` hold the other seeds.
    """

    scenario: int
    config: ScenarioConfig
    seeds: list[int]
    runs: dict[str, list[ClosedLoopResult]]
    metrics: dict[str, list[Metrics]]
    planned: PlannedTask
    failures: dict[str, dict[int, str]] = field(default_factory=dict)

    def summary(self) -> dict[str, dict[str, Any]]:
        """``{controller: {metric: value}}`` for one seed, ``{metric: {"mean", "std"}}`` else."""
        return {name: summarize(ms) for name, ms in self.metrics.items()}

    def to_json(self) -> dict[str, Any]:
        """The CLI object ``{"scenario", "plan_cost", "params", "controllers", "seed_status"}``."""
        params = self.config.as_dict()
        params["seeds"] = self.seeds
        params["sliding_steps"] = [int(self.planned.sliding_steps[0]),
                                   int(self.planned.sliding_steps[-1])] \
            if self.planned.sliding_steps.size else []
        controllers = {name: summarize_json(ms, [r.info["seed"] for r in self.runs[name]])
                       for name, ms in self.metrics.items()}
        status = {}
        for name in self.metrics:
            failed = self.failures.get(name, {})
            status[name] = [{"seed": sd, "status": "failed" if sd in failed else "ok",
                             **({"error": failed[sd]} if sd in failed else {})}
                            for sd in self.seeds]
        return {"scenario": self.scenario, "plan_cost": float(self.planned.plan.cost),
                "params": params, "controllers": controllers, "seed_status": status}


def summarize_json(metrics: list[Metrics], seeds: list[int]) -> dict[str, Any]:
    """:func:`summarize` for the JSON output: undefined metrics are ``None`` with a
    ``"<name>_reason"`` (:func:`~acmpc_lib.studies.metrics.explain_undefined`); over several
    seeds the mean/std use the seeds where the metric is defined and the reason names the
    seeds left out. With no successful seed every metric is ``None`` with a reason."""
    if not metrics:
        out: dict[str, Any] = {}
        for key in METRIC_NAMES:
            out[key] = None
            out[f"{key}_reason"] = "every seed failed (see seed_status)"
        return out
    dicts = [explain_undefined(m.as_dict()) for m in metrics]
    if len(dicts) == 1:
        return dicts[0]
    out = {}
    for key in METRIC_NAMES:
        kept = np.array([d[key] for d in dicts if d[key] is not None], float)
        left = [sd for sd, d in zip(seeds, dicts, strict=True) if d[key] is None]
        if kept.size:
            out[key] = {"mean": float(np.mean(kept)), "std": float(np.std(kept))}
        else:
            out[key] = {"mean": None, "std": None}
        if f"{key}_reason" in dicts[0]:
            out[f"{key}_reason"] = None
        if left:
            why = "; ".join(sorted({d[f"{key}_reason"] for d in dicts if d[key] is None}))
            out[f"{key}_reason"] = (f"undefined for every seed: {why}" if not kept.size else
                                    f"seeds {left} left out of the mean: {why}")
    return out


def summarize(metrics: list[Metrics]) -> dict[str, Any]:
    """One seed: the metric values; several: ``{"mean", "std"}`` per metric.

    Infinite values (``eta_c`` of a run that never left the band) are kept in the mean;
    NaN (e.g. no contact at all) is ignored unless every seed is NaN.
    """
    dicts = [m.as_dict() for m in metrics]
    if len(dicts) == 1:
        return dicts[0]
    out: dict[str, Any] = {}
    for key in METRIC_NAMES:
        vals = np.array([d[key] for d in dicts], float)
        finite = vals[~np.isnan(vals)]
        if finite.size == 0:
            out[key] = {"mean": float("nan"), "std": float("nan")}
        else:
            with np.errstate(invalid="ignore"):
                out[key] = {"mean": float(np.mean(finite)), "std": float(np.std(finite))}
    return out


def _run_chunk(name: str, horizon: int | None, config: ScenarioConfig, seeds: list[int],
               scenario: int, planned: PlannedTask, compiled: Any = None,
               reference: ClosedLoopResult | None = None
               ) -> tuple[list[ClosedLoopResult], list[Metrics]]:
    """Worker: set one controller up once and run it for several seeds on ``planned`` (the
    plan :func:`run_scenario` made once and sent); ``compiled``: the run's
    :class:`~acmpc_lib.mpc.CompiledSteps` (in one process the jobs share it; a worker
    process gets its own copy); ``reference``: the PIDs' executable reference, when the
    run made it once for all of them."""
    ctrl = make_controller(name, planned, config, horizon, compiled, reference)
    runs, metrics, failures = [], [], {}
    q0 = None if config.q0_sim is None else np.asarray(config.q0_sim, float)
    for seed in seeds:
        try:  # one diverging seed must not take the others with it (issue 17.4)
            sim = make_simulator(planned, config, seed)
            res = run_closed_loop(ctrl, sim, planned.plan.x, planned.problem.prefix, q0=q0,
                                  info={"seed": seed, "scenario": scenario})
            m = evaluate(res, planned, config)
        except ACMPCError as exc:
            failures[seed] = f"{type(exc).__name__}: {exc}"
            continue
        runs.append(res)
        metrics.append(m)
    return runs, metrics, failures


def run_scenario(scenario: int, controllers: dict[str, int | None], config: ScenarioConfig,
                 *, seed: int = 0, seeds: int = 1, n_jobs: int | None = None,
                 scheduler: Any = None, connect_timeout_s: float | None = None,
                 planned: PlannedTask | None = None, compiled: Any = None) -> ScenarioRun:
    """Run every controller for seeds ``seed .. seed + seeds - 1``.

    ``controllers``: ``{name: horizon or None}``. With ``n_jobs > 1`` (default: one job
    per core when there is more than one run) the runs go to parallel processes
    (joblib/loky); the plan is made once here and sent to them, and each sets its controller
    up once. With
    ``scheduler`` (a Dask scheduler address or client) the same jobs run on that cluster
    (:func:`acmpc_lib.studies.sweep.run_jobs`, ``connect_timeout_s`` its deadline for the
    scheduler's answer); results are identical either way.

    ``planned``: the offline part to run on (:func:`plan_task`: another arm or task; it is
    sent to the workers); default a new :func:`planned_task` of ``config.xi`` (the two-link
    task). Its ``xi`` must be ``config.xi``.

    ``compiled``: a :class:`~acmpc_lib.mpc.CompiledSteps` the caller owns and passes to
    several runs (the cvxpy back-end: each step structure compiled once for all of them,
    results unchanged); used when the runs stay in this process (``n_jobs = 1``, no
    ``scheduler``), where parallel workers compile their own (reading and writing its
    ``directory``, when it has one). Default: :meth:`CompiledSteps.default
    <acmpc_lib.mpc.CompiledSteps.default>` (the user's folder of compiled steps).
    """
    from acmpc_lib.mpc import CompiledSteps

    compiled = CompiledSteps.checked(compiled)  # a bad value fails on every back-end
    if int(seeds) < 1:
        raise ProblemDefinitionError(f"need at least one seed, got {seeds}.", term="seeds")
    seed_list = [int(seed) + i for i in range(int(seeds))]
    if planned is None:
        planned = planned_task(config.xi)
    elif float(planned.task.config.xi) != float(config.xi):
        raise ProblemDefinitionError(
            f"the planned task has xi = {planned.task.config.xi:g} but the scenario asks for "
            f"xi = {config.xi:g}.", term="xi", hint="plan with the scenario's xi, or set the "
            "scenario's xi to the plan's.")
    jobs = []
    if n_jobs is None:
        import os

        n_jobs = min(os.cpu_count() or 1, len(controllers) * len(seed_list))
    chunks = max(1, min(len(seed_list), int(n_jobs)))
    for name, horizon in controllers.items():
        for c in range(chunks):
            part = seed_list[c::chunks]
            if part:
                jobs.append((name, horizon, part))
    from acmpc_lib.studies.sweep import run_jobs

    # cvxpy: one cache of compiled step problems for the run's controllers (bit-identical
    # results; in one process they compile each structure once); the caller's if it stays here
    if config.backend != "cvxpy":
        compiled = None
    elif compiled is None:
        compiled = CompiledSteps.default()
    elif int(n_jobs) != 1 or scheduler is not None:
        compiled = compiled.fresh()  # the workers' own, on the caller's folder if any
    # the PIDs' executable reference (a noise-free closed loop of the whole task, the same
    # for every PID of the run): run once when the jobs stay in this process; parallel
    # workers each run their own, at the same time (the same numbers either way)
    reference = None
    if (int(n_jobs) == 1 and scheduler is None
            and sum(name in PID_SCHEDULES for name in controllers) > 1):
        reference = executable_reference(planned, config, compiled)
    outs = run_jobs(_run_chunk, [(name, h, config, part, scenario, planned, compiled,
                                  reference if name in PID_SCHEDULES else None)
                                 for name, h, part in jobs],
                    n_jobs=n_jobs, scheduler=scheduler,
                    **({} if connect_timeout_s is None else
                       {"connect_timeout_s": connect_timeout_s}))
    runs: dict[str, list[ClosedLoopResult]] = {name: [] for name in controllers}
    metrics: dict[str, list[Metrics]] = {name: [] for name in controllers}
    failures: dict[str, dict[int, str]] = {}
    for (name, _, _), (r, m, f) in zip(jobs, outs, strict=True):
        runs[name].extend(r)
        metrics[name].extend(m)
        if f:
            failures.setdefault(name, {}).update(f)
    if failures and not any(runs.values()):  # nothing succeeded: that is the answer
        name = next(iter(failures))
        seed0 = min(failures[name])
        raise ACMPCError(f"every run failed; {name}, seed {seed0}: {failures[name][seed0]}")
    for name in controllers:  # back to seed order
        order = np.argsort([r.info["seed"] for r in runs[name]])
        runs[name] = [runs[name][i] for i in order]
        metrics[name] = [metrics[name][i] for i in order]
    return ScenarioRun(scenario, config, seed_list, runs, metrics, planned, failures)


def scenario_config(scenario: int, **overrides: Any) -> ScenarioConfig:
    """The parameters of scenario 1..4 (thesis 5.2.4, with the course's noise-free and
    table options), with overrides."""
    base: dict[str, Any] = {1: {}, 2: {"q0_sim": (1.3, -0.26)},
                            3: {"disturbance_force": (3000.0, 4000.0),
                                "disturbance_window": (0.07, 0.08)},
                            4: {"table_offset": 0.05}}.get(scenario)  # type: ignore[assignment]
    if base is None:
        raise ProblemDefinitionError(f"there are scenarios 1..4, not {scenario}.",
                                     term="scenario")
    base.update({k: v for k, v in overrides.items() if v is not None})
    return ScenarioConfig(**base)


def scenario_controllers(scenario: int, horizons: list[int] | None = None
                         ) -> dict[str, int | None]:
    """Controller names of a scenario (``horizons`` overrides the ACMPC horizons)."""
    if scenario == 2:
        return {f"acmpc_h{h}": h for h in (horizons or SCENARIO2_HORIZONS)}
    if scenario == 3:
        if horizons:
            return {**{f"acmpc_h{h}": h for h in horizons}, "pid": None, "pid_ct": None}
        return dict(SCENARIO3_CONTROLLERS)
    return {"acmpc": (horizons[0] if horizons else None)}


def scenario_1(seed: int = 0, seeds: int = 1, *, n_jobs: int | None = None,
               planned: PlannedTask | None = None, **overrides: Any) -> ScenarioRun:
    """Scenario 1 (Fig 5.6): nominal run, ACMPC H = 5, rho = 1, torque noise."""
    return run_scenario(1, scenario_controllers(1), scenario_config(1, **overrides),
                        seed=seed, seeds=seeds, n_jobs=n_jobs, planned=planned)


def scenario_2(seed: int = 0, seeds: int = 1, *, horizons: list[int] | None = None,
               n_jobs: int | None = None, planned: PlannedTask | None = None,
               **overrides: Any) -> ScenarioRun:
    """Scenario 2 (Fig 5.7): simulator starts at (1.3, -0.26); H in 1, 2, 5, 10, 20, 50."""
    return run_scenario(2, scenario_controllers(2, horizons), scenario_config(2, **overrides),
                        seed=seed, seeds=seeds, n_jobs=n_jobs, planned=planned)


def scenario_3(seed: int = 0, seeds: int = 1, *, horizons: list[int] | None = None,
               n_jobs: int | None = None, planned: PlannedTask | None = None,
               **overrides: Any) -> ScenarioRun:
    """Scenario 3 (Fig 5.8, Table 5.1): force (3000, 4000) N during 0.07-0.08 s;
    replanning, ACMPC H = 10, H = 2, ACLQR and the PID."""
    return run_scenario(3, scenario_controllers(3, horizons), scenario_config(3, **overrides),
                        seed=seed, seeds=seeds, n_jobs=n_jobs, planned=planned)


def scenario_4(seed: int = 0, seeds: int = 1, *, table_offset: float = 0.05,
               n_jobs: int | None = None, planned: PlannedTask | None = None,
               **overrides: Any) -> ScenarioRun:
    """Scenario 4 (Fig 5.9): the simulator's table moved up by ``table_offset`` [m]."""
    return run_scenario(4, scenario_controllers(4),
                        scenario_config(4, table_offset=table_offset, **overrides),
                        seed=seed, seeds=seeds, n_jobs=n_jobs, planned=planned)


@dataclass(frozen=True)
class SeamTradeoffPoint:
    """One seam setting of :func:`seam_tradeoff` (noise-free, nominal table).

    Attributes
    ----------
    mode: ``"exact"`` or ``"smooth"``; weight: the smooth seam's ``beta`` (``nan`` for exact).
    metrics: the run's :class:`~acmpc_lib.studies.metrics.Metrics` (``max_plan_error_rad``
        [rad] against ``torque_increment_rms_nm`` [N m] is the trade-off).
    """

    mode: str
    weight: float
    metrics: Metrics


def seam_tradeoff(weights: list[float], controller: str = "acmpc_h10", *, xi: float = 0.025
                  ) -> list[SeamTradeoffPoint]:
    """The exact seam and the smooth seam at each ``weights`` (``beta`` after the first
    period; the first period keeps :data:`~acmpc_lib.arm.seam.START_WEIGHT`), each run once
    noise-free on the nominal table with ``controller`` (chapter 4's trade-off figure)."""
    points = []
    planned = planned_task(xi)  # one plan for every setting
    settings = [("exact", float("nan"))] + [("smooth", float(w)) for w in weights]
    for mode, w in settings:
        extra = {} if mode == "exact" else {"seam_weight": w}
        cfg = scenario_config(1, xi=xi, noise_sigma=0.0, seam=mode, **extra)
        run = run_scenario(1, {controller: None}, cfg, seed=0, n_jobs=1, planned=planned)
        if not run.metrics[controller]:
            raise ACMPCError(f"seam {mode} {w}: {run.failures[controller]}")
        points.append(SeamTradeoffPoint(mode, w, run.metrics[controller][0]))
    return points
